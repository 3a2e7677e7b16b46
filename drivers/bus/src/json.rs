//! JSON form of every message (for the MCAP log and tools), with a JSON schema per type.
//!
//! Written out explicitly (no serde derive): arrays longer than 32 have no serde impls, counted
//! arrays (`count` of `MAX_*` used) are written only up to their count, and NUL-padded names
//! become strings. Object keys come out sorted, floats in shortest round-trip form, so the
//! text of a message is deterministic.
//!
//! **When you add a field to a message in `msg.rs`, add it to its `json_struct!` below.**

use serde_json::{json, Map, Value};

use crate::msg::*;

/// A value with a JSON form and a JSON schema.
pub trait JsonField {
    fn to_json(&self) -> Value;
    /// Schema of this value (taken from an instance so array lengths are known).
    fn schema(&self) -> Value;
}

/// A message type with a named JSON schema (`catena.<Type>`).
pub trait JsonMessage: JsonField + Default {
    /// Schema name, e.g. `catena.NavState`.
    const SCHEMA_NAME: &'static str;
    /// The JSON schema document of the type.
    fn json_schema() -> Value {
        let mut s = Self::default().schema();
        if let Value::Object(m) = &mut s {
            m.insert("title".into(), Value::String(Self::SCHEMA_NAME.into()));
            m.insert(
                "$schema".into(),
                Value::String("https://json-schema.org/draft/2020-12/schema".into()),
            );
        }
        s
    }
}

impl JsonField for f64 {
    fn to_json(&self) -> Value {
        serde_json::Number::from_f64(*self)
            .map(Value::Number)
            .unwrap_or(Value::Null)
    }
    fn schema(&self) -> Value {
        json!({"type": "number"})
    }
}

impl JsonField for f32 {
    fn to_json(&self) -> Value {
        // Through the shortest f32 text so 0.1f32 is written 0.1, not 0.10000000149011612.
        let v: f64 = format!("{}", self).parse().unwrap_or(f64::NAN);
        v.to_json()
    }
    fn schema(&self) -> Value {
        json!({"type": "number"})
    }
}

macro_rules! json_int {
    ($($t:ty),*) => {$(
        impl JsonField for $t {
            fn to_json(&self) -> Value { Value::from(*self) }
            fn schema(&self) -> Value { json!({"type": "integer"}) }
        }
    )*};
}
json_int!(u8, u32, u64, i64);

impl<T: JsonField, const N: usize> JsonField for [T; N] {
    fn to_json(&self) -> Value {
        Value::Array(self.iter().map(JsonField::to_json).collect())
    }
    fn schema(&self) -> Value {
        let items = self.first().map(JsonField::schema).unwrap_or(json!({}));
        json!({"type": "array", "items": items, "minItems": N, "maxItems": N})
    }
}

/// Implements [`JsonField`] for a struct from its field list. A field is written as
/// `name` (its own JSON form), `name: text` (NUL-padded string) or `name: counted(count_field)`
/// (only the first `count_field` elements).
macro_rules! json_struct {
    ($ty:ty { $($field:ident $(: $kind:ident $(($count:ident))?)?),* $(,)? }) => {
        impl JsonField for $ty {
            fn to_json(&self) -> Value {
                let s = self;
                let mut m = Map::new();
                $( m.insert(stringify!($field).to_string(),
                            json_struct!(@val s, $field $(, $kind $(, $count)?)?)); )*
                Value::Object(m)
            }
            fn schema(&self) -> Value {
                let s = self;
                let mut props = Map::new();
                $( props.insert(stringify!($field).to_string(),
                                json_struct!(@schema s, $field $(, $kind $(, $count)?)?)); )*
                json!({"type": "object", "properties": props})
            }
        }
    };
    (@val $s:ident, $f:ident) => { JsonField::to_json(&$s.$f) };
    (@val $s:ident, $f:ident, text) => { Value::String(get_str(&$s.$f)) };
    (@val $s:ident, $f:ident, counted, $c:ident) => {
        Value::Array($s.$f.iter().take($s.$c as usize).map(JsonField::to_json).collect())
    };
    (@schema $s:ident, $f:ident) => { JsonField::schema(&$s.$f) };
    (@schema $s:ident, $f:ident, text) => { json!({"type": "string"}) };
    (@schema $s:ident, $f:ident, counted, $c:ident) => {
        json!({
            "type": "array",
            "items": $s.$f.first().map(JsonField::schema).unwrap_or(json!({})),
            "maxItems": $s.$f.len(),
            "description": concat!("the first `", stringify!($c), "` entries"),
        })
    };
}

macro_rules! json_message {
    ($($ty:ident),* $(,)?) => {$(
        impl JsonMessage for $ty {
            const SCHEMA_NAME: &'static str = concat!("catena.", stringify!($ty));
        }
    )*};
}

json_struct!(Header {
    step,
    stamp_ns,
    seq
});
json_struct!(ClockStep {
    header,
    step,
    time_ns,
    dt_ns,
    shutdown
});
json_struct!(StepDone {
    header,
    step,
    participant: text
});
json_struct!(Heartbeat {
    header,
    node: text,
    pid,
    state,
    rejected_messages,
    handled_messages,
    status: text,
    dropped_messages,
    last_step,
    idle_ms,
});
json_struct!(Dvl {
    header,
    velocity_body_m_s,
    velocity_std_m_s,
    altitude_m,
    beam_altitude_m,
    velocity_valid,
    altitude_valid,
});
json_struct!(Ahrs {
    header,
    roll_rad,
    pitch_rad,
    yaw_rad,
    rate_body_rad_s,
    orientation_std_rad,
});
json_struct!(Depth {
    header,
    depth_m,
    depth_std_m
});
json_struct!(NavState {
    header,
    position_ned_m,
    velocity_body_m_s,
    orientation_rad,
    rate_body_rad_s,
    altitude_m,
    seabed_altitude_m,
    position_std_m,
    altitude_valid,
    valid,
});
json_struct!(ControllerGoal {
    header,
    goal_id,
    mode,
    yaw_mode,
    altitude_mode,
    pose,
    twist,
    look_at_ned_m,
    max_speed_m_s,
    tolerance_m,
});
json_struct!(ControllerStatus {
    header,
    goal_id,
    mode,
    reached,
    stopped,
    safety_flags,
    distance_m,
    wrench,
});
json_struct!(ThrusterSetpoints { header, setpoints });
json_struct!(Mounting {
    position_body_m,
    orientation_rad
});
json_struct!(FlsFrameHeader {
    header,
    frame_index,
    num_beams,
    num_samples,
    range_start_m,
    range_end_m,
    beam_bearing_rad: counted(num_beams),
    elevation_aperture_rad,
    tilt_rad,
    mounting,
    nav_position_ned_m,
    nav_orientation_rad,
    nav_valid,
    nav_altitude_m,
    nav_altitude_valid,
});
json_struct!(MultibeamBeam {
    angle_rad,
    range_m,
    intensity
});
json_struct!(MultibeamScan {
    header,
    scan_index,
    num_beams,
    max_range_m,
    beams: counted(num_beams),
    mounting,
    nav_position_ned_m,
    nav_orientation_rad,
    nav_valid,
});
json_struct!(LinkDetection {
    center_sonar_m,
    center_world_ned_m,
    orientation_sonar_rad,
    orientation_world_rad,
    score,
    parts,
    support,
});
json_struct!(LinkDetections {
    header,
    frame_index,
    count,
    detections: counted(count),
    nav_position_ned_m,
    nav_orientation_rad,
});
json_struct!(Waypoint {
    position_ned_m,
    support,
    visited
});
json_struct!(Landmark {
    position_ne_m,
    std_m,
    updates,
    id,
});
json_struct!(LandmarkMap {
    header,
    count,
    landmarks: counted(count),
});
json_struct!(Waypoints {
    header,
    count,
    current,
    waypoints: counted(count),
    farthest_ned_m,
    has_farthest,
    detections_total,
    last_detection_ns,
});
json_struct!(PlannerCommand { header, command });
json_struct!(Blob {
    center_ned_m,
    area_m2,
    circularity,
    distance_m,
    num_points,
});
json_struct!(BlobHypotheses {
    header,
    count,
    blobs: counted(count)
});
json_struct!(MissionStatus {
    header,
    phase: text,
    outcome,
    reason: text,
    ticks
});
json_struct!(SimTruth {
    header,
    position_ned_m,
    orientation_rad,
    velocity_body_m_s,
    yaw_rate_rad_s,
    altitude_m,
    links_in_fls,
    num_links,
    fls_frame_index,
});

json_message!(
    ClockStep,
    StepDone,
    Heartbeat,
    Dvl,
    Ahrs,
    Depth,
    LandmarkMap,
    NavState,
    ControllerGoal,
    ControllerStatus,
    ThrusterSetpoints,
    FlsFrameHeader,
    MultibeamScan,
    LinkDetections,
    Waypoints,
    PlannerCommand,
    BlobHypotheses,
    MissionStatus,
    SimTruth,
);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counted_arrays_and_names() {
        let mut w = Waypoints {
            count: 2,
            ..Default::default()
        };
        w.waypoints[1].position_ned_m = [1.5, -2.0, 10.0];
        let j = w.to_json();
        assert_eq!(j["waypoints"].as_array().map(Vec::len), Some(2));
        assert_eq!(j["waypoints"][1]["position_ned_m"][0], json!(1.5));
        let m = MissionStatus {
            phase: fixed_str("follow"),
            ..Default::default()
        };
        assert_eq!(m.to_json()["phase"], json!("follow"));
        let f = FlsFrameHeader {
            num_beams: 3,
            ..Default::default()
        };
        assert_eq!(
            f.to_json()["beam_bearing_rad"].as_array().map(Vec::len),
            Some(3)
        );
    }

    #[test]
    fn counts_beyond_capacity_never_panic() {
        let b = BlobHypotheses {
            count: u32::MAX,
            ..Default::default()
        };
        assert_eq!(
            b.to_json()["blobs"].as_array().map(Vec::len),
            Some(MAX_BLOBS)
        );
    }

    #[test]
    fn schemas_are_named_and_list_fields() {
        let s = NavState::json_schema();
        assert_eq!(s["title"], json!("catena.NavState"));
        assert_eq!(s["properties"]["position_ned_m"]["maxItems"], json!(3));
        assert_eq!(
            s["properties"]["header"]["properties"]["seq"]["type"],
            json!("integer")
        );
    }

    #[test]
    fn non_finite_becomes_null_and_f32_is_short() {
        assert_eq!(f64::NAN.to_json(), Value::Null);
        assert_eq!(0.1f32.to_json(), json!(0.1));
    }
}
