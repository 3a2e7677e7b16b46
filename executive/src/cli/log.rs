//! Under construction (see cli/mod.rs for the owner).
use std::process::ExitCode;

#[derive(clap::Subcommand)]
pub enum LogCommand {
    /// Placeholder until the owner defines the real subcommands.
    Pending,
}

pub fn run(_c: LogCommand) -> anyhow::Result<ExitCode> {
    anyhow::bail!("log: under construction")
}
