//! Decorators (one child), one kind per file.

pub(crate) mod delay;
pub(crate) mod force_failure;
pub(crate) mod force_success;
pub(crate) mod inverter;
pub(crate) mod keep_running_until_failure;
pub(crate) mod precondition;
pub(crate) mod repeat;
pub(crate) mod retry_until_successful;
pub(crate) mod run_once;
pub(crate) mod subtree;
pub(crate) mod timeout;

use crate::builtin::BuiltinSpec;

pub(crate) fn specs() -> Vec<BuiltinSpec> {
    vec![
        inverter::spec(),
        force_success::spec(),
        force_failure::spec(),
        retry_until_successful::spec(),
        repeat::spec(),
        timeout::spec(),
        delay::spec(),
        run_once::spec(),
        keep_running_until_failure::spec(),
        precondition::spec(),
    ]
}

/// Engine times closer than this count as equal, so `Wait 2.0` ticked every 0.1 s ends on
/// the 21st tick whatever the rounding of `k * 0.1`.
pub(crate) const TIME_EPS_S: f64 = 1e-9;
