//! Foxglove's well-known schemas in their JSON encoding (`jsonschema` schemas, `json`
//! messages), so that Foxglove and Lichtblick show the channels without set-up: the schema
//! name is what they recognise; the JSON Schemas below describe the fields this recorder writes
//! (a subset of each schema's optional fields).

use serde_json::{Value, json};

/// `foxglove.FrameTransform`.
pub const FRAME_TRANSFORM: &str = r#"{"title":"foxglove.FrameTransform","type":"object","properties":{
"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},
"parent_frame_id":{"type":"string"},"child_frame_id":{"type":"string"},
"translation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},
"rotation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}"#;

/// `foxglove.Log`.
pub const LOG: &str = r#"{"title":"foxglove.Log","type":"object","properties":{
"timestamp":{"type":"object","properties":{"sec":{"type":"integer"},"nsec":{"type":"integer"}}},
"level":{"type":"integer","description":"1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
"message":{"type":"string"},"name":{"type":"string"},"file":{"type":"string"},"line":{"type":"integer"}}}"#;

/// `foxglove.SceneUpdate` (entities with triangle lists, arrows, spheres and texts).
pub const SCENE_UPDATE: &str = r#"{"title":"foxglove.SceneUpdate","type":"object","properties":{
"deletions":{"type":"array","items":{"type":"object"}},
"entities":{"type":"array","items":{"type":"object","properties":{
"timestamp":{"type":"object"},"frame_id":{"type":"string"},"id":{"type":"string"},"lifetime":{"type":"object"},
"frame_locked":{"type":"boolean"},"metadata":{"type":"array"},"arrows":{"type":"array"},"cubes":{"type":"array"},
"spheres":{"type":"array"},"cylinders":{"type":"array"},"lines":{"type":"array"},"triangles":{"type":"array"},
"texts":{"type":"array"},"models":{"type":"array"}}}}}}"#;

/// A Foxglove `Time` from mission seconds.
pub fn time(t_s: f64) -> Value {
    let ns = super::nanos(t_s);
    json!({ "sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000 })
}

/// A transform `parent` → `child` at `t_s`: translation [m], rotation (w, x, y, z).
pub fn frame_transform(t_s: f64, parent: &str, child: &str, translation: [f64; 3], rotation_wxyz: [f64; 4]) -> Value {
    let [w, x, y, z] = rotation_wxyz;
    json!({
        "timestamp": time(t_s), "parent_frame_id": parent, "child_frame_id": child,
        "translation": { "x": translation[0], "y": translation[1], "z": translation[2] },
        "rotation": { "x": x, "y": y, "z": z, "w": w },
    })
}

/// Log levels.
pub mod level {
    /// Information.
    pub const INFO: u8 = 2;
    /// Warning.
    pub const WARNING: u8 = 3;
    /// Error.
    pub const ERROR: u8 = 4;
}

/// A log line from `name` at `t_s`.
pub fn log(t_s: f64, level: u8, name: &str, message: &str) -> Value {
    json!({ "timestamp": time(t_s), "level": level, "message": message, "name": name, "file": "", "line": 0 })
}

/// An RGBA colour.
pub fn color(r: f64, g: f64, b: f64, a: f64) -> Value {
    json!({ "r": r, "g": g, "b": b, "a": a })
}

fn pose(p: [f64; 3], q_xyzw: [f64; 4]) -> Value {
    json!({ "position": { "x": p[0], "y": p[1], "z": p[2] }, "orientation": { "x": q_xyzw[0], "y": q_xyzw[1], "z": q_xyzw[2], "w": q_xyzw[3] } })
}

const IDENTITY: [f64; 4] = [0.0, 0.0, 0.0, 1.0];

/// A hexagonal prism (pointy-top, as the lattice tiles) of side `side_m` and height `height_m`
/// centred at `centre`, as a triangle list.
pub fn hexagonal_prism(centre: [f64; 3], side_m: f64, height_m: f64, color: Value) -> Value {
    let corner = |k: usize, z: f64| {
        let a = std::f64::consts::PI / 180.0 * (60.0 * k as f64 + 30.0);
        json!({ "x": centre[0] + side_m * a.cos(), "y": centre[1] + side_m * a.sin(), "z": centre[2] + z })
    };
    let (top, bottom) = (height_m / 2.0, -height_m / 2.0);
    let mid = |z: f64| json!({ "x": centre[0], "y": centre[1], "z": centre[2] + z });
    let mut points = Vec::with_capacity(72);
    for k in 0..6 {
        let n = (k + 1) % 6;
        points.extend([mid(top), corner(k, top), corner(n, top)]);
        points.extend([mid(bottom), corner(n, bottom), corner(k, bottom)]);
        points.extend([corner(k, bottom), corner(n, bottom), corner(n, top)]);
        points.extend([corner(k, bottom), corner(n, top), corner(k, top)]);
    }
    json!({ "pose": pose([0.0; 3], IDENTITY), "points": points, "color": color, "colors": [], "indices": [] })
}

/// An arrow from `base` pointing up (+z) of `length_m`.
pub fn up_arrow(base: [f64; 3], length_m: f64, color: Value) -> Value {
    // +x (the arrow's axis) turned onto +z: −90° about y.
    let h = std::f64::consts::FRAC_1_SQRT_2;
    json!({ "pose": pose(base, [0.0, -h, 0.0, h]), "shaft_length": length_m.max(1e-3), "shaft_diameter": 0.02,
            "head_length": 0.04, "head_diameter": 0.05, "color": color })
}

/// A sphere of diameter `d_m` at `p`.
pub fn sphere(p: [f64; 3], d_m: f64, color: Value) -> Value {
    json!({ "pose": pose(p, IDENTITY), "size": { "x": d_m, "y": d_m, "z": d_m }, "color": color })
}

/// A billboard text at `p`.
pub fn text(p: [f64; 3], text: &str) -> Value {
    json!({ "pose": pose(p, IDENTITY), "billboard": true, "font_size": 14.0, "scale_invariant": true,
            "color": color(1.0, 1.0, 1.0, 1.0), "text": text })
}

/// One scene entity in `frame_id`, kept until replaced (lifetime 0).
pub fn entity(
    t_s: f64,
    frame_id: &str,
    id: &str,
    triangles: Vec<Value>,
    arrows: Vec<Value>,
    spheres: Vec<Value>,
    texts: Vec<Value>,
) -> Value {
    json!({
        "timestamp": time(t_s), "frame_id": frame_id, "id": id, "lifetime": { "sec": 0, "nsec": 0 }, "frame_locked": true,
        "metadata": [], "arrows": arrows, "cubes": [], "spheres": spheres, "cylinders": [], "lines": [],
        "triangles": triangles, "texts": texts, "models": [],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schemas_are_json_and_name_foxglove_types() {
        for (s, name) in [(FRAME_TRANSFORM, "foxglove.FrameTransform"), (LOG, "foxglove.Log"), (SCENE_UPDATE, "foxglove.SceneUpdate")] {
            let v: Value = serde_json::from_str(s).unwrap();
            assert_eq!(v["title"], name);
        }
    }

    #[test]
    fn a_prism_is_24_triangles_and_times_split_into_sec_and_nsec() {
        let p = hexagonal_prism([0.0; 3], 0.2, 0.05, color(0.0, 1.0, 0.0, 1.0));
        assert_eq!(p["points"].as_array().unwrap().len(), 72);
        assert_eq!(time(1.25), json!({ "sec": 1, "nsec": 250_000_000 }));
    }
}
