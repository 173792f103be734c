//! The paper's benchmark problems (Section 4) as scenes, the run loop that writes their output
//! (ParaView series, a CSV time series, a progress bar and a final checkpoint) to an end time or
//! a stop condition ([`Until`]) into a folder that
//! holds no other run of the series unless told to replace or continue it, and the examples'
//! command line ([`cli`]).

pub mod avalanche;
pub mod cli;
pub mod hopper;
mod output;
mod particles;
mod ranked;
mod run;
mod runnable;
mod stop;

pub use output::{check_output, is_run_file, prepare_output, run_files};
pub use particles::SampledParticles;
pub use ranked::RankedRun;
pub use run::{CHECK_EVERY, RunConfig, RunSummary, Sample, exit_status, run, stop_requested};
pub use runnable::{Measured, Runnable};
pub use stop::{Stopped, Until};
