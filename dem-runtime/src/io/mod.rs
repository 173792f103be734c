//! Files: checkpoints ([`checkpoint`], encoded by [`codec`], with the record of the run's search, [`search_record`],
//! their packed contact lists, [`lists`], and the pieces a distributed run sends, [`pieces`]), ParaView output ([`vtk`]), and the
//! atomic write both use ([`atomic`]).

pub(crate) mod atomic;
pub(crate) mod checkpoint;
#[cfg(test)]
mod checkpoint_tests;
pub(crate) mod codec;
pub(crate) mod lists;
pub(crate) mod pieces;
pub(crate) mod search_record;
pub(crate) mod vtk;
