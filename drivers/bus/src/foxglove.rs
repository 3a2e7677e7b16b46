//! Foxglove's well-known message types, JSON-encoded (encoding `json`, schema encoding
//! `jsonschema`), so Foxglove shows sonar images, point clouds, poses and transforms natively.
//! Byte fields are base64 text, as Foxglove expects for JSON.

use serde_json::{json, Value};

/// `foxglove.Time` from ns.
fn time(stamp_ns: u64) -> Value {
    json!({"sec": stamp_ns / 1_000_000_000, "nsec": stamp_ns % 1_000_000_000})
}

fn vec3(v: &[f64; 3]) -> Value {
    json!({"x": v[0], "y": v[1], "z": v[2]})
}

fn quat(q: &[f64; 4]) -> Value {
    json!({"x": q[0], "y": q[1], "z": q[2], "w": q[3]})
}

/// Quaternion (x, y, z, w) of the rotation R = Rz(yaw) Ry(pitch) Rx(roll) (body to parent,
/// the NED/body convention of the bus).
pub fn quat_from_rpy(roll: f64, pitch: f64, yaw: f64) -> [f64; 4] {
    let (sr, cr) = (roll * 0.5).sin_cos();
    let (sp, cp) = (pitch * 0.5).sin_cos();
    let (sy, cy) = (yaw * 0.5).sin_cos();
    [
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ]
}

const B64: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";

/// Standard base64 (with padding), appended to `out`.
pub fn base64_into(data: &[u8], out: &mut String) {
    out.reserve(data.len().div_ceil(3) * 4);
    let mut chunks = data.chunks_exact(3);
    for c in &mut chunks {
        let n = (c[0] as u32) << 16 | (c[1] as u32) << 8 | c[2] as u32;
        for shift in [18, 12, 6, 0] {
            out.push(B64[(n >> shift) as usize & 63] as char);
        }
    }
    let rest = chunks.remainder();
    match rest.len() {
        1 => {
            let n = (rest[0] as u32) << 16;
            out.push(B64[(n >> 18) as usize & 63] as char);
            out.push(B64[(n >> 12) as usize & 63] as char);
            out.push_str("==");
        }
        2 => {
            let n = (rest[0] as u32) << 16 | (rest[1] as u32) << 8;
            out.push(B64[(n >> 18) as usize & 63] as char);
            out.push(B64[(n >> 12) as usize & 63] as char);
            out.push(B64[(n >> 6) as usize & 63] as char);
            out.push('=');
        }
        _ => {}
    }
}

fn base64(data: &[u8]) -> String {
    let mut s = String::new();
    base64_into(data, &mut s);
    s
}

/// A `foxglove.RawImage` (mono8): `width` columns x `height` rows, row-major `data`.
pub fn raw_image_mono8(
    stamp_ns: u64,
    frame_id: &str,
    width: u32,
    height: u32,
    data: &[u8],
) -> Vec<u8> {
    // Built as text: the base64 image is large and need not pass through a Value.
    let head = json!({
        "timestamp": time(stamp_ns),
        "frame_id": frame_id,
        "width": width,
        "height": height,
        "encoding": "mono8",
        "step": width,
    })
    .to_string();
    let mut s = String::with_capacity(head.len() + data.len() * 4 / 3 + 16);
    s.push_str(&head[..head.len() - 1]); // without the closing brace
    s.push_str(",\"data\":\"");
    base64_into(data, &mut s);
    s.push_str("\"}");
    s.into_bytes()
}

/// One point of a multibeam cloud: position in the sonar frame plus the raw beam values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CloudPoint {
    pub xyz: [f32; 3],
    pub intensity: f32,
    pub angle_rad: f32,
    pub range_m: f32,
}

/// A `foxglove.PointCloud` of float32 fields x, y, z, intensity, angle_rad, range_m.
pub fn point_cloud(stamp_ns: u64, frame_id: &str, points: &[CloudPoint]) -> Vec<u8> {
    let mut data = Vec::with_capacity(points.len() * 24);
    for p in points {
        for v in [
            p.xyz[0],
            p.xyz[1],
            p.xyz[2],
            p.intensity,
            p.angle_rad,
            p.range_m,
        ] {
            data.extend_from_slice(&v.to_le_bytes());
        }
    }
    let fields: Vec<Value> = ["x", "y", "z", "intensity", "angle_rad", "range_m"]
        .iter()
        .enumerate()
        .map(|(i, n)| json!({"name": n, "offset": i * 4, "type": 7}))
        .collect();
    json!({
        "timestamp": time(stamp_ns),
        "frame_id": frame_id,
        "pose": {"position": vec3(&[0.0; 3]), "orientation": quat(&[0.0, 0.0, 0.0, 1.0])},
        "point_stride": 24,
        "fields": fields,
        "data": base64(&data),
    })
    .to_string()
    .into_bytes()
}

/// A `foxglove.PoseInFrame`.
pub fn pose_in_frame(
    stamp_ns: u64,
    frame_id: &str,
    position: &[f64; 3],
    rpy: &[f64; 3],
) -> Vec<u8> {
    json!({
        "timestamp": time(stamp_ns),
        "frame_id": frame_id,
        "pose": {
            "position": vec3(position),
            "orientation": quat(&quat_from_rpy(rpy[0], rpy[1], rpy[2])),
        },
    })
    .to_string()
    .into_bytes()
}

/// A `foxglove.FrameTransform` (pose of `child` in `parent`).
pub fn frame_transform(
    stamp_ns: u64,
    parent: &str,
    child: &str,
    translation: &[f64; 3],
    rpy: &[f64; 3],
) -> Vec<u8> {
    json!({
        "timestamp": time(stamp_ns),
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": vec3(translation),
        "rotation": quat(&quat_from_rpy(rpy[0], rpy[1], rpy[2])),
    })
    .to_string()
    .into_bytes()
}

fn time_schema() -> Value {
    json!({"type": "object", "title": "time", "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}})
}

fn vector3_schema() -> Value {
    json!({"type": "object", "title": "foxglove.Vector3", "properties": {
        "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}})
}

fn quaternion_schema() -> Value {
    json!({"type": "object", "title": "foxglove.Quaternion", "properties": {
        "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}, "w": {"type": "number"}}})
}

fn pose_schema() -> Value {
    json!({"type": "object", "title": "foxglove.Pose", "properties": {
        "position": vector3_schema(), "orientation": quaternion_schema()}})
}

/// JSON schema of `foxglove.RawImage`.
pub fn raw_image_schema() -> Value {
    json!({"title": "foxglove.RawImage", "type": "object", "properties": {
        "timestamp": time_schema(),
        "frame_id": {"type": "string"},
        "width": {"type": "integer", "minimum": 0},
        "height": {"type": "integer", "minimum": 0},
        "encoding": {"type": "string"},
        "step": {"type": "integer", "minimum": 0},
        "data": {"type": "string", "contentEncoding": "base64"}}})
}

/// JSON schema of `foxglove.PointCloud`.
pub fn point_cloud_schema() -> Value {
    json!({"title": "foxglove.PointCloud", "type": "object", "properties": {
        "timestamp": time_schema(),
        "frame_id": {"type": "string"},
        "pose": pose_schema(),
        "point_stride": {"type": "integer", "minimum": 0},
        "fields": {"type": "array", "items": {"type": "object", "title": "foxglove.PackedElementField",
            "properties": {
                "name": {"type": "string"},
                "offset": {"type": "integer", "minimum": 0},
                "type": {"type": "integer", "title": "foxglove.NumericType",
                    "description": "UINT8=1 INT8=2 UINT16=3 INT16=4 UINT32=5 INT32=6 FLOAT32=7 FLOAT64=8"}}}},
        "data": {"type": "string", "contentEncoding": "base64"}}})
}

/// JSON schema of `foxglove.PoseInFrame`.
pub fn pose_in_frame_schema() -> Value {
    json!({"title": "foxglove.PoseInFrame", "type": "object", "properties": {
        "timestamp": time_schema(),
        "frame_id": {"type": "string"},
        "pose": pose_schema()}})
}

/// JSON schema of `foxglove.FrameTransform`.
pub fn frame_transform_schema() -> Value {
    json!({"title": "foxglove.FrameTransform", "type": "object", "properties": {
        "timestamp": time_schema(),
        "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"},
        "translation": vector3_schema(),
        "rotation": quaternion_schema()}})
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn base64_matches_the_rfc_examples() {
        for (i, o) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(i.as_bytes()), o);
        }
    }

    #[test]
    fn raw_image_is_valid_json() {
        let b = raw_image_mono8(1_500_000_000, "fls", 2, 3, &[1, 2, 3, 4, 5, 6]);
        let v: Value = serde_json::from_slice(&b).unwrap();
        assert_eq!(v["timestamp"]["sec"], json!(1));
        assert_eq!(v["timestamp"]["nsec"], json!(500_000_000));
        assert_eq!(v["data"], json!("AQIDBAUG"));
        assert_eq!(v["step"], json!(2));
    }

    #[test]
    fn yaw_quaternion() {
        let q = quat_from_rpy(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        assert!((q[2] - (0.5f64).sqrt()).abs() < 1e-12);
        assert!((q[3] - (0.5f64).sqrt()).abs() < 1e-12);
    }
}
