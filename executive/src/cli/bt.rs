//! validate / show / nodes / test. Owner: executive engine.
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
pub struct ValidateArgs {
    /// Mission files.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
}
#[derive(clap::Args)]
pub struct ShowArgs {
    pub file: PathBuf,
    /// Print Graphviz instead of an indented tree.
    #[arg(long)]
    pub dot: bool,
}
#[derive(clap::Args)]
pub struct NodesArgs {
    #[arg(long)]
    pub json: bool,
}
#[derive(clap::Args)]
pub struct TestArgs {
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
}

pub fn validate(_a: ValidateArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("validate: under construction")
}
pub fn show(_a: ShowArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("show: under construction")
}
pub fn nodes(_a: NodesArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("nodes: under construction")
}
pub fn test(_a: TestArgs) -> anyhow::Result<ExitCode> {
    anyhow::bail!("test: under construction")
}
