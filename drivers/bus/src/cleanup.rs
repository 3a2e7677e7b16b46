//! Removal of a namespace's iceoryx2 files: after a run (every process gone) and, at the next
//! start, of namespaces whose processes were all killed.
//!
//! Every file of a namespace starts with [`file_prefix`] (`catena_<ns>_`): shared-memory
//! segments in `/dev/shm`, service, node and event files under the iceoryx2 root
//! (`/tmp/iceoryx2`). Node directories (`nodes/<id>/`) are removed when emptied.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use iceoryx2::node::{Node, NodeState, NodeView};
use iceoryx2::prelude::*;

use crate::error::BusError;
use crate::node::{file_prefix, iceoryx_config, validate_namespace};

/// Where iceoryx2 keeps shared memory.
pub const SHM_DIR: &str = "/dev/shm";

/// The iceoryx2 root directory (service, node and event files).
pub fn iceoryx_root() -> PathBuf {
    let config = iceoryx2::config::Config::default();
    PathBuf::from(String::from_utf8_lossy(config.global.root_path().as_bytes()).into_owned())
}

/// What a namespace cleanup found.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CleanupReport {
    pub alive_nodes: usize,
    pub dead_nodes_removed: usize,
    /// Nodes whose state could not be read or whose removal failed (e.g. another process was
    /// cleaning them at that moment): while there are any, no file is swept.
    pub unclear_nodes: usize,
    pub files_removed: usize,
}

impl CleanupReport {
    /// Whether the cleanup had the last word: no node alive, none unclear (the sweep ran).
    pub fn swept(&self) -> bool {
        self.alive_nodes == 0 && self.unclear_nodes == 0
    }
}

fn walk(dir: &Path, out: &mut Vec<PathBuf>, depth: usize) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    for e in rd.flatten() {
        let p = e.path();
        match e.file_type() {
            Ok(t) if t.is_dir() && depth > 0 => walk(&p, out, depth - 1),
            Ok(_) => out.push(p),
            Err(_) => {}
        }
    }
}

/// Every file of every namespace-looking prefix, in /dev/shm and the iceoryx2 root.
fn all_files() -> Vec<PathBuf> {
    let mut v = Vec::new();
    walk(Path::new(SHM_DIR), &mut v, 0);
    walk(&iceoryx_root(), &mut v, 3);
    v.sort();
    v
}

fn name_of(p: &Path) -> Option<&str> {
    p.file_name().and_then(|n| n.to_str())
}

/// Files of `namespace` that exist now (sorted).
pub fn namespace_files(namespace: &str) -> Vec<PathBuf> {
    let prefix = file_prefix(namespace);
    all_files()
        .into_iter()
        .filter(|p| name_of(p).is_some_and(|n| n.starts_with(&prefix)))
        .collect()
}

fn remove_files(files: &[PathBuf]) -> usize {
    let mut n = 0;
    let mut dirs = BTreeSet::new();
    for f in files {
        match std::fs::remove_file(f) {
            Ok(()) => n += 1,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => tracing::debug!("removing {}: {e}", f.display()),
        }
        if let Some(d) = f.parent() {
            dirs.insert(d.to_path_buf());
        }
    }
    // Node directories (nodes/<id>) that are now empty. Never the top-level directories.
    let root = iceoryx_root();
    let keep: BTreeSet<PathBuf> = [
        PathBuf::from(SHM_DIR),
        root.clone(),
        root.join("nodes"),
        root.join("services"),
    ]
    .into_iter()
    .collect();
    for d in dirs {
        let norm = PathBuf::from(d.to_string_lossy().trim_end_matches('/'));
        let is_top = keep
            .iter()
            .any(|k| norm == Path::new(k.to_string_lossy().trim_end_matches('/')));
        if !is_top {
            let _ = std::fs::remove_dir(&d); // fails (harmlessly) unless empty
        }
    }
    n
}

/// Cleans `namespace`: removes the stale resources of its dead nodes (iceoryx2's own
/// cleanup) and, if no node of it is alive any more, every remaining file of its prefix.
pub fn clean_namespace(namespace: &str) -> Result<CleanupReport, BusError> {
    validate_namespace(namespace)?;
    let config = iceoryx_config(namespace)?;
    let mut report = CleanupReport::default();
    let mut unclear = 0usize;
    let listed = Node::<ipc::Service>::list(&config, |state| {
        match state {
            NodeState::Alive(_) => report.alive_nodes += 1,
            // A node killed before it wrote its details (its config among them): iceoryx2's
            // cleanup would fall back to the process's global config, which is this
            // namespace's only in a process that opened a node of it; the sweep below
            // removes its files.
            NodeState::Dead(dead) if dead.details().is_none() => {
                tracing::debug!("namespace {namespace}: dead node without details");
            }
            NodeState::Dead(dead) => match dead.try_remove_stale_resources() {
                Ok(()) => report.dead_nodes_removed += 1,
                Err(e) => {
                    tracing::debug!("namespace {namespace}: dead node not removed: {e:?}");
                    unclear += 1;
                }
            },
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => unclear += 1,
        }
        CallbackProgression::Continue
    });
    if let Err(e) = listed {
        tracing::debug!("namespace {namespace}: listing nodes failed: {e:?}");
        unclear += 1;
    }
    report.unclear_nodes = unclear;
    if report.swept() {
        report.files_removed = remove_files(&namespace_files(namespace));
    }
    Ok(report)
}

/// [`clean_namespace`] until the namespace has no file left, every 20 ms for at most `limit`,
/// while `retry` says the last report is worth another try. Another process may be removing
/// the same dead nodes at that moment (then neither sweeps), or a dying process may still hold
/// its nodes. Returns the last report.
pub fn clean_namespace_retrying(
    namespace: &str,
    limit: Duration,
    retry: impl Fn(&CleanupReport) -> bool,
) -> Result<CleanupReport, BusError> {
    let deadline = std::time::Instant::now() + limit;
    loop {
        let report = clean_namespace(namespace)?;
        if namespace_files(namespace).is_empty()
            || !retry(&report)
            || std::time::Instant::now() >= deadline
        {
            return Ok(report);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// How many nodes of `namespace` are alive now (read only: nothing is cleaned). Every bus
/// process has two: its node and its heartbeat thread's.
pub fn alive_nodes(namespace: &str) -> Result<usize, BusError> {
    let config = iceoryx_config(namespace)?;
    let mut alive = 0usize;
    Node::<ipc::Service>::list(&config, |state| {
        if matches!(state, NodeState::Alive(_)) {
            alive += 1;
        }
        CallbackProgression::Continue
    })
    .map_err(|e| BusError::iox(format!("listing the nodes of namespace {namespace}"), e))?;
    Ok(alive)
}

/// Namespaces that have files now (from file names `catena_<ns>_...`), sorted.
pub fn namespaces_present() -> Vec<String> {
    let mut set = BTreeSet::new();
    for p in all_files() {
        if let Some(rest) = name_of(&p).and_then(|n| n.strip_prefix("catena_")) {
            if let Some((ns, _)) = rest.split_once('_') {
                if validate_namespace(ns).is_ok() {
                    set.insert(ns.to_string());
                }
            }
        }
    }
    set.into_iter().collect()
}

/// Cleans the leftovers of runs that were killed: every namespace (except `except`) whose
/// nodes are all dead. A namespace with no node files at all is only cleaned when all its
/// files are older than `min_orphan_age` (a run that is starting right now has files but no
/// node yet). Returns the namespaces cleaned.
pub fn clean_stale_namespaces(except: &[&str], min_orphan_age: Duration) -> Vec<String> {
    let mut cleaned = Vec::new();
    for ns in namespaces_present() {
        if except.contains(&ns.as_str()) {
            continue;
        }
        let Ok(config) = iceoryx_config(&ns) else {
            continue;
        };
        let mut alive = 0usize;
        let mut dead = 0usize;
        let mut other = 0usize;
        let _ = Node::<ipc::Service>::list(&config, |state| {
            match state {
                NodeState::Alive(_) => alive += 1,
                NodeState::Dead(_) => dead += 1,
                _ => other += 1,
            }
            CallbackProgression::Continue
        });
        if alive > 0 || other > 0 {
            continue;
        }
        if dead == 0 {
            let now = SystemTime::now();
            let young = namespace_files(&ns).iter().any(|f| {
                std::fs::metadata(f)
                    .and_then(|m| m.modified())
                    .map(|t| now.duration_since(t).unwrap_or_default() < min_orphan_age)
                    .unwrap_or(true)
            });
            if young {
                continue;
            }
        }
        match clean_namespace(&ns) {
            Ok(r) if r.alive_nodes == 0 => {
                tracing::info!(
                    "removed stale bus files of namespace '{ns}' ({} dead nodes, {} files)",
                    r.dead_nodes_removed,
                    r.files_removed
                );
                cleaned.push(ns);
            }
            Ok(_) => {}
            Err(e) => tracing::debug!("cleaning namespace {ns}: {e}"),
        }
    }
    cleaned
}
