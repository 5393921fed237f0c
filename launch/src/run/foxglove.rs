//! Foxglove's well-known message schemas, JSON-encoded (schema encoding `jsonschema`, message
//! encoding `json`: what Foxglove opens without a plugin), and the messages of one step built
//! from what a run recorded. Only the fields we fill are in the schemas; Foxglove reads the
//! schema by its name (`foxglove.PointCloud`, ...).

use base64::Engine;
use serde_json::{Value, json};

/// The frames of a run: the world (z up), the robot (x forward, y left) and the camera's
/// optical frame (x right, y down, z forward), as `Point` is written.
pub const WORLD: &str = "world";
pub const BASE: &str = "base_link";
pub const CAMERA: &str = "camera";

/// PackedElementField.type of a float32 and a uint8 (foxglove's NumericType).
const FLOAT32: u32 = 7;
const UINT8: u32 = 1;
/// LinePrimitive.type of a closed loop.
const LINE_LOOP: u32 = 1;

fn object(properties: Value) -> Value {
    json!({ "type": "object", "properties": properties })
}

fn array(items: Value) -> Value {
    json!({ "type": "array", "items": items })
}

fn number() -> Value {
    json!({ "type": "number" })
}

fn integer() -> Value {
    json!({ "type": "integer", "minimum": 0 })
}

fn string() -> Value {
    json!({ "type": "string" })
}

fn time() -> Value {
    object(json!({ "sec": integer(), "nsec": integer() }))
}

fn vector3() -> Value {
    object(json!({ "x": number(), "y": number(), "z": number() }))
}

fn quaternion() -> Value {
    object(json!({ "x": number(), "y": number(), "z": number(), "w": number() }))
}

fn pose() -> Value {
    object(json!({ "position": vector3(), "orientation": quaternion() }))
}

fn fields() -> Value {
    array(object(json!({ "name": string(), "offset": integer(), "type": integer() })))
}

fn bytes() -> Value {
    json!({ "type": "string", "contentEncoding": "base64" })
}

/// The JSON Schema of a Foxglove schema name we write.
pub fn schema(name: &str) -> Option<Value> {
    let color = object(json!({ "r": number(), "g": number(), "b": number(), "a": number() }));
    let body = match name {
        "foxglove.PointCloud" => object(json!({
            "timestamp": time(), "frame_id": string(), "pose": pose(), "point_stride": integer(),
            "fields": fields(), "data": bytes(),
        })),
        "foxglove.Grid" => object(json!({
            "timestamp": time(), "frame_id": string(), "pose": pose(), "column_count": integer(),
            "cell_size": object(json!({ "x": number(), "y": number() })), "row_stride": integer(),
            "cell_stride": integer(), "fields": fields(), "data": bytes(),
        })),
        "foxglove.SceneUpdate" => {
            let line = object(json!({
                "type": integer(), "pose": pose(), "thickness": number(), "scale_invariant": { "type": "boolean" },
                "points": array(vector3()), "color": color, "colors": array(color.clone()),
                "indices": array(integer()),
            }));
            let entity = object(json!({
                "timestamp": time(), "frame_id": string(), "id": string(), "lifetime": time(),
                "frame_locked": { "type": "boolean" },
                "metadata": array(object(json!({ "key": string(), "value": string() }))),
                "lines": array(line),
            }));
            object(json!({
                "deletions": array(object(json!({ "timestamp": time(), "type": integer(), "id": string() }))),
                "entities": array(entity),
            }))
        }
        "foxglove.FrameTransforms" => object(json!({
            "transforms": array(object(json!({
                "timestamp": time(), "parent_frame_id": string(), "child_frame_id": string(),
                "translation": vector3(), "rotation": quaternion(),
            }))),
        })),
        _ => return None,
    };
    let mut s = body;
    s["title"] = json!(name);
    s["$schema"] = json!("https://json-schema.org/draft/2020-12/schema");
    Some(s)
}

/// Nanoseconds as foxglove's Time.
pub fn stamp(ns: u64) -> Value {
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

fn identity() -> Value {
    json!({ "position": { "x": 0.0, "y": 0.0, "z": 0.0 }, "orientation": { "x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0 } })
}

fn yaw(angle: f64) -> Value {
    let (s, c) = (angle / 2.0).sin_cos();
    json!({ "x": 0.0, "y": 0.0, "z": s, "w": c })
}

/// The cloud in the camera frame: x, y, z as float32, 12 bytes a point.
pub fn point_cloud(t: &Value, points: &[[f32; 3]]) -> Value {
    let mut data = Vec::with_capacity(points.len() * 12);
    for p in points {
        for v in p {
            data.extend_from_slice(&v.to_le_bytes());
        }
    }
    json!({
        "timestamp": t, "frame_id": CAMERA, "pose": identity(), "point_stride": 12,
        "fields": [
            { "name": "x", "offset": 0, "type": FLOAT32 },
            { "name": "y", "offset": 4, "type": FLOAT32 },
            { "name": "z", "offset": 8, "type": FLOAT32 },
        ],
        "data": base64::engine::general_purpose::STANDARD.encode(&data),
    })
}

/// The occupancy map in the world frame: one uint8 per cell (1 occupied), row-major, x fastest.
pub fn grid(t: &Value, spec: &shared_types::GridSpec, cells: &[u8]) -> Value {
    json!({
        "timestamp": t, "frame_id": WORLD,
        "pose": { "position": { "x": spec.origin[0], "y": spec.origin[1], "z": 0.0 },
                  "orientation": { "x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0 } },
        "column_count": spec.cells_x, "cell_size": { "x": spec.cell_size, "y": spec.cell_size },
        "row_stride": spec.cells_x, "cell_stride": 1,
        "fields": [{ "name": "occupied", "offset": 0, "type": UINT8 }],
        "data": base64::engine::general_purpose::STANDARD.encode(cells),
    })
}

fn loop_line(points: &[[f64; 2]], rgba: [f64; 4], thickness: f64) -> Value {
    let pts: Vec<Value> = points.iter().map(|p| json!({ "x": p[0], "y": p[1], "z": 0.02 })).collect();
    json!({
        "type": LINE_LOOP, "pose": identity(), "thickness": thickness, "scale_invariant": false,
        "points": pts, "color": { "r": rgba[0], "g": rgba[1], "b": rgba[2], "a": rgba[3] },
        "colors": [], "indices": [],
    })
}

/// One entity per served component (its 95 % ellipse, purple) and one for the true footprints
/// (yellow), each replacing the previous step's (same ids, lifetime 0 = until replaced).
pub fn scene_update(
    t: &Value,
    ellipses: &[Vec<[f64; 2]>],
    footprints: &[[[f64; 2]; 4]],
    max_ellipses: usize,
) -> Value {
    let mut entities = Vec::new();
    let entity = |id: String, lines: Vec<Value>| {
        json!({
            "timestamp": t, "frame_id": WORLD, "id": id, "lifetime": { "sec": 0, "nsec": 0 },
            "frame_locked": false, "metadata": [], "lines": lines,
        })
    };
    let foot: Vec<Value> = footprints.iter().map(|r| loop_line(r, [0.95, 0.75, 0.1, 1.0], 0.04)).collect();
    entities.push(entity("footprints".into(), foot));
    for (k, e) in ellipses.iter().enumerate() {
        entities.push(entity(format!("ellipse/{k}"), vec![loop_line(e, [0.55, 0.2, 0.75, 1.0], 0.03)]));
    }
    // Slots the previous steps used and this one does not: empty, so nothing stale stays drawn.
    for k in ellipses.len()..max_ellipses {
        entities.push(entity(format!("ellipse/{k}"), vec![]));
    }
    json!({ "deletions": [], "entities": entities })
}

/// world -> base_link (the robot) -> camera (its optical frame, `height` m up).
pub fn transforms(t: &Value, position: [f64; 2], heading: f64, height: f64) -> Value {
    json!({ "transforms": [
        { "timestamp": t, "parent_frame_id": WORLD, "child_frame_id": BASE,
          "translation": { "x": position[0], "y": position[1], "z": 0.0 }, "rotation": yaw(heading) },
        // Optical frame: camera x = -y of the body, camera y = -z, camera z = x.
        { "timestamp": t, "parent_frame_id": BASE, "child_frame_id": CAMERA,
          "translation": { "x": 0.0, "y": 0.0, "z": height },
          "rotation": { "x": -0.5, "y": 0.5, "z": -0.5, "w": 0.5 } },
    ] })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_schema_we_write_is_known_and_times_split_into_seconds() {
        for name in
            ["foxglove.PointCloud", "foxglove.Grid", "foxglove.SceneUpdate", "foxglove.FrameTransforms"]
        {
            let s = schema(name).unwrap();
            assert_eq!(s["title"], name);
            assert_eq!(s["type"], "object");
        }
        assert!(schema("foxglove.Nothing").is_none());
        assert_eq!(stamp(1_500_000_000), json!({ "sec": 1, "nsec": 500_000_000 }));
    }
}
