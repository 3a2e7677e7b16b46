//! `catena log ...`: inspect recorded MCAP logs.

use std::path::PathBuf;
use std::process::ExitCode;

use catena_bus::read_log_info;

#[derive(clap::Subcommand, Debug)]
pub enum LogCommand {
    /// Topics, schemas, message counts and time span of a log. A log cut short (a killed run)
    /// is read up to its last complete chunk.
    Info {
        /// The log, e.g. runs/<run>/log.mcap (or the run directory).
        path: PathBuf,
    },
}

pub fn run(c: LogCommand) -> anyhow::Result<ExitCode> {
    match c {
        LogCommand::Info { path } => info(path),
    }
}

fn fmt_time(ns: u64) -> String {
    format!("{:.3} s", ns as f64 * 1e-9)
}

fn info(path: PathBuf) -> anyhow::Result<ExitCode> {
    let path = if path.is_dir() {
        path.join("log.mcap")
    } else {
        path
    };
    let info = read_log_info(&path)?;
    println!(
        "file:      {} ({} bytes)",
        info.path.display(),
        info.file_bytes
    );
    match (info.start_ns, info.end_ns) {
        (Some(a), Some(b)) => println!(
            "time:      {} .. {} (bus time; {} long)",
            fmt_time(a),
            fmt_time(b),
            fmt_time(b.saturating_sub(a))
        ),
        _ => println!("time:      (no messages)"),
    }
    println!("messages:  {}", info.messages);
    match &info.problem {
        None => println!("state:     complete"),
        Some(p) => println!("state:     truncated: {p}"),
    }
    for (name, entries) in &info.metadata {
        let text: Vec<String> = entries.iter().map(|(k, v)| format!("{k}={v}")).collect();
        println!("metadata:  {name}: {}", text.join(" "));
    }
    let w_topic = info
        .topics
        .iter()
        .map(|t| t.topic.len())
        .max()
        .unwrap_or(5)
        .max(5);
    let w_schema = info
        .topics
        .iter()
        .map(|t| t.schema.len())
        .max()
        .unwrap_or(6)
        .max(6);
    println!();
    println!(
        "{:<w_topic$}  {:<w_schema$}  {:>9}  {:>11}  {:>11}",
        "topic", "schema", "messages", "first", "last"
    );
    for t in &info.topics {
        let (first, last) = if t.messages > 0 {
            (fmt_time(t.first_ns), fmt_time(t.last_ns))
        } else {
            ("-".into(), "-".into())
        };
        println!(
            "{:<w_topic$}  {:<w_schema$}  {:>9}  {:>11}  {:>11}",
            t.topic, t.schema, t.messages, first, last
        );
    }
    Ok(ExitCode::SUCCESS)
}
