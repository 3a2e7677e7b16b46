//! Under construction (see cli/mod.rs for the owner).
use std::process::ExitCode;

#[derive(clap::Subcommand)]
pub enum EvalCommand {
    /// Placeholder until the owner defines the real subcommands.
    Pending,
}

pub fn run(_c: EvalCommand) -> anyhow::Result<ExitCode> {
    anyhow::bail!("eval: under construction")
}
