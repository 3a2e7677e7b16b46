//! Leaf plugins of catena's mission executive, one file each.
//!
//! - Generic leaves (ENGINE): see the registrations in [`standard_registry`].
//! - Vehicle leaves (chain following, paper 2.3 and Fig. 5): they work through a shared
//!   [`vehicle::VehicleLink`], which the executive's step loop fills from the bus.
//!
//! Adding a leaf: one file with a `kind(..) -> LeafKind` (ports declared next to it) and one
//! registration line (in [`chain::register`] for vehicle leaves).

pub mod chain;
pub mod vehicle;

mod at_last_waypoint;
mod center_last_link_in_view;
mod compute_waypoints;
mod detect_links;
mod follow_link_waypoints;
mod go_to;
mod hold;
mod lawnmower_search;
mod links_in_view;
mod turn_around;
mod wait_for_navigation;

use catena_engine::Registry;

/// Every leaf kind, the vehicle leaves sharing `link`.
pub fn registry_with_link(link: &vehicle::Shared) -> Registry {
    let mut reg = Registry::new();
    // Names are fixed and distinct: registering cannot fail.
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
