//! How the example programs end: errors reported as messages, not backtraces (the hopper and
//! avalanche programs through `dem::scenarios::cli::main`, which uses [`report`]).
//!
//! A `main` that returns `Result<(), anyhow::Error>` prints its error's `Debug` form, which
//! holds a stack backtrace whenever `RUST_BACKTRACE` is set, as it often is among Rust users: a
//! wrong option then looks like a crash. [`exit_code`] prints the message and its causes only.
//! Bugs are panics, and the panic hook still prints their backtrace.
//!
//! ```no_run
//! fn run() -> Result<(), Box<dyn std::error::Error>> {
//!     Err("--size 9: the paper's levels are 1 to 5".into())
//! }
//!
//! fn main() -> std::process::ExitCode {
//!     dem::cli::exit_code(run())
//! }
//! ```

use std::error::Error;
use std::process::ExitCode;

/// `error: {error}` and one `  caused by: {cause}` line for each error in its source chain,
/// each line ending in a newline. A cause whose message the line above already ends with (an
/// error that prints its source as part of its own message) is left out.
pub fn report(error: &(dyn Error + 'static)) -> String {
    let mut out = format!("error: {error}\n");
    let mut above = error.to_string();
    let mut source = error.source();
    while let Some(cause) = source {
        let message = cause.to_string();
        if !above.ends_with(&message) {
            out.push_str(&format!("  caused by: {message}\n"));
        }
        above = message;
        source = cause.source();
    }
    out
}

/// The exit code of a program's result: success for `Ok`; for an error, its [`report`] is
/// printed to standard error (no backtrace, whatever `RUST_BACKTRACE` says) and the code is 1.
///
/// Works with `anyhow::Error` and `Box<dyn Error>` (any error type that is
/// `AsRef<dyn Error>`).
pub fn exit_code<E: AsRef<dyn Error + 'static>>(result: Result<(), E>) -> ExitCode {
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(error) => {
            eprint!("{}", report(error.as_ref()));
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug)]
    struct Wrapper(&'static str, Option<std::io::Error>);

    impl std::fmt::Display for Wrapper {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str(self.0)
        }
    }

    impl Error for Wrapper {
        fn source(&self) -> Option<&(dyn Error + 'static)> {
            self.1.as_ref().map(|e| e as _)
        }
    }

    #[test]
    fn the_report_is_the_message_and_its_causes() {
        let plain = Wrapper("--size 9: the paper's levels are 1 to 5", None);
        assert_eq!(
            report(&plain),
            "error: --size 9: the paper's levels are 1 to 5\n"
        );
        let chained = Wrapper(
            "reading a.ckpt",
            Some(std::io::Error::other("no such file")),
        );
        assert_eq!(
            report(&chained),
            "error: reading a.ckpt\n  caused by: no such file\n"
        );
        // A message that already ends with its cause's is not repeated.
        let repeated = Wrapper(
            "a.ckpt: no such file",
            Some(std::io::Error::other("no such file")),
        );
        assert_eq!(report(&repeated), "error: a.ckpt: no such file\n");
    }
}
