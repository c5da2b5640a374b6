//! Scenes built inline, so a suite needs no file to plan.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use serde_json::{json, Value};

/// A two-keyframe right-arm reach past a ball; `i` varies the ball, the
/// reach and the options so that every `i` is a different scene.
pub fn scene(i: usize) -> Value {
    let dx = (i % 4) as f64 * 0.01;
    let dz = (i / 4 % 4) as f64 * 0.01;
    let flex = 70 + (i / 16 % 4) * 5;
    json!({
        "keyframes": [
            { "time": 0, "pose": { "r_shoulder": [0, 10, 0], "r_elbow": [20, 0] } },
            { "time": 1, "pose": { "r_shoulder": [flex, 10, 0], "r_elbow": [30, 0] } }
        ],
        "obstacles": [
            { "id": "Ball", "shape": { "type": "sphere", "radius": 0.05 }, "position": [-0.30 + dx, 1.05, 0.45 + dz] }
        ],
        "options": { "max_keyframes_inserted": 2 }
    })
}

/// The scene of the issue: a right arm swinging forward past a vertical cylinder.
pub fn cylinder_scene() -> Value {
    json!({
        "keyframes": [
            { "time": 0, "pose": { "r_shoulder": [0, 10, 0], "r_elbow": [20, 0] } },
            { "time": 1, "pose": { "r_shoulder": [80, 10, 0], "r_elbow": [30, 0] } }
        ],
        "obstacles": [
            { "id": "Cy", "shape": { "type": "cylinder", "radius": 0.04, "half_height": 0.2 }, "position": [-0.30, 1.0, 0.45] }
        ],
        "options": { "max_keyframes_inserted": 2 }
    })
}

/// The cylinder as a game engine sends it, with every engine field
/// of the contract: Unreal's convention (Z up, X forward, centimetres), the
/// figure placed and walking 5 cm aside while turning 5°, an elbow angle
/// past its limit clamped, and the answer baked at 30 Hz.
pub fn engine_scene() -> Value {
    json!({
        "convention": "unreal",
        "keyframes": [
            { "time": 0, "pose": { "r_shoulder": [0, 10, 0], "r_elbow": [-5, 0] },
              "root": { "position": [0, 0, 0] } },
            { "time": 1, "pose": { "r_shoulder": [80, 10, 0], "r_elbow": [30, 0] },
              "root": { "position": [2, -5, 0], "rotation": [0, 0, -0.043619387365336, 0.999048221581858] } }
        ],
        "obstacles": [
            { "id": "Cy", "shape": { "type": "cylinder", "radius": 4, "half_height": 20 }, "position": [45, 30, 100] }
        ],
        "options": { "max_keyframes_inserted": 2, "clamp_to_limits": true, "output_rate_hz": 30, "clearance": 0.5 }
    })
}

/// A figure placed away from the origin and moving, in glTF terms: the arm
/// held still and forward while the root walks 0.7 m to the figure's right
/// and turns 15°, which carries the hand into a ball (one correction); the
/// whole scene — roots and ball, in world coordinates — then moved 2 m
/// along +X and 3 m along −Z and turned 30° about +Y, so no root is the
/// origin or unturned.
pub fn placed_scene() -> Value {
    let world = Isometry3::from_parts(
        Translation3::new(2.0, 0.0, -3.0),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 30f64.to_radians()),
    );
    let root = |x: f64, turn_deg: f64| {
        let iso = world
            * Isometry3::from_parts(
                Translation3::new(x, 0.0, 0.0),
                UnitQuaternion::from_axis_angle(&Vector3::y_axis(), turn_deg.to_radians()),
            );
        let (p, q) = (iso.translation.vector, iso.rotation);
        json!({ "position": [p.x, p.y, p.z], "rotation": [q.i, q.j, q.k, q.w] })
    };
    let ball = world * Point3::new(0.0, 1.2, 0.5);
    let pose = json!({ "r_shoulder": [50, 10, 0], "r_elbow": [60, 0] });
    json!({
        "keyframes": [
            { "time": 0, "pose": pose, "root": root(0.4, 0.0) },
            { "time": 1.2, "pose": pose, "root": root(-0.3, 15.0) }
        ],
        "obstacles": [{ "id": "ball", "shape": { "type": "sphere", "radius": 0.05 }, "position": [ball.x, ball.y, ball.z] }],
        "options": { "include_candidates": false }
    })
}

/// A mobility request for the right hand.
pub fn mobility_request() -> Value {
    json!({ "pose": { "r_shoulder": [40, 20, 10], "r_elbow": [70, 0] }, "arm": "right", "point": "hand" })
}
