//! `catena eval mission MISSION --seeds 1-7 [--world W]...`: a mission run over several seeds
//! and worlds, summarised in one table.
//!
//! Each run is a `catena run` of its own (this executable, in a child process, with
//! `--no-record` unless `--record`), in a folder of its own under the batch folder; the
//! table is read from the runs' `report.json`. Runs step in lockstep on the simulator's
//! clock, so `--jobs` changes the wall time only: a seed gives the same report whatever runs
//! beside it. The batch folder gets `summary.json` (written whole or not at all) and each
//! run's console output as `<run>.log`.
//!
//! A run that ends without a report (a process that died, a bad `--set`) is reported with the
//! last line it printed; no new run starts after it, the ones already started finish, and the
//! command exits 1. A mission that ends in failure is a result, not an error: exit 0.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitCode, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use serde::Serialize;
use serde_json::Value;

#[derive(clap::Args)]
pub struct MissionArgs {
    /// Mission: a tree file (e.g. trees/horizontal.yaml) or a mission name.
    pub mission: String,
    /// Seeds: `N`, `A-B` (inclusive) or a comma-separated list of those (`1-5,9`).
    #[arg(long, default_value = "1")]
    pub seeds: String,
    /// World (repeatable: every seed is run in every world).
    #[arg(long = "world", default_value = "harbor-horizontal")]
    pub worlds: Vec<String>,
    /// A setting for every run, as for `catena run --set` (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
    /// Processes to start in each run, as for `catena run --nodes`.
    #[arg(long, value_delimiter = ',')]
    pub nodes: Vec<String>,
    /// Runs at a time (1..=64).
    #[arg(long, default_value_t = 1)]
    pub jobs: usize,
    /// Batch folder (default runs/eval-<mission>-<n>, first free n).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Keep each run's log.mcap (about 0.5 GB for a horizontal mission).
    #[arg(long)]
    pub record: bool,
    /// Print the summary as JSON instead of the table.
    #[arg(long)]
    pub json: bool,
}

/// Parses a seed list: `N`, `A-B` or comma-separated items of those; duplicates dropped, order
/// kept. At most 10 000 seeds.
pub fn parse_seeds(spec: &str) -> anyhow::Result<Vec<u64>> {
    const MAX: usize = 10_000;
    let mut out: Vec<u64> = Vec::new();
    for item in spec.split(',').map(str::trim) {
        let parse = |s: &str| -> anyhow::Result<u64> {
            s.trim().parse::<u64>().map_err(|_| {
                anyhow::anyhow!(
                    "--seeds: '{s}' in '{spec}' is not a seed (a whole number >= 0); expected N, A-B or a list such as 1-5,9"
                )
            })
        };
        let (a, b) = match item.split_once('-') {
            Some((a, b)) => (parse(a)?, parse(b)?),
            None => {
                let n = parse(item)?;
                (n, n)
            }
        };
        if a > b {
            bail!("--seeds: the range '{item}' in '{spec}' runs backwards");
        }
        if b - a >= MAX as u64 {
            bail!("--seeds: '{spec}' gives more than {MAX} seeds");
        }
        for s in a..=b {
            if !out.contains(&s) {
                out.push(s);
            }
        }
        if out.len() > MAX {
            bail!("--seeds: '{spec}' gives more than {MAX} seeds");
        }
    }
    Ok(out)
}

/// One run of the batch, as read from its report.
#[derive(Debug, Clone, Default, Serialize, PartialEq)]
pub struct RunRow {
    pub world: String,
    pub seed: u64,
    /// Run folder.
    pub dir: PathBuf,
    /// `success` / `failure`, or `no report` when the run ended without one.
    pub outcome: String,
    pub reason: String,
    pub links_total: Option<u64>,
    pub links_visited: Option<u64>,
    pub false_waypoints: Option<u64>,
    /// ... once the navigation error is taken out (no link at all).
    pub false_waypoints_nav_corrected: Option<u64>,
    pub mean_waypoint_error_m: Option<f64>,
    pub mean_visit_error_nav_frame_m: Option<f64>,
    pub cross_track_rms_m: Option<f64>,
    pub cross_track_max_m: Option<f64>,
    pub sim_time_s: Option<f64>,
    pub wall_time_s: Option<f64>,
}

impl RunRow {
    /// The row of a report (`report.json` parsed).
    pub fn from_report(world: &str, seed: u64, dir: &Path, r: &Value) -> Self {
        let f = |k: &str| r.get(k).and_then(Value::as_f64).filter(|v| v.is_finite());
        let u = |k: &str| r.get(k).and_then(Value::as_u64);
        let s = |k: &str| r.get(k).and_then(Value::as_str).unwrap_or("").to_string();
        Self {
            world: world.to_string(),
            seed,
            dir: dir.to_path_buf(),
            outcome: s("outcome"),
            reason: s("reason"),
            links_total: u("links_total"),
            links_visited: u("links_visited"),
            false_waypoints: u("false_waypoints"),
            false_waypoints_nav_corrected: u("false_waypoints_nav_corrected"),
            mean_waypoint_error_m: f("mean_waypoint_error_m"),
            mean_visit_error_nav_frame_m: f("mean_visit_error_nav_frame_m"),
            cross_track_rms_m: f("cross_track_rms_m"),
            cross_track_max_m: f("cross_track_max_m"),
            sim_time_s: f("sim_time_s"),
            wall_time_s: f("wall_time_s"),
        }
    }

    fn without_report(world: &str, seed: u64, dir: &Path, why: String) -> Self {
        Self {
            world: world.to_string(),
            seed,
            dir: dir.to_path_buf(),
            outcome: "no report".into(),
            reason: why,
            ..Self::default()
        }
    }
}

/// The batch's figures over its runs with a report.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Totals {
    pub runs: usize,
    pub successes: usize,
    pub without_report: usize,
    /// Sums over the runs that report links.
    pub links_visited: u64,
    pub links_total: u64,
    /// Runs that visited every link, with no false waypoint.
    pub complete_runs: usize,
    pub false_waypoints: u64,
    pub false_waypoints_nav_corrected: u64,
    /// Means over the runs that have the figure.
    pub mean_waypoint_error_m: Option<f64>,
    pub mean_cross_track_rms_m: Option<f64>,
    pub worst_cross_track_rms_m: Option<f64>,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
}

pub fn totals(rows: &[RunRow]) -> Totals {
    let mean = |v: Vec<f64>| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    let rms: Vec<f64> = rows.iter().filter_map(|r| r.cross_track_rms_m).collect();
    Totals {
        runs: rows.len(),
        successes: rows.iter().filter(|r| r.outcome == "success").count(),
        without_report: rows.iter().filter(|r| r.outcome == "no report").count(),
        links_visited: rows.iter().filter_map(|r| r.links_visited).sum(),
        links_total: rows.iter().filter_map(|r| r.links_total).sum(),
        complete_runs: rows
            .iter()
            .filter(|r| {
                r.links_total.is_some_and(|t| t > 0)
                    && r.links_visited == r.links_total
                    && r.false_waypoints == Some(0)
            })
            .count(),
        false_waypoints: rows.iter().filter_map(|r| r.false_waypoints).sum(),
        false_waypoints_nav_corrected: rows
            .iter()
            .filter_map(|r| r.false_waypoints_nav_corrected)
            .sum(),
        mean_waypoint_error_m: mean(
            rows.iter()
                .filter_map(|r| r.mean_waypoint_error_m)
                .collect(),
        ),
        mean_cross_track_rms_m: mean(rms.clone()),
        worst_cross_track_rms_m: rms.into_iter().reduce(f64::max),
        sim_time_s: rows
            .iter()
            .filter_map(|r| r.sim_time_s)
            .fold(0.0, |a, b| a + b),
        wall_time_s: rows
            .iter()
            .filter_map(|r| r.wall_time_s)
            .fold(0.0, |a, b| a + b),
    }
}

/// The table printed at the end (one line per run, then the totals). `false nc`: the false
/// waypoints once the navigation error is taken out (no link at all, as against a link placed
/// off by the drift).
pub fn table(rows: &[RunRow], t: &Totals) -> String {
    let m = |v: Option<f64>| v.map_or("–".to_string(), |v| format!("{v:.3}"));
    let n = |v: Option<u64>| v.map_or("–".to_string(), |v| v.to_string());
    let mut s = format!(
        "{:<28} {:>5}  {:<9} {:>8} {:>6} {:>8} {:>8} {:>8} {:>8} {:>8}  {}\n",
        "world",
        "seed",
        "outcome",
        "visited",
        "false",
        "false nc",
        "wp err",
        "xt rms",
        "xt max",
        "sim s",
        "reason"
    );
    for r in rows {
        let visited = match (r.links_visited, r.links_total) {
            (Some(v), Some(t)) => format!("{v}/{t}"),
            _ => "–".into(),
        };
        s += &format!(
            "{:<28} {:>5}  {:<9} {:>8} {:>6} {:>8} {:>8} {:>8} {:>8} {:>8}  {}\n",
            r.world,
            r.seed,
            r.outcome,
            visited,
            n(r.false_waypoints),
            n(r.false_waypoints_nav_corrected),
            m(r.mean_waypoint_error_m),
            m(r.cross_track_rms_m),
            m(r.cross_track_max_m),
            r.sim_time_s.map_or("–".into(), |v| format!("{v:.0}")),
            r.reason
        );
    }
    s += &format!(
        "\n{} runs: {} success, {} without a report; links visited {}/{}; {} runs visited every link with no false waypoint; false waypoints {} ({} with the navigation error taken out)\nmean waypoint error {} m; cross-track RMS mean {} m, worst {} m; {:.0} s simulated in {:.0} s of run wall time\n",
        t.runs,
        t.successes,
        t.without_report,
        t.links_visited,
        t.links_total,
        t.complete_runs,
        t.false_waypoints,
        t.false_waypoints_nav_corrected,
        m(t.mean_waypoint_error_m),
        m(t.mean_cross_track_rms_m),
        m(t.worst_cross_track_rms_m),
        t.sim_time_s,
        t.wall_time_s,
    );
    s
}

/// A run folder name: the world's file stem (or name) and the seed.
fn run_name(world: &str, seed: u64) -> String {
    let stem = Path::new(world)
        .file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or(world);
    format!("{}-s{seed}", super::run::folder_safe(stem, "world"))
}

struct Job {
    world: String,
    seed: u64,
    dir: PathBuf,
    log: PathBuf,
}

/// The last non-empty line of a run's console output (its error, when it failed).
fn last_line(log: &Path) -> String {
    std::fs::read_to_string(log)
        .ok()
        .and_then(|t| {
            t.lines()
                .rev()
                .map(|l| l.trim())
                .find(|l| !l.is_empty())
                .map(str::to_string)
        })
        .unwrap_or_else(|| "no output".into())
}

/// The arguments of `catena run` for one run of the batch (`dir`: its `--out`).
fn run_argv(
    a: &MissionArgs,
    world: &str,
    seed: u64,
    dir: Option<&Path>,
) -> Vec<std::ffi::OsString> {
    let mut v: Vec<std::ffi::OsString> = vec![
        a.mission.clone().into(),
        "--world".into(),
        world.into(),
        "--seed".into(),
        seed.to_string().into(),
    ];
    if let Some(d) = dir {
        v.push("--out".into());
        v.push(d.into());
    }
    for s in &a.set {
        v.push("--set".into());
        v.push(s.into());
    }
    if !a.nodes.is_empty() {
        v.push("--nodes".into());
        v.push(a.nodes.join(",").into());
    }
    if !a.record {
        v.push("--no-record".into());
    }
    v
}

/// `catena run`'s arguments alone, to check a batch's runs as `run` would.
#[derive(clap::Parser)]
#[command(name = "catena run")]
struct RunCommand {
    #[command(flatten)]
    args: super::run::RunArgs,
}

/// What every run of the batch would refuse before starting (the mission, `--set`, the
/// worlds, `--nodes`), checked once per world before the first run. The run folders are the
/// batch's own check.
fn check_runs(a: &MissionArgs, seed: u64) -> anyhow::Result<()> {
    use clap::Parser as _;
    for w in &a.worlds {
        let argv = run_argv(a, w, seed, None);
        let parsed = RunCommand::try_parse_from(
            std::iter::once(std::ffi::OsString::from("catena run")).chain(argv),
        )
        .map_err(|e| anyhow::anyhow!("{}", e.to_string().trim_end()))?;
        super::run::prepare(&parsed.args).with_context(|| format!("world {w}"))?;
    }
    Ok(())
}

fn start(exe: &Path, a: &MissionArgs, job: &Job) -> anyhow::Result<Child> {
    let log = std::fs::File::create(&job.log)
        .with_context(|| format!("creating {}", job.log.display()))?;
    let err = log
        .try_clone()
        .with_context(|| format!("opening {}", job.log.display()))?;
    let mut cmd = Command::new(exe);
    cmd.arg("run")
        .args(run_argv(a, &job.world, job.seed, Some(&job.dir)))
        .stdin(Stdio::null())
        .stdout(Stdio::from(log))
        .stderr(Stdio::from(err))
        .spawn()
        .with_context(|| format!("starting {} run", exe.display()))
}

fn finish(job: &Job, status: std::process::ExitStatus) -> RunRow {
    let report = job.dir.join("report.json");
    match std::fs::read_to_string(&report) {
        Ok(text) => match serde_json::from_str::<Value>(&text) {
            Ok(v) => RunRow::from_report(&job.world, job.seed, &job.dir, &v),
            Err(e) => RunRow::without_report(
                &job.world,
                job.seed,
                &job.dir,
                format!("{}: {e}", report.display()),
            ),
        },
        Err(_) => RunRow::without_report(
            &job.world,
            job.seed,
            &job.dir,
            format!(
                "{}: {}",
                status
                    .code()
                    .map_or("killed".to_string(), |c| format!("exit code {c}")),
                last_line(&job.log)
            ),
        ),
    }
}

pub fn run(a: MissionArgs) -> anyhow::Result<ExitCode> {
    let seeds = parse_seeds(&a.seeds)?;
    if !(1..=64).contains(&a.jobs) {
        bail!("--jobs must be within 1..=64, got {}", a.jobs);
    }
    if a.worlds.is_empty() {
        bail!("--world: no world given");
    }
    super::run::check_mission_exists(&a.mission)?;
    let exe = std::env::current_exe().context("locating the catena executable")?;
    if let Some(d) = &a.out {
        if d.join("summary.json").exists() {
            bail!(
                "{} exists: give an empty --out, or remove it (a batch never writes over another)",
                d.join("summary.json").display()
            );
        }
    }
    check_runs(&a, seeds.first().copied().unwrap_or(1))?;
    let out = match &a.out {
        Some(d) => {
            std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
            d.clone()
        }
        None => {
            super::run::first_free_dir(&format!("eval-{}", super::run::mission_stem(&a.mission)))?
        }
    };
    let mut queue: VecDeque<Job> = VecDeque::new();
    for w in &a.worlds {
        for &s in &seeds {
            let name = run_name(w, s);
            let dir = out.join(&name);
            if dir.exists() {
                bail!(
                    "{} exists: give an empty --out, or remove it (a batch never writes over a run)",
                    dir.display()
                );
            }
            queue.push_back(Job {
                world: w.clone(),
                seed: s,
                log: out.join(format!("{name}.log")),
                dir,
            });
        }
    }
    let total = queue.len();
    eprintln!(
        "catena eval mission: {total} runs of {} ({} worlds x {} seeds), {} at a time, in {}",
        a.mission,
        a.worlds.len(),
        seeds.len(),
        a.jobs,
        out.display()
    );
    let began = Instant::now();
    let mut running: Vec<(Job, Child)> = Vec::new();
    let mut rows: Vec<RunRow> = Vec::new();
    let mut stop = false;
    while !queue.is_empty() || !running.is_empty() {
        while !stop && running.len() < a.jobs {
            let Some(job) = queue.pop_front() else { break };
            let child = start(&exe, &a, &job)?;
            running.push((job, child));
        }
        let mut i = 0;
        let mut progressed = false;
        while i < running.len() {
            let done = running[i]
                .1
                .try_wait()
                .with_context(|| format!("waiting for run {}", running[i].0.dir.display()))?;
            match done {
                Some(status) => {
                    let (job, _) = running.swap_remove(i);
                    let row = finish(&job, status);
                    eprintln!(
                        "[{}/{total}] {} seed {}: {}{}",
                        rows.len() + 1,
                        row.world,
                        row.seed,
                        row.outcome,
                        match (row.links_visited, row.links_total) {
                            (Some(v), Some(t)) if t > 0 => format!(", {v}/{t} links visited"),
                            _ if row.outcome == "no report" => format!(": {}", row.reason),
                            _ => String::new(),
                        }
                    );
                    if row.outcome == "no report" && !stop {
                        stop = true;
                        if !queue.is_empty() {
                            eprintln!(
                                "catena eval mission: a run ended without a report; no new run starts ({} not run)",
                                queue.len()
                            );
                        }
                    }
                    rows.push(row);
                    progressed = true;
                }
                None => i += 1,
            }
        }
        if stop {
            queue.clear();
        }
        if !progressed {
            std::thread::sleep(Duration::from_millis(100));
        }
    }
    // Table order: worlds, then seeds, as asked.
    let order = |r: &RunRow| {
        (
            a.worlds.iter().position(|w| *w == r.world).unwrap_or(0),
            seeds.iter().position(|s| *s == r.seed).unwrap_or(0),
        )
    };
    rows.sort_by_key(order);
    let t = totals(&rows);
    let summary = serde_json::json!({
        "mission": a.mission,
        "worlds": a.worlds,
        "seeds": seeds,
        "set": a.set,
        "runs": rows,
        "totals": t,
        "batch_wall_time_s": began.elapsed().as_secs_f64(),
    });
    let text = serde_json::to_string_pretty(&summary).context("encoding summary.json")?;
    crate::report::write_atomic(&out.join("summary.json"), text.as_bytes())?;
    if a.json {
        outln!("{text}");
    } else {
        out!("{}", table(&rows, &t));
        outln!("summary: {}", out.join("summary.json").display());
    }
    if t.without_report > 0 || rows.len() < total {
        eprintln!(
            "catena eval mission: {} of {total} runs gave no report and {} did not run (see the .log files in {})",
            t.without_report,
            total - rows.len(),
            out.display()
        );
        return Ok(ExitCode::FAILURE);
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_lists_ranges_and_mixes_parse_in_order_without_duplicates() {
        assert_eq!(parse_seeds("3").unwrap(), vec![3]);
        assert_eq!(parse_seeds("1-4").unwrap(), vec![1, 2, 3, 4]);
        assert_eq!(parse_seeds("5, 1-3,2,9").unwrap(), vec![5, 1, 2, 3, 9]);
    }

    #[test]
    fn bad_seed_lists_say_which_item_is_wrong() {
        let e = parse_seeds("1-3,x").unwrap_err().to_string();
        assert!(e.contains("'x'") && e.contains("--seeds"), "{e}");
        let e = parse_seeds("7-2").unwrap_err().to_string();
        assert!(e.contains("backwards") && e.contains("7-2"), "{e}");
        let e = parse_seeds("").unwrap_err().to_string();
        assert!(e.contains("not a seed"), "{e}");
        let e = parse_seeds("0-99999999999").unwrap_err().to_string();
        assert!(e.contains("more than"), "{e}");
        assert!(parse_seeds("-1").is_err());
    }

    fn row(visited: u64, total: u64, false_wp: u64, rms: Option<f64>) -> RunRow {
        let report = serde_json::json!({
            "outcome": "success", "reason": "", "links_total": total,
            "links_visited": visited, "false_waypoints": false_wp,
            // One in five of them is no link at all once the drift is taken out.
            "false_waypoints_nav_corrected": false_wp / 5,
            "mean_waypoint_error_m": 0.1, "cross_track_rms_m": rms,
            "sim_time_s": 100.0, "wall_time_s": 10.0,
        });
        RunRow::from_report("w", 1, Path::new("d"), &report)
    }

    #[test]
    fn totals_sum_links_and_count_only_complete_runs_with_no_false_waypoint() {
        let rows = vec![
            row(13, 13, 0, Some(0.06)),
            row(13, 13, 5, Some(0.5)),
            row(11, 13, 0, None),
            RunRow::without_report("w", 4, Path::new("d"), "exit 1: boom".into()),
        ];
        let t = totals(&rows);
        assert_eq!(t.runs, 4);
        assert_eq!(t.successes, 3);
        assert_eq!(t.without_report, 1);
        assert_eq!((t.links_visited, t.links_total), (37, 39));
        assert_eq!(t.complete_runs, 1);
        assert_eq!(t.false_waypoints, 5);
        assert_eq!(t.false_waypoints_nav_corrected, 1);
        assert!((t.mean_cross_track_rms_m.unwrap() - 0.28).abs() < 1e-12);
        assert_eq!(t.worst_cross_track_rms_m, Some(0.5));
        assert!((t.sim_time_s - 300.0).abs() < 1e-9);
        let text = table(&rows, &t);
        assert!(text.contains("13/13") && text.contains("no report") && text.contains("boom"));
        assert!(text.contains("links visited 37/39"), "{text}");
        assert!(
            text.contains("false waypoints 5 (1 with the navigation"),
            "{text}"
        );
    }

    #[test]
    fn a_report_without_chain_figures_gives_dashes_not_zeros() {
        let r = RunRow::from_report(
            "w",
            2,
            Path::new("d"),
            &serde_json::json!({"outcome": "failure", "reason": "chain_not_found",
                "cross_track_rms_m": null, "links_total": 13, "links_visited": 0}),
        );
        assert_eq!(r.cross_track_rms_m, None);
        assert_eq!(r.mean_waypoint_error_m, None);
        let t = totals(std::slice::from_ref(&r));
        assert_eq!(t.mean_cross_track_rms_m, None);
        assert_eq!(t.complete_runs, 0);
        assert!(table(&[r], &t).contains("chain_not_found"));
    }

    #[test]
    fn run_folders_are_named_after_the_world_and_seed() {
        assert_eq!(run_name("harbor-horizontal", 3), "harbor-horizontal-s3");
        assert_eq!(run_name("/tmp/my world.yaml", 12), "my-world-s12");
    }
}
