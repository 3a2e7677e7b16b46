//! Under construction (see cli/mod.rs for the owner).
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct NodeArgs {
    /// Everything, until the owner defines the real arguments.
    pub rest: Vec<String>,
}

pub fn run(_a: NodeArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("node: under construction")
}
