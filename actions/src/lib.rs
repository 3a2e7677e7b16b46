//! Leaf plugins of catena's mission executive, one file each.
//!
//! - Generic leaves (ENGINE): `Wait`, `Log`, `SetBlackboard`, `CheckBlackboard`,
//!   `AlwaysSuccess`, `AlwaysFailure`, registered by [`register_standard`].
//! - Vehicle leaves (chain following, paper 2.3 and Fig. 5): they work through a shared
//!   [`vehicle::VehicleLink`], which the executive's step loop fills from the bus.
//!
//! Adding a leaf: one file with a `kind(..) -> LeafKind` (ports declared next to it) and one
//! registration line (in [`register_standard`] for generic leaves, in [`chain::register`] for
//! vehicle leaves). See `executive/engine/README.md`.

pub mod chain;
pub mod vehicle;

// Generic leaves.
mod always;
mod check_blackboard;
mod log;
mod set_blackboard;
mod wait;

// Vehicle leaves.
mod at_last_waypoint;
mod center_last_link_in_view;
mod compute_waypoints;
mod detect_links;
mod follow_link_waypoints;
mod go_to;
mod go_to_chain_start;
mod hold;
mod lawnmower_search;
mod links_in_view;
mod turn_around;
mod wait_for_navigation;

use catena_engine::{Registry, RegistryError};

/// Registers the generic leaves (no vehicle needed).
pub fn register_standard(registry: &mut Registry) -> Result<(), RegistryError> {
    registry.register(wait::kind())?;
    registry.register(log::kind())?;
    registry.register(set_blackboard::kind())?;
    registry.register(check_blackboard::kind())?;
    registry.register(always::success_kind())?;
    registry.register(always::failure_kind())?;
    Ok(())
}

/// Every leaf kind, the vehicle leaves sharing `link`.
pub fn registry_with_link(link: &vehicle::Shared) -> Registry {
    let mut reg = Registry::new();
    // Names are fixed and distinct: registering cannot fail (a test checks it).
    if let Err(e) = register_standard(&mut reg) {
        tracing::error!("registering the generic leaves: {e}");
    }
    if let Err(e) = chain::register(&mut reg, link) {
        tracing::error!("registering the vehicle leaves: {e}");
    }
    reg
}

/// Every leaf kind with a vehicle link of its own (for validating, showing and testing trees
/// without a vehicle).
pub fn standard_registry() -> Registry {
    registry_with_link(&std::rc::Rc::new(std::cell::RefCell::new(
        vehicle::VehicleLink::new(),
    )))
}

#[cfg(test)]
pub(crate) mod testing {
    use catena_engine::{LoadOptions, Mission, Registry, Tree};
    use std::path::Path;

    /// A tree with the generic leaves; panics with the load errors if it does not load.
    pub fn tree(yaml: &str) -> Tree {
        let mut reg = Registry::new();
        super::register_standard(&mut reg).unwrap_or_else(|e| panic!("{e}"));
        let opts = LoadOptions::default();
        Mission::from_source(Path::new("t.yaml"), yaml, &reg, &opts)
            .and_then(|m| m.build(&reg, &opts))
            .unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn every_leaf_registers() {
        let mut reg = Registry::new();
        assert_eq!(super::register_standard(&mut reg), Ok(()));
        let link = std::rc::Rc::new(std::cell::RefCell::new(super::vehicle::VehicleLink::new()));
        assert_eq!(super::chain::register(&mut reg, &link), Ok(()));
        let names: Vec<&str> = reg.leaves().map(|k| k.name()).collect();
        for n in [
            "Wait",
            "Log",
            "SetBlackboard",
            "CheckBlackboard",
            "AlwaysSuccess",
            "AlwaysFailure",
        ] {
            assert!(names.contains(&n), "{n}");
        }
    }
}
