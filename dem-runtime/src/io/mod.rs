//! Files: checkpoints ([`checkpoint`]), ParaView output ([`vtk`]), and the atomic write both use
//! ([`atomic`]).

pub(crate) mod atomic;
pub(crate) mod checkpoint;
pub(crate) mod pieces;
pub(crate) mod vtk;
