//! Helpers shared by the end-to-end tests.

/// Asserts that a finished process exited successfully and logged nothing at WARN or ERROR
/// level; returns its stderr. `what` names it in the failure messages.
pub fn assert_quiet_success(out: &std::process::Output, what: &str) -> String {
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{what} failed:\n{stderr}");
    let noisy: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains("WARN") || l.contains("ERROR"))
        .collect();
    assert!(
        noisy.is_empty(),
        "{what}: warnings in a normal run:\n{}",
        noisy.join("\n")
    );
    stderr
}
