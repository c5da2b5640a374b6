//! Shared by the integration suites of `tests/it/` (and by the two memory
//! binaries, `tests/service_memory.rs` and `tests/service_stall.rs`), so no suite keeps
//! its own copy of a helper:
//!
//! - here: the requests of `examples/`, plans with their one wall-clock
//!   number (`stats.elapsed_ms`) zeroed, as JSON values and as text;
//! - [`scenes`]: scenes built inline (a reach past a ball, the issue's
//!   cylinder, a placed and walking figure, a mobility request);
//! - [`server`]: the real service on port 0 (in this process, or the binary
//!   in its own, its log read as it comes) with a client and its request
//!   helpers (a plan held on its worker by the delay test hook, for as long
//!   as a test needs a worker busy), waiting for a busy worker, a queued
//!   job or a closed listener, a raw socket exchange, one answer read off a
//!   kept-alive raw connection, and the check of a problem answer;
//! - [`gltf`]: a reader of binary glTF written from the specification.

pub mod gltf;
pub mod scenes;
pub mod server;

// Re-exported so suites name them `support::X`.
pub use scenes::{cylinder_scene, engine_scene, mobility_request, placed_scene, scene};
pub use server::{
    expect_problem, raw_exchange, read_answer, sigterm, spawn_binary, until_busy, until_queued, until_refused,
    until_waiting, ServiceClient, TestServer, DELAY_HEADER, HOLD,
};

use serde_json::Value;
use std::time::{Duration, Instant};
use viapoint::api::Engine;
use viapoint::core::skeleton::Skeleton;
use viapoint::core::spline::Spline;

// ---------------------------------------------------------------------------
// examples/
// ---------------------------------------------------------------------------

/// The text of `examples/NAME.json`.
pub fn example(name: &str) -> String {
    std::fs::read_to_string(format!("{}/examples/{name}.json", env!("CARGO_MANIFEST_DIR"))).expect("example exists")
}

/// `examples/NAME.json` as JSON.
pub fn example_value(name: &str) -> Value {
    serde_json::from_str(&example(name)).expect("examples are JSON")
}

/// Names of every request in `examples/` (the files without `.json`), sorted.
pub fn all_example_names() -> Vec<String> {
    let dir = format!("{}/examples", env!("CARGO_MANIFEST_DIR"));
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("examples/ exists")
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter_map(|f| f.strip_suffix(".json").map(str::to_owned))
        .collect();
    names.sort();
    names
}

/// Names of the plan requests in `examples/` (every file but the mobility
/// request), sorted.
pub fn example_names() -> Vec<String> {
    all_example_names().into_iter().filter(|n| !n.starts_with("mobility")).collect()
}

// ---------------------------------------------------------------------------
// Plans, their wall-clock number zeroed
// ---------------------------------------------------------------------------

/// Sets every `elapsed_ms` in a JSON value (a plan, a batch answer) to 0,
/// so answers can be compared.
pub fn zero_elapsed_value(v: &mut Value) {
    match v {
        Value::Object(o) => {
            for (k, x) in o.iter_mut() {
                if k == "elapsed_ms" {
                    *x = Value::from(0.0);
                } else {
                    zero_elapsed_value(x);
                }
            }
        }
        Value::Array(a) => a.iter_mut().for_each(zero_elapsed_value),
        _ => {}
    }
}

/// `stats.elapsed_ms` is the one wall-clock number of a plan: set it to 0
/// in the raw JSON text, so answers can be compared byte for byte.
pub fn zero_elapsed(text: &str) -> String {
    const KEY: &str = "\"elapsed_ms\":";
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(i) = rest.find(KEY) {
        out.push_str(&rest[..i + KEY.len()]);
        out.push('0');
        rest = &rest[i + KEY.len()..];
        let end = rest
            .find(|c: char| !(c.is_ascii_digit() || matches!(c, '.' | 'e' | 'E' | '+' | '-')))
            .unwrap_or(rest.len());
        rest = &rest[end..];
    }
    out.push_str(rest);
    out
}

/// The plan of a request body as JSON, `stats.elapsed_ms` zeroed.
pub fn plan_json(body: &str) -> Value {
    let p = Engine::default().plan_bytes(body.as_bytes()).expect("valid request");
    let mut v = serde_json::to_value(p).expect("serialises");
    zero_elapsed_value(&mut v);
    v
}

/// The plan of `examples/NAME.json`, pretty-printed with a final newline.
pub fn plan_text(name: &str) -> String {
    let mut s = serde_json::to_string_pretty(&plan_json(&example(name))).expect("serialises");
    s.push('\n');
    s
}

/// The CLI's answer for `req` as compact text, `elapsed_ms` zeroed (the CLI
/// is a thin shell over `Engine::default`).
pub fn reference(req: &Value) -> String {
    let plan = Engine::default().plan_bytes(&serde_json::to_vec(req).unwrap()).unwrap();
    zero_elapsed(&serde_json::to_string(&plan).unwrap())
}

/// How long planning `req` takes on this build, so that timing tests hold
/// in debug and release alike.
pub fn time_to_plan(req: &Value) -> Duration {
    let body = serde_json::to_vec(req).unwrap();
    let started = Instant::now();
    Engine::default().plan_bytes(&body).unwrap();
    started.elapsed()
}

/// A keyframe's (or frame's) pose object of the JSON answer as a full pose
/// vector (joints it does not name at 0, as the contract says).
pub fn pose_vector(sk: &Skeleton, pose: &Value) -> Vec<f64> {
    let mut q = vec![0.0; sk.dof_count];
    for (name, angles) in pose.as_object().unwrap() {
        let j = &sk.joints[sk.joint_index(name).unwrap()];
        for (k, a) in angles.as_array().unwrap().iter().enumerate() {
            q[j.dof(k)] = a.as_f64().unwrap();
        }
    }
    q
}

/// The spline of an answer's (or a request's) keyframes.
pub fn spline_of(sk: &Skeleton, keyframes: &Value) -> Spline {
    let keys = keyframes.as_array().unwrap();
    let times: Vec<f64> = keys.iter().map(|k| k["time"].as_f64().unwrap()).collect();
    let poses: Vec<Vec<f64>> = keys.iter().map(|k| pose_vector(sk, &k["pose"])).collect();
    let refs: Vec<&[f64]> = poses.iter().map(Vec::as_slice).collect();
    Spline::interpolate(&times, &refs)
}

/// `root: {position, rotation}` of the JSON answer as an isometry.
pub fn root_of(r: &Value) -> nalgebra::Isometry3<f64> {
    let p = |i: usize| r["position"][i].as_f64().unwrap();
    let q = |i: usize| r["rotation"][i].as_f64().unwrap();
    nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(p(0), p(1), p(2)),
        nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q(3), q(0), q(1), q(2))),
    )
}
