//! The paper's benchmark problems (Section 4) as scenes, and the run loop that writes their
//! output: ParaView series, a CSV time series, a progress bar and a final checkpoint.

pub mod avalanche;
pub mod hopper;
mod run;

pub use run::{RunConfig, RunSummary, Sample, exit_status, run, stop_requested};
