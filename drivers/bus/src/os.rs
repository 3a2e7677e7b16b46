//! The few operating-system services the runtime and the launcher need: termination signals,
//! clocks, and child-process control (process group, parent-death signal, SIGTERM).
//!
//! Linux only (like iceoryx2's shared-memory layout used here).

use std::os::unix::process::CommandExt;
use std::process::Command;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::sync::Once;

static SHUTDOWN: AtomicBool = AtomicBool::new(false);
static LAST_SIGNAL: AtomicI32 = AtomicI32::new(0);
static INSTALL: Once = Once::new();

extern "C" fn on_signal(sig: libc::c_int) {
    // Only async-signal-safe work: two atomic stores.
    LAST_SIGNAL.store(sig, Ordering::SeqCst);
    SHUTDOWN.store(true, Ordering::SeqCst);
}

/// Installs SIGINT/SIGTERM handlers (once per process) that only raise the shutdown flag, so
/// every wait in the runtime returns and the process can clean up its shared memory.
/// iceoryx2's own signal handling is disabled on every node this crate creates.
pub fn install_signal_handlers() {
    INSTALL.call_once(|| {
        for sig in [libc::SIGINT, libc::SIGTERM] {
            // SAFETY: a zeroed sigaction with a plain handler and an empty mask is valid; the
            // handler only touches atomics.
            unsafe {
                let mut action: libc::sigaction = std::mem::zeroed();
                action.sa_sigaction = on_signal as *const () as libc::sighandler_t;
                action.sa_flags = libc::SA_RESTART;
                libc::sigemptyset(&mut action.sa_mask);
                if libc::sigaction(sig, &action, std::ptr::null_mut()) != 0 {
                    tracing::warn!(
                        "could not install the handler for signal {sig}: {}",
                        std::io::Error::last_os_error()
                    );
                }
            }
        }
    });
}

/// True once SIGINT/SIGTERM arrived or [`request_shutdown`] was called.
pub fn shutdown_requested() -> bool {
    SHUTDOWN.load(Ordering::SeqCst)
}

/// The signal that raised the shutdown flag (0 = none or programmatic).
pub fn shutdown_signal() -> i32 {
    LAST_SIGNAL.load(Ordering::SeqCst)
}

/// Raises the shutdown flag from code (every bus wait in this process returns).
pub fn request_shutdown() {
    SHUTDOWN.store(true, Ordering::SeqCst);
}

/// Lowers the shutdown flag again (a launcher that handles a Ctrl-C by stopping in order
/// clears it so its last bus waits work; a second Ctrl-C raises it again).
pub fn clear_shutdown() {
    SHUTDOWN.store(false, Ordering::SeqCst);
}

/// Makes the calling thread a background worker: raises its nice value by `increment`
/// (Linux: per thread; threads it starts inherit it). A lockstep step waits for every
/// process's main thread in turn, each woken by the one before; a CPU-bound worker (the FLS
/// renderer, the detector) that runs at the same priority delays every one of those wake-ups
/// on a busy host, while a niced one yields the core at once and takes it back when the step
/// waits. Raising the nice value needs no privilege; the new value is returned, or the OS
/// error (the thread then runs as before).
pub fn make_background_thread(increment: i32) -> Result<i32, std::io::Error> {
    let target = (thread_nice()? + increment).clamp(-20, 19);
    // SAFETY: a plain syscall on the calling thread, no pointers.
    if unsafe { libc::setpriority(libc::PRIO_PROCESS, own_tid(), target) } != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(target)
}

fn own_tid() -> libc::id_t {
    // SAFETY: gettid takes no arguments and cannot fail.
    unsafe { libc::syscall(libc::SYS_gettid) as libc::id_t }
}

/// The calling thread's nice value.
pub fn thread_nice() -> Result<i32, std::io::Error> {
    // SAFETY: plain syscalls on the calling thread; errno is the thread's own.
    unsafe {
        *libc::__errno_location() = 0;
        let v = libc::getpriority(libc::PRIO_PROCESS, own_tid());
        if v == -1 && *libc::__errno_location() != 0 {
            return Err(std::io::Error::last_os_error());
        }
        Ok(v)
    }
}

/// The nice increment of the background workers of a lockstep run: `CATENA_WORKER_NICE`
/// (0..=19; 0 leaves them at the main threads' priority), default 19. Main job, seed 1,
/// `--no-record`, 2-core VM, six pairs alternating: 0 gave 42.1-54.9 s (mean 48.5 s), 19 gave
/// 41.1-52.2 s (mean 43.9 s), 19 faster in every pair.
pub fn worker_nice() -> i32 {
    std::env::var("CATENA_WORKER_NICE")
        .ok()
        .and_then(|v| v.trim().parse::<i32>().ok())
        .map_or(19, |v| v.clamp(0, 19))
}

/// [`make_background_thread`] by `nice` (nothing for 0), for the thread named `what` (logged
/// at debug level; a failure changes nothing but the speed).
pub fn background_worker(what: &str, nice: i32) {
    if nice <= 0 {
        return;
    }
    match make_background_thread(nice) {
        Ok(v) => tracing::debug!("{what}: worker thread at nice {v}"),
        Err(e) => tracing::debug!("{what}: worker thread priority unchanged: {e}"),
    }
}

/// CLOCK_MONOTONIC in ns: system-wide, so usable to measure latency between processes.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid pointer to a timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Wall time, ns since the UNIX epoch (heartbeats, wall-clock nodes). 0 if the clock is before 1970.
pub fn wall_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}

/// Prepares `cmd` to run as a launched child: in a process group of its own (a terminal Ctrl-C
/// reaches only the launcher, which stops the children in order) and with SIGTERM as its
/// parent-death signal (a launcher killed with SIGKILL still takes its children down).
///
/// The parent-death signal fires when the *thread* that spawned the child exits: spawn from a
/// thread that lives as long as the children (the main thread).
pub fn configure_child(cmd: &mut Command) {
    let parent = std::process::id() as libc::pid_t;
    // SAFETY: the closure runs between fork and exec and only calls async-signal-safe
    // functions (setpgid, prctl, getppid).
    unsafe {
        cmd.pre_exec(move || {
            if libc::setpgid(0, 0) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            if libc::prctl(
                libc::PR_SET_PDEATHSIG,
                libc::SIGTERM as libc::c_ulong,
                0,
                0,
                0,
            ) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            // The parent may already be gone (race between fork and prctl).
            if libc::getppid() != parent {
                return Err(std::io::Error::other("launcher exited during spawn"));
            }
            Ok(())
        });
    }
}

/// The pid of this process's parent now (after the parent dies: the reaper that adopted it).
pub fn parent_pid() -> u32 {
    // SAFETY: plain syscall, always succeeds.
    unsafe { libc::getppid() as u32 }
}

/// Whether the process `parent`, this process's parent when it started, has died or is dying:
/// this process was adopted by another, or `parent`'s main thread has exited (a process killed
/// with SIGKILL loses its main thread first, which fires the children's parent-death signal,
/// while its other threads may still be exiting and holding its files).
pub fn parent_exited(parent: u32) -> bool {
    parent_pid() != parent || main_thread_exited(parent)
}

/// Whether process `pid`'s main thread has exited (a zombie, or no such process).
fn main_thread_exited(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // "pid (comm) state ...": comm may hold spaces and parentheses.
        Ok(stat) => stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().next())
            .is_some_and(|state| matches!(state, "Z" | "X" | "x")),
        Err(_) => true,
    }
}

/// Sends `signal` to process `pid`. Errors (e.g. the process is gone) are returned, not logged.
pub fn send_signal(pid: u32, signal: i32) -> std::io::Result<()> {
    // SAFETY: plain syscall.
    let r = unsafe { libc::kill(pid as libc::pid_t, signal) };
    if r == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Sends `signal` to every process of the process group `pgid` (a child started with
/// [`configure_child`] leads its own group, `pgid` = its pid).
pub fn signal_group(pgid: u32, signal: i32) -> std::io::Result<()> {
    // SAFETY: plain syscall; a negative pid addresses the group.
    let r = unsafe { libc::kill(-(pgid as libc::pid_t), signal) };
    if r == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// SIGTERM, as a number for [`send_signal`].
pub const SIGTERM: i32 = libc::SIGTERM;
/// SIGKILL, as a number for [`send_signal`].
pub const SIGKILL: i32 = libc::SIGKILL;
/// SIGSTOP (freezes a process; tests of liveness), as a number for [`send_signal`].
pub const SIGSTOP: i32 = libc::SIGSTOP;
/// SIGINT, as a number for [`send_signal`].
pub const SIGINT: i32 = libc::SIGINT;

/// Largest configuration or world file read, bytes (they are a few kB; this stops a path
/// like `/dev/zero` from filling the memory).
pub const MAX_TEXT_FILE_BYTES: u64 = 16 << 20;

/// The UTF-8 byte-order mark that some editors (Windows Notepad) write at the start of a file.
const UTF8_BOM: &[u8] = b"\xEF\xBB\xBF";

/// Line and column (from 1; columns count characters) just after `before`, the valid UTF-8
/// text that precedes a place in a file.
fn line_col_after(before: &[u8]) -> (usize, usize) {
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let line_start = before
        .iter()
        .rposition(|&b| b == b'\n')
        .map_or(0, |i| i + 1);
    let col = String::from_utf8_lossy(&before[line_start..])
        .chars()
        .count()
        + 1;
    (line, col)
}

/// Reads a configuration file (a world, detector or controller settings) as UTF-8 text.
/// Fails with `InvalidInput` for a path that is no regular file (a directory, a device, a
/// pipe) or one larger than [`MAX_TEXT_FILE_BYTES`], and with `InvalidData` naming the line
/// and column of the first byte that is not UTF-8 or of the first NUL character (no text
/// file has one). A leading UTF-8 byte-order mark is dropped, so such a file reads (and is
/// located) exactly like one without it.
pub fn read_text_file(path: &std::path::Path) -> std::io::Result<String> {
    use std::io::{Error, ErrorKind, Read};
    let f = std::fs::File::open(path)?;
    if !f.metadata()?.is_file() {
        return Err(Error::new(
            ErrorKind::InvalidInput,
            "not a regular file (a directory, device or pipe)",
        ));
    }
    let mut bytes = Vec::new();
    f.take(MAX_TEXT_FILE_BYTES + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > MAX_TEXT_FILE_BYTES {
        return Err(Error::new(
            ErrorKind::InvalidInput,
            format!("larger than {} MiB", MAX_TEXT_FILE_BYTES >> 20),
        ));
    }
    if bytes.starts_with(UTF8_BOM) {
        bytes.drain(..UTF8_BOM.len());
    }
    let text = String::from_utf8(bytes).map_err(|e| {
        let (line, col) = line_col_after(&e.as_bytes()[..e.utf8_error().valid_up_to()]);
        Error::new(
            ErrorKind::InvalidData,
            format!("line {line}, column {col}: not UTF-8 text"),
        )
    })?;
    if let Some(at) = text.find('\0') {
        let (line, col) = line_col_after(&text.as_bytes()[..at]);
        return Err(Error::new(
            ErrorKind::InvalidData,
            format!("line {line}, column {col}: not text: a NUL byte (0x00)"),
        ));
    }
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn read_text_file_drops_a_utf8_bom_and_places_a_nul() {
        let dir = std::env::temp_dir().join(format!("catena-read-text-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("world.yaml");
        std::fs::write(&p, b"\xEF\xBB\xBFname: x\n").unwrap();
        assert_eq!(read_text_file(&p).unwrap(), "name: x\n");
        std::fs::write(&p, "\u{feff}a: 1\nb: \u{e9}t\0\n".as_bytes()).unwrap();
        let e = read_text_file(&p).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::InvalidData);
        assert_eq!(
            e.to_string(),
            "line 2, column 6: not text: a NUL byte (0x00)"
        );
        // Without a BOM the invalid-UTF-8 place is unchanged.
        std::fs::write(&p, b"a: 1\nb: \xff").unwrap();
        let e = read_text_file(&p).unwrap_err();
        assert_eq!(e.to_string(), "line 2, column 4: not UTF-8 text");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_process_that_exited_is_told_apart_from_a_running_one() {
        assert!(!main_thread_exited(std::process::id()));
        assert!(!parent_exited(parent_pid()));
        let mut child = Command::new("true").spawn().unwrap();
        let pid = child.id();
        // Not reaped yet: a zombie.
        let t0 = std::time::Instant::now();
        while !main_thread_exited(pid) {
            assert!(t0.elapsed().as_secs() < 10, "'true' still running");
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        child.wait().unwrap();
        assert!(main_thread_exited(pid), "reaped: no such process");
        assert!(parent_exited(pid), "not our parent");
    }

    fn own_nice() -> i32 {
        thread_nice().unwrap()
    }

    #[test]
    fn a_background_thread_is_niced_alone_and_its_threads_inherit_it() {
        let main_before = own_nice();
        let (worker, child) = std::thread::spawn(move || {
            let before = own_nice();
            let set = make_background_thread(5).unwrap();
            assert_eq!(set, (before + 5).min(19));
            assert_eq!(own_nice(), set);
            let child = std::thread::spawn(own_nice).join().unwrap();
            (set, child)
        })
        .join()
        .unwrap();
        assert_eq!(
            child, worker,
            "a thread started by the worker inherits its nice value"
        );
        assert_eq!(own_nice(), main_before, "only the calling thread is niced");
        // Nothing to do for 0, and the value saturates at 19.
        std::thread::spawn(|| {
            let before = own_nice();
            background_worker("test", 0);
            assert_eq!(own_nice(), before);
            assert_eq!(make_background_thread(100).unwrap(), 19);
        })
        .join()
        .unwrap();
    }
}
