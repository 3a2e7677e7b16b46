//! Under construction (see cli/mod.rs for the owner).
use std::process::ExitCode;

#[derive(clap::Subcommand)]
pub enum SimCommand {
    /// Placeholder until the owner defines the real subcommands.
    Pending,
}

pub fn run(_c: SimCommand) -> anyhow::Result<ExitCode> {
    anyhow::bail!("sim: under construction")
}
