//! `catena log ...`: inspect recorded MCAP logs.

use std::path::PathBuf;
use std::process::ExitCode;

use catena_bus::read_log_info;

#[derive(clap::Subcommand, Debug)]
pub enum LogCommand {
    /// Topics, schemas, message counts and time span of a log. A log cut short (a killed run)
    /// is read up to its last complete chunk; a damaged one (a bad CRC) as far as it is sound,
    /// with exit 1.
    Info {
        /// The log, e.g. runs/<run>/log.mcap (or the run directory).
        path: PathBuf,
    },
    /// Messages of some topics as JSON lines: {"t_s": bus time, "topic": .., "msg": ..}.
    /// A log cut short is read up to its last complete chunk (said on stderr); a damaged one
    /// as far as it is sound, with an error and exit 1.
    Dump {
        /// The log, e.g. runs/<run>/log.mcap (or the run directory).
        path: PathBuf,
        /// Topic to print (repeat for several); a trailing `*` matches a prefix, e.g.
        /// `sensors/*`. Required: the FLS images alone are hundreds of MB.
        #[arg(long = "topic", short = 't', required = true)]
        topics: Vec<String>,
        /// Only messages at or after this bus time, s.
        #[arg(long, default_value_t = 0.0)]
        from_s: f64,
        /// Only messages at or before this bus time, s.
        #[arg(long, default_value_t = f64::INFINITY)]
        to_s: f64,
    },
}

pub fn run(c: LogCommand) -> anyhow::Result<ExitCode> {
    match c {
        LogCommand::Info { path } => info(path),
        LogCommand::Dump {
            path,
            topics,
            from_s,
            to_s,
        } => dump(path, &topics, from_s, to_s),
    }
}

fn fmt_time(ns: u64) -> String {
    format!("{:.3} s", ns as f64 * 1e-9)
}

fn log_path(path: PathBuf) -> PathBuf {
    if path.is_dir() {
        path.join("log.mcap")
    } else {
        path
    }
}

/// True when `topic` is one of `patterns` (a trailing `*` matches a prefix).
fn topic_matches(patterns: &[String], topic: &str) -> bool {
    patterns.iter().any(|p| match p.strip_suffix('*') {
        Some(prefix) => topic.starts_with(prefix),
        None => p == topic,
    })
}

fn dump(path: PathBuf, topics: &[String], from_s: f64, to_s: f64) -> anyhow::Result<ExitCode> {
    use std::io::Write;
    if from_s.is_nan() || to_s.is_nan() || from_s > to_s {
        anyhow::bail!("--from-s {from_s} must not be after --to-s {to_s}");
    }
    let path = log_path(path);
    let stdout = std::io::stdout();
    let mut out = std::io::BufWriter::new(stdout.lock());
    let mut write_error = None;
    let mut printed = 0u64;
    // Every topic of the log, to say which pattern matches none.
    let mut seen: std::collections::BTreeSet<String> = Default::default();
    let problem = catena_bus::read_log_messages(
        &path,
        |t| {
            seen.insert(t.to_string());
            topic_matches(topics, t)
        },
        |m| {
            let t_s = m.log_time_ns as f64 * 1e-9;
            if write_error.is_some() || t_s < from_s || t_s > to_s {
                return;
            }
            let msg = if m.message_encoding == "json" {
                serde_json::from_slice::<serde_json::Value>(m.data).unwrap_or_else(
                    |e| serde_json::json!({ "undecodable": e.to_string(), "bytes": m.data.len() }),
                )
            } else {
                serde_json::json!({ "encoding": m.message_encoding, "bytes": m.data.len() })
            };
            let line = serde_json::json!({ "t_s": t_s, "topic": m.topic, "msg": msg });
            if let Err(e) = writeln!(out, "{line}") {
                write_error = Some(e);
            }
            printed += 1;
        },
    )?;
    // Like every command's output: `main` exits quietly for a closed pipe (`| head`).
    if let Some(e) = write_error {
        return Err(super::StdoutError(e).into());
    }
    out.flush().map_err(super::StdoutError)?;
    let damaged = problem.as_ref().is_some_and(|p| p.damaged);
    if let Some(p) = &problem {
        if p.damaged {
            eprintln!("error: {}: {p}", path.display());
        } else {
            eprintln!("{}: truncated: {p}", path.display());
        }
    }
    let unmatched: Vec<&String> = topics
        .iter()
        .filter(|p| {
            !seen
                .iter()
                .any(|t| topic_matches(std::slice::from_ref(*p), t))
        })
        .collect();
    if !unmatched.is_empty() {
        let names: Vec<&str> = seen.iter().map(String::as_str).collect();
        anyhow::bail!(
            "{}: no topic {} in this log{}; its topics: {}",
            path.display(),
            unmatched
                .iter()
                .map(|p| format!("'{p}'"))
                .collect::<Vec<_>>()
                .join(", "),
            catena_engine::did_you_mean(unmatched[0], names.iter().copied()),
            names.join(", ")
        );
    }
    if printed == 0 {
        eprintln!(
            "{}: no message on {} (see `catena log info`)",
            path.display(),
            topics.join(", ")
        );
    }
    // A damaged log was read as far as it is sound, and the command says so: exit 1.
    Ok(if damaged {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    })
}

fn info(path: PathBuf) -> anyhow::Result<ExitCode> {
    let path = log_path(path);
    let info = read_log_info(&path)?;
    outln!(
        "file:      {} ({} bytes)",
        info.path.display(),
        info.file_bytes
    );
    match (info.start_ns, info.end_ns) {
        (Some(a), Some(b)) => outln!(
            "time:      {} .. {} (bus time; {} long)",
            fmt_time(a),
            fmt_time(b),
            fmt_time(b.saturating_sub(a))
        ),
        _ => outln!("time:      (no messages)"),
    }
    outln!("messages:  {}", info.messages);
    match &info.problem {
        None => outln!("state:     complete"),
        Some(p) if p.damaged => outln!("state:     {p}"),
        Some(p) => outln!("state:     truncated: {p}"),
    }
    for (name, entries) in &info.metadata {
        let text: Vec<String> = entries.iter().map(|(k, v)| format!("{k}={v}")).collect();
        outln!("metadata:  {name}: {}", text.join(" "));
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
    outln!();
    outln!(
        "{:<w_topic$}  {:<w_schema$}  {:>9}  {:>11}  {:>11}",
        "topic",
        "schema",
        "messages",
        "first",
        "last"
    );
    for t in &info.topics {
        let (first, last) = if t.messages > 0 {
            (fmt_time(t.first_ns), fmt_time(t.last_ns))
        } else {
            ("-".into(), "-".into())
        };
        outln!(
            "{:<w_topic$}  {:<w_schema$}  {:>9}  {:>11}  {:>11}",
            t.topic,
            t.schema,
            t.messages,
            first,
            last
        );
    }
    Ok(match &info.problem {
        Some(p) if p.damaged => ExitCode::FAILURE,
        _ => ExitCode::SUCCESS,
    })
}
