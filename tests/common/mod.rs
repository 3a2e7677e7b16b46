//! Helpers shared by the end-to-end tests.
#![allow(dead_code)] // each test crate uses a part of it

/// The lines of `text` that contain any of `needles`.
pub fn lines_containing<'a>(text: &'a str, needles: &[&str]) -> Vec<&'a str> {
    text.lines()
        .filter(|l| needles.iter().any(|n| l.contains(n)))
        .collect()
}

/// Asserts that a finished process exited successfully and logged nothing at WARN or ERROR
/// level; returns its stderr. `what` names it in the failure message.
pub fn assert_quiet_success(out: &std::process::Output, what: &str) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{what} failed:\n{stderr}");
    let noisy = lines_containing(&stderr, &["WARN", "ERROR"]);
    assert!(
        noisy.is_empty(),
        "{what}: warnings in a normal run:\n{}",
        noisy.join("\n")
    );
    stderr
}
