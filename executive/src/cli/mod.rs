//! Subcommands. One module per command group, each with one owner:
//! `bt` (validate, show, nodes, test), `run` (the mission launcher), `node` (one process),
//! `log` (MCAP logs), `sim` (simulator tools), `eval` (offline evaluation; `batch` is its
//! `eval mission`, runs over many seeds).
//!
//! Every `run`-like function returns the process exit code: 0 success, 1 a failed check,
//! test or mission; errors (bad input, I/O) come back as `Err` and exit 1 with the message.

pub mod batch;
pub mod bt;
pub mod eval;
pub mod log;
pub mod node;
pub mod run;
pub mod sim;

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
