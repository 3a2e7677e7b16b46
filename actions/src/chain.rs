//! Registration of the vehicle leaves: the chain-following actions and conditions that work
//! through a shared [`VehicleLink`](crate::vehicle::VehicleLink).

use catena_engine::{Registry, RegistryError};

use crate::vehicle::Shared;

/// Registers every vehicle leaf, all sharing `link`.
pub fn register(registry: &mut Registry, link: &Shared) -> Result<(), RegistryError> {
    registry.register(crate::lawnmower_search::kind(link.clone()))?;
    registry.register(crate::follow_link_waypoints::kind(link.clone()))?;
    registry.register(crate::center_last_link_in_view::kind(link.clone()))?;
    registry.register(crate::detect_links::kind(link.clone()))?;
    registry.register(crate::compute_waypoints::kind(link.clone()))?;
    registry.register(crate::turn_around::kind(link.clone()))?;
    registry.register(crate::links_in_view::kind(link.clone()))?;
    registry.register(crate::at_last_waypoint::kind(link.clone()))?;
    registry.register(crate::go_to::kind(link.clone()))?;
    registry.register(crate::go_to_chain_start::kind(link.clone()))?;
    registry.register(crate::hold::kind(link.clone()))?;
    registry.register(crate::wait_for_navigation::kind(link.clone()))?;
    Ok(())
}
