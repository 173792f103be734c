//! Files: checkpoints ([`checkpoint`], with the record of the run's search, [`search_record`],
//! and the pieces a distributed run sends, [`pieces`]), ParaView output ([`vtk`]), and the
//! atomic write both use ([`atomic`]).

pub(crate) mod atomic;
pub(crate) mod checkpoint;
pub(crate) mod pieces;
pub(crate) mod search_record;
pub(crate) mod vtk;
