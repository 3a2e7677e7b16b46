//! Subcommands. One module per command group, each with one owner:
//! `bt` (validate, show, nodes, test), `run` (the mission launcher), `node` (one process),
//! `log` (MCAP logs), `sim` (simulator tools), `eval` (offline evaluation; `batch` is its
//! `eval mission`, runs over many seeds).
//!
//! Every `run`-like function returns the process exit code: 0 success, 1 a failed check,
//! test or mission; errors (bad input, I/O) come back as `Err` and exit 1 with the message.

/// `println!` that hands a failed write (a closed pipe, a full disk) back as a [`StdoutError`]
/// through `?` instead of panicking.
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($arg)*).map_err($crate::cli::StdoutError)?
    }};
}

/// `print!` likewise.
macro_rules! out {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        write!(std::io::stdout().lock(), $($arg)*).map_err($crate::cli::StdoutError)?
    }};
}

pub mod batch;
pub mod bt;
pub mod eval;
pub mod log;
pub mod node;
pub mod run;
pub mod sim;

/// Standard output could not be written. `main` exits quietly with 141 (as a process killed by
/// SIGPIPE) when the reader went away (`catena nodes | head -1`), and with an error otherwise.
#[derive(Debug)]
pub struct StdoutError(pub std::io::Error);

impl std::fmt::Display for StdoutError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "writing to standard output: {}", self.0)
    }
}

impl std::error::Error for StdoutError {}

/// Logs go to stderr through `tracing`, filtered by `RUST_LOG` (default `info`).
pub fn init_tracing() {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .try_init();
}
