//! `catena`: one binary for the mission executive, every vehicle-side process, the
//! simulator and the evaluation tools.
//!
//! Each subcommand lives in its own module under `cli/`; this file only parses and dispatches.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cli;
mod launch;
mod mission;
mod report;

#[derive(Parser)]
#[command(
    name = "catena",
    version,
    about = "Find, follow and map a mooring chain with sonar: mission executive, vehicle processes and simulator",
    propagate_version = true
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Check mission files (and their includes) without running them; exit 1 on any error.
    Validate(cli::bt::ValidateArgs),
    /// Print a mission's tree (indented, or Graphviz with --dot).
    Show(cli::bt::ShowArgs),
    /// List every node kind with its ports.
    Nodes(cli::bt::NodesArgs),
    /// Run *.test.yaml tree tests against mocked leaves.
    Test(cli::bt::TestArgs),
    /// Run a mission: start the vehicle processes (the simulator by default) and tick the tree.
    Run(cli::run::RunArgs),
    /// Run one vehicle-side process alone, as on the vehicle.
    Node(cli::node::NodeArgs),
    /// Inspect recorded logs.
    #[command(subcommand)]
    Log(cli::log::LogCommand),
    /// Simulator tools: render sensor images, validate worlds.
    #[command(subcommand)]
    Sim(cli::sim::SimCommand),
    /// Offline evaluation against simulated ground truth.
    #[command(subcommand)]
    Eval(cli::eval::EvalCommand),
}

fn main() -> ExitCode {
    cli::init_tracing();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Validate(a) => cli::bt::validate(a),
        Command::Show(a) => cli::bt::show(a),
        Command::Nodes(a) => cli::bt::nodes(a),
        Command::Test(a) => cli::bt::test(a),
        Command::Run(a) => cli::run::run(a),
        Command::Node(a) => cli::node::run(a),
        Command::Log(c) => cli::log::run(c),
        Command::Sim(c) => cli::sim::run(c),
        Command::Eval(c) => cli::eval::run(c),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            if let Some(out) = e.downcast_ref::<cli::StdoutError>() {
                if out.0.kind() == std::io::ErrorKind::BrokenPipe {
                    // The reader stopped reading (`catena nodes | head`): nothing to say.
                    return ExitCode::from(141);
                }
            }
            // Load errors come located and already say `file:line:col: error: ...`.
            let msg = format!("{e:#}");
            let located = msg.lines().next().is_some_and(|l| l.contains(": error: "));
            if located {
                eprintln!("{msg}");
            } else {
                eprintln!("error: {msg}");
            }
            ExitCode::FAILURE
        }
    }
}
