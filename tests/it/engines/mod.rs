//! Into and out of game engines (docs/contract.md §2.4, §2.7, §8), against a
//! real server on port 0:
//!
//! - one scene sent in the `gltf`, `unity` and `unreal` conventions is one
//!   plan, its answer in each client's own terms;
//! - a rigid motion of the whole scene (figure and obstacles together)
//!   changes no joint angle;
//! - a figure whose root walks an arm into a ball is corrected, and the
//!   answer is clear in world time by an independent check;
//! - baked frames played back linearly and by slerp keep the clearance, by
//!   an independent forward kinematics and interpolation, where the keys
//!   alone played linearly do not; sparse frames get extra ones;
//! - 30 s at 90 Hz is baked; centimetres sent as metres are warned about;
//! - a placed scene sent in each convention exports the same glTF and BVH
//!   files, in glTF's axes and metres.
//!
//! The checks here compute forward kinematics, interpolation and the
//! conventions' axes themselves, from the skeleton's JSON, so they do not
//! repeat the service's code.

use crate::support;

use crate::support::{engine_scene, example_value, TestServer};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, Unit, UnitQuaternion, Vector3};
use parry3d_f64::query;
use parry3d_f64::shape::{Ball, Cylinder, Segment};
use serde_json::{json, Value};
use viapoint::core::skeleton::builtin_spec;

mod conventions;
mod figure;

use conventions::*;
use figure::*;

// ---------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn one_scene_in_three_conventions_is_one_plan() {
    let s = TestServer::start(SLOW_OK).await;
    let placed = Isometry3::from_parts(
        Translation3::new(2.0, 0.0, -3.0),
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 30f64.to_radians()),
    );
    for name in ["cy_right"] {
        let mut gltf = moved(&example_value(name), &placed);
        gltf["options"] = json!({ "output_rate_hz": 30, "clearance": 0.006 });
        let reference = plan(&s, &gltf).await;
        assert_eq!(reference["status"], "collision_free", "{name}");
        for conv in [Conv::Unity, Conv::Unreal] {
            let what = format!("{name} in {}", conv.name());
            let got = plan(&s, &conv.request(&gltf)).await;
            assert_eq!(got["status"], reference["status"], "{what}");
            assert!(got["warnings"].as_array().unwrap().is_empty(), "{what}: {}", got["warnings"]);
            let (ka, kb) = (reference["keyframes"].as_array().unwrap(), got["keyframes"].as_array().unwrap());
            assert_eq!(ka.len(), kb.len(), "{what}: keyframes");
            for (a, b) in ka.iter().zip(kb) {
                close(f(&a["time"]), f(&b["time"]), 1e-12, &what);
                assert_eq!(a["inserted"], b["inserted"], "{what}");
                same_pose(&a["pose"], &b["pose"], 1e-9, &what);
                // Roots and rotations come back in the client's terms.
                let (ra, rb) = (&a["root"], &b["root"]);
                let back = conv.point_back(arr3(&rb["position"]));
                for c in 0..3 {
                    close(f(&ra["position"][c]), back[c], 1e-12, &format!("{what} root"));
                }
                let qa = quaternion(&ra["rotation"]);
                let qb = quaternion(&json!(conv.quat_back(arr4(&rb["rotation"]))));
                assert!(qa.angle_to(&qb) < 1e-7, "{what}: root rotation");
            }
            let (ca, cb) = (reference["corrections"].as_array().unwrap(), got["corrections"].as_array().unwrap());
            assert_eq!(ca.len(), cb.len(), "{what}: corrections");
            for (a, b) in ca.iter().zip(cb) {
                assert_eq!((&a["limb"], &a["obstacle"], &a["selected"]), (&b["limb"], &b["obstacle"], &b["selected"]));
                for (x, y) in a["candidates"].as_array().unwrap().iter().zip(b["candidates"].as_array().unwrap()) {
                    close(conv.length(f(&x["distance"])), f(&y["distance"]), 1e-9, &format!("{what} distance"));
                    // Reasons give their lengths in the client's unit too.
                    let (rx, ry) = (x["reason"].as_str().unwrap_or(""), y["reason"].as_str().unwrap_or(""));
                    let (mx, my) = (lengths_in(rx, "m"), lengths_in(ry, conv.unit_symbol()));
                    assert_eq!(mx.len(), my.len(), "{what}: the lengths of {rx:?} in {ry:?}");
                    for (m, u) in mx.iter().zip(&my) {
                        // Printed to 1e-4 m (0.01 cm) either way.
                        assert!((conv.length(*m) - u).abs() <= conv.length(0.6e-4), "{what}: {rx:?} as {ry:?}");
                    }
                    if conv.unit_symbol() != "m" {
                        assert!(lengths_in(ry, "m").is_empty(), "{what}: metres left in {ry:?}");
                    }
                }
            }
            let (fa, fb) = (reference["frames"].as_array().unwrap(), got["frames"].as_array().unwrap());
            assert_eq!(fa.len(), fb.len(), "{what}: frames");
            for (a, b) in fa.iter().zip(fb) {
                same_pose(&a["pose"], &b["pose"], 1e-9, &what);
                for (j, q) in a["rotations"].as_object().unwrap() {
                    let back = quaternion(&json!(conv.quat_back(arr4(&b["rotations"][j]))));
                    assert!(quaternion(q).angle_to(&back) < 1e-7, "{what}: {j} at {}", a["time"]);
                }
            }
        }
    }
    s.shutdown().await;
}

#[test]
fn a_rigid_motion_of_the_whole_scene_changes_no_angle() {
    let engine = viapoint::api::Engine::default();
    let answer =
        |req: &Value| serde_json::to_value(engine.plan_bytes(&serde_json::to_vec(req).unwrap()).unwrap()).unwrap();
    let base = example_value("cy_right");
    let reference = answer(&base);
    for (axis, angle, t) in
        [(Vector3::y(), 0.8, [3.0, 0.0, -7.0]), (Vector3::new(1.0, 2.0, 0.5), 1.1, [3.0, -1.5, 7.25])]
    {
        let iso = Isometry3::from_parts(
            Translation3::from(Vector3::from(t)),
            UnitQuaternion::from_axis_angle(&Unit::new_normalize(axis), angle),
        );
        let got = answer(&moved(&base, &iso));
        assert_eq!(got["status"], "collision_free");
        let (ka, kb) = (reference["keyframes"].as_array().unwrap(), got["keyframes"].as_array().unwrap());
        assert_eq!(ka.len(), kb.len());
        for (a, b) in ka.iter().zip(kb) {
            close(f(&a["time"]), f(&b["time"]), 1e-12, "time");
            same_pose(&a["pose"], &b["pose"], 1e-6, &format!("turned {angle} rad about {axis:?}"));
        }
        // The inserted keyframe stands where the figure was put.
        let inserted = kb.iter().find(|k| k["inserted"] == true).unwrap();
        let r = root(&inserted["root"]);
        assert!((r.translation.vector - iso.translation.vector).norm() < 1e-12);
        assert!(r.rotation.angle_to(&iso.rotation) < 1e-7);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_walking_root_is_a_collision_and_its_correction_holds_in_world_time() {
    let s = TestServer::start(SLOW_OK).await;
    // The arm held still, forward; the figure walks 0.7 m to its right and
    // turns 15°: only its root carries the hand into the ball.
    let pose = json!({ "r_shoulder": [50, 10, 0], "r_elbow": [60, 0] });
    let req = json!({
        "keyframes": [
            { "time": 0, "pose": pose, "root": { "position": [0.4, 0, 0] } },
            { "time": 1.2, "pose": pose, "root": { "position": [-0.3, 0, 0], "rotation": [0, 0.1305261922200516, 0, 0.9914448613738104] } }
        ],
        "obstacles": [{ "id": "ball", "shape": { "type": "sphere", "radius": 0.05 }, "position": [0.0, 1.2, 0.5] }],
        "options": { "include_candidates": false }
    });
    let answer = plan(&s, &req).await;
    assert_eq!(answer["status"], "collision_free", "{answer}");
    let keys = answer["keyframes"].as_array().unwrap();
    assert!(keys.len() > 2, "a via point was needed: {answer}");
    let fig = Figure::builtin();
    let obstacles = req["obstacles"].as_array().unwrap().clone();
    // The motion as the contract defines it, computed here: the joints'
    // clamped spline through the answer's keyframes (viapoint's own Spline,
    // pinned by its tests), the root linear and slerped between the input
    // keyframes (nalgebra's slerp), forward kinematics from the JSON.
    let sk = viapoint::core::skeleton::builtin("adult-50th").unwrap();
    let full = |p: &Value| -> Vec<f64> {
        let mut q = vec![0.0; sk.dof_count];
        for (name, a) in p.as_object().unwrap() {
            let j = &sk.joints[sk.joint_index(name).unwrap()];
            for (k, x) in a.as_array().unwrap().iter().enumerate() {
                q[j.dof(k)] = f(x);
            }
        }
        q
    };
    let gap_over = |keys: &[Value]| {
        let times: Vec<f64> = keys.iter().map(|k| f(&k["time"])).collect();
        let poses: Vec<Vec<f64>> = keys.iter().map(|k| full(&k["pose"])).collect();
        let refs: Vec<&[f64]> = poses.iter().map(|p| p.as_slice()).collect();
        let spline = viapoint::core::spline::Spline::interpolate(&times, &refs);
        let (r0, r1) = (root(&req["keyframes"][0]["root"]), root(&req["keyframes"][1]["root"]));
        let mut best = f64::INFINITY;
        for i in 0..=2400 {
            let t = 1.2 * i as f64 / 2400.0;
            let q = spline.eval(t);
            let mut pose = serde_json::Map::new();
            for j in &sk.joints {
                pose.insert(j.name.clone(), json!(q[j.pose_span()]));
            }
            let frames = fig.world(&lerp_root(&r0, &r1, t / 1.2), &fig.rotations_of(&Value::Object(pose)));
            best = best.min(fig.gap(&frames, &obstacles));
        }
        best
    };
    let input: Vec<Value> = req["keyframes"].as_array().unwrap().clone();
    assert!(gap_over(&input) < 0.0, "the uncorrected walk goes through the ball");
    let corrected = gap_over(keys);
    assert!(corrected >= 0.005 - 1e-9, "the corrected walk keeps the clearance: {corrected}");
    // Inserted keyframes stand on the root's straight path.
    for k in keys.iter().filter(|k| k["inserted"] == true) {
        let s = f(&k["time"]) / 1.2;
        let expect = lerp_root(&root(&req["keyframes"][0]["root"]), &root(&req["keyframes"][1]["root"]), s);
        let got = root(&k["root"]);
        assert!((got.translation.vector - expect.translation.vector).norm() < 1e-12);
        assert!(got.rotation.angle_to(&expect.rotation) < 1e-7);
    }
    s.shutdown().await;
}

/// The smallest gap (glTF metres) over `steps` points of every interval
/// between consecutive `frames`, played back linearly (angles) or by slerp
/// (the answer's own rotations), the root linearly and slerped.
fn playback_gap(fig: &Figure, frames: &[Value], obstacles: &[Value], slerp: bool, steps: usize) -> f64 {
    let mut best = f64::INFINITY;
    for w in frames.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let root_of = |fr: &Value| fr.get("root").map_or(Isometry3::identity(), root);
        let (ra, rb) = (root_of(a), root_of(b));
        for i in 0..=steps {
            let s = i as f64 / steps as f64;
            let local: Vec<UnitQuaternion<f64>> = if slerp {
                fig.joints
                    .iter()
                    .map(|j| match (a["rotations"].get(&j.name), b["rotations"].get(&j.name)) {
                        (Some(qa), Some(qb)) => {
                            quaternion(qa).try_slerp(&quaternion(qb), s, 1e-12).unwrap_or(quaternion(qa))
                        }
                        _ => UnitQuaternion::identity(),
                    })
                    .collect()
            } else {
                let mut pose = serde_json::Map::new();
                for (j, x) in a["pose"].as_object().unwrap() {
                    let y = b["pose"][j].as_array().unwrap();
                    let v: Vec<f64> =
                        x.as_array().unwrap().iter().zip(y).map(|(p, q)| f(p) + (f(q) - f(p)) * s).collect();
                    pose.insert(j.clone(), json!(v));
                }
                fig.rotations_of(&Value::Object(pose))
            };
            best = best.min(fig.gap(&fig.world(&lerp_root(&ra, &rb, s), &local), obstacles));
        }
    }
    best
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn baked_frames_keep_the_clearance_as_engines_play_them() {
    let s = TestServer::start(SLOW_OK).await;
    let fig = Figure::builtin();
    let mut req = example_value("cy_right");
    let obstacles = req["obstacles"].as_array().unwrap().clone();
    // The complaint: the three keys of the answer, played linearly
    // as an engine plays keys, put the hand inside the cylinder.
    let keys_only = plan(&s, &req).await;
    let mut keys: Vec<Value> = keys_only["keyframes"].as_array().unwrap().clone();
    for k in &mut keys {
        // Input keyframes echo only the joints they gave; the others are at rest.
        let mut full = serde_json::Map::new();
        for j in &fig.joints {
            full.insert(j.name.clone(), k["pose"].get(&j.name).cloned().unwrap_or(json!(vec![0.0; j.axes.len()])));
        }
        k["pose"] = Value::Object(full);
    }
    let keys_gap = playback_gap(&fig, &keys, &obstacles, false, 200);
    assert!(keys_gap < 0.0, "the keys alone, played linearly, cut into Cy: {keys_gap}");

    for rate in [30.0, 90.0, 4.0] {
        req["options"] = json!({ "output_rate_hz": rate, "include_candidates": false });
        let answer = plan(&s, &req).await;
        assert_eq!(answer["status"], "collision_free");
        let frames = answer["frames"].as_array().unwrap();
        let extra = frames.iter().filter(|fr| fr.get("extra") == Some(&json!(true))).count();
        let grid = (rate as usize) + 1;
        assert_eq!(frames.len(), grid + extra, "{rate} Hz");
        assert!(answer["warnings"].as_array().unwrap().is_empty(), "{rate} Hz: {}", answer["warnings"]);
        for (k, fr) in frames.iter().filter(|fr| fr.get("extra").is_none()).enumerate() {
            close(f(&fr["time"]), k as f64 / rate, 1e-12, "the grid");
        }
        for slerp in [false, true] {
            let gap = playback_gap(&fig, frames, &obstacles, slerp, 40);
            assert!(gap >= 0.005 - 1e-9, "{rate} Hz, slerp {slerp}: {gap}");
        }
        if rate == 4.0 {
            // Four frames a second cannot follow the swing round Cy: extra frames do.
            assert!(extra > 0, "4 Hz needs extra frames");
            let grid_only: Vec<Value> = frames.iter().filter(|fr| fr.get("extra").is_none()).cloned().collect();
            let without = playback_gap(&fig, &grid_only, &obstacles, false, 40);
            assert!(without < 0.005, "without them the chords cut closer: {without}");
        }
    }
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn thirty_seconds_at_ninety_hertz_are_baked() {
    let s = TestServer::start(SLOW_OK).await;
    let req = json!({
        "keyframes": [
            { "time": 0, "pose": { "r_shoulder": [0, 10, 0] } },
            { "time": 30, "pose": { "r_shoulder": [60, 10, 0] } }
        ],
        "options": { "output_rate_hz": 90 }
    });
    let answer = plan(&s, &req).await;
    let frames = answer["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 2701);
    assert_eq!(f(&frames[2700]["time"]), 30.0);
    // A frame's rotation is its angles': flexion about −X by 0°…60°.
    let mid = &frames[1350];
    let flex = f(&mid["pose"]["r_shoulder"][0]);
    assert!((flex - 30.0).abs() < 1e-9, "smoothstep midway: {flex}");
    let expect = UnitQuaternion::from_axis_angle(&-Vector3::x_axis(), flex.to_radians())
        * UnitQuaternion::from_axis_angle(&-Vector3::z_axis(), 10f64.to_radians());
    assert!(quaternion(&mid["rotations"]["r_shoulder"]).angle_to(&expect) < 1e-7);
    // Past the output limit: a 422 that names it.
    let s2 = TestServer::start(&["--max-output-frames", "2000", "--deadline-ms", "600000"]).await;
    let res = s2.post_json("/v1/plan", &req).await;
    assert_eq!(res.status(), 422);
    let p: Value = res.json().await.unwrap();
    assert_eq!(p["errors"][0]["path"], "options.output_rate_hz");
    s2.shutdown().await;
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_scene_in_the_wrong_unit_is_warned_about() {
    let s = TestServer::start(SLOW_OK).await;
    let base = example_value("cy_right");
    let suspect = |p: &Value| p["warnings"].as_array().unwrap().iter().find(|w| w["kind"] == "units_suspect").cloned();
    // Centimetres sent as metres (the default convention) used to come back
    // collision_free in silence.
    let mut cm = base.clone();
    for o in cm["obstacles"].as_array_mut().unwrap() {
        o["position"] = json!(arr3(&o["position"]).map(|x| 100.0 * x));
        o["shape"]["radius"] = json!(100.0 * f(&o["shape"]["radius"]));
        o["shape"]["half_height"] = json!(100.0 * f(&o["shape"]["half_height"]));
    }
    let w = suspect(&plan(&s, &cm).await).expect("centimetres under gltf are suspect");
    assert_eq!((&w["obstacle"], f(&w["factor"])), (&json!("Cy"), 0.01));
    assert!(w["message"].as_str().unwrap().contains("\"convention\": \"unreal\""), "{w}");
    // The same numbers declared as Unreal's centimetres: no warning, and the
    // plan the metres give.
    let mut unreal = Conv::Unreal.request(&base);
    let reference = plan(&s, &base).await;
    let got = plan(&s, &unreal).await;
    assert!(suspect(&got).is_none(), "{}", got["warnings"]);
    assert_eq!(got["keyframes"].as_array().unwrap().len(), reference["keyframes"].as_array().unwrap().len());
    // Metres declared as Unreal's centimetres: every obstacle under 5 cm.
    unreal["obstacles"] = base["obstacles"].clone();
    let w = suspect(&plan(&s, &unreal).await).expect("metres under unreal are suspect");
    assert_eq!(f(&w["factor"]), 100.0);
    // A scene in metres within reach: silent.
    assert!(suspect(&reference).is_none());
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_engine_scene_answers_in_unreal_terms() {
    let s = TestServer::start(SLOW_OK).await;
    let answer = plan(&s, &engine_scene()).await;
    assert_eq!(answer["status"], "collision_free", "{answer}");
    let w = &answer["warnings"][0];
    assert_eq!(
        (&w["kind"], &w["keyframe"], &w["angle"], &w["limit"]),
        (&json!("clamped_to_limits"), &json!(0), &json!(-5.0), &json!(0.0))
    );
    assert_eq!(answer["keyframes"][0]["pose"]["r_elbow"], json!([0.0, 0.0]), "echoed clamped");
    // Frames carry Unreal roots (centimetres, Z up): the last is the last keyframe's.
    // The rate's 31 frames, and any extra frame playback checking inserted
    // between two of them (marked `extra`).
    let frames: Vec<&Value> =
        answer["frames"].as_array().unwrap().iter().filter(|f| f.get("extra").is_none()).collect();
    assert_eq!(frames.len(), 31);
    let last = &frames[30]["root"];
    assert_eq!(arr3(&last["position"]), [2.0, -5.0, 0.0]);
    let q = quaternion(&last["rotation"]);
    assert!(q.angle_to(&UnitQuaternion::from_axis_angle(&-Vector3::z_axis(), 5f64.to_radians())) < 1e-7);
    // Halfway, linearly: (1, −2.5, 0) cm.
    let mid = &frames[15];
    let p = arr3(&mid["root"]["position"]);
    for (a, b) in p.iter().zip([1.0, -2.5, 0.0]) {
        close(*a, b, 1e-12, "halfway root");
    }
    s.shutdown().await;
}

/// The numbers `text` gives followed by ` unit` (a word of its own).
fn lengths_in(text: &str, unit: &str) -> Vec<f64> {
    let words: Vec<&str> = text.split([' ', '(', ')']).collect();
    words.windows(2).filter(|w| w[1] == unit).filter_map(|w| w[0].parse::<f64>().ok()).collect()
}

/// Two JSON values alike, numbers to `tol` relative.
fn same_json(a: &Value, b: &Value, tol: f64, at: &str) {
    match (a, b) {
        (Value::Number(_), Value::Number(_)) => close(f(a), f(b), tol, at),
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{at}: lengths");
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                same_json(p, q, tol, &format!("{at}[{i}]"));
            }
        }
        (Value::Object(x), Value::Object(y)) => {
            assert_eq!(x.keys().collect::<Vec<_>>(), y.keys().collect::<Vec<_>>(), "{at}: keys");
            for (k, p) in x {
                same_json(p, &y[k], tol, &format!("{at}.{k}"));
            }
        }
        _ => assert_eq!(a, b, "{at}"),
    }
}

/// `POST /v1/plan` answered as a file: its status header and bytes.
async fn export(s: &TestServer, req: &Value, accept: &str) -> (String, Vec<u8>) {
    let res = s.json_request("/v1/plan", req).header("accept", accept).send().await.unwrap();
    assert_eq!(res.status(), 200, "{accept}");
    assert_eq!(res.headers()["content-type"], accept);
    let status = res.headers()["x-viapoint-status"].to_str().unwrap().to_string();
    (status, res.bytes().await.unwrap().to_vec())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn exports_are_in_the_file_format_s_axes_whatever_the_convention() {
    // One placed, walking scene sent in glTF, Unity and Unreal terms: the
    // glTF and BVH files are the same motion in glTF's axes and metres,
    // number for number (the centimetres' division may change a last bit).
    let s = TestServer::start(SLOW_OK).await;
    let gltf = support::placed_scene();
    let (status, glb) = export(&s, &gltf, "model/gltf-binary").await;
    assert_eq!(status, "collision_free");
    let (_, bvh) = export(&s, &gltf, "application/x-bvh").await;
    let reference = support::gltf::parse(&glb);
    let bvh = String::from_utf8(bvh).unwrap();
    for conv in [Conv::Unity, Conv::Unreal] {
        let what = conv.name();
        let req = conv.request(&gltf);
        let (got_status, got) = export(&s, &req, "model/gltf-binary").await;
        assert_eq!(got_status, status, "{what}");
        let got = support::gltf::parse(&got);
        same_json(&reference.doc, &got.doc, 1e-9, &format!("{what}: glTF"));
        for i in 0..reference.doc["accessors"].as_array().unwrap().len() {
            let (a, b) = (reference.accessor(i), got.accessor(i));
            for (r, (x, y)) in a.iter().zip(&b).enumerate() {
                for (c, (p, q)) in x.iter().zip(y).enumerate() {
                    close(*p, *q, 1e-9, &format!("{what}: accessor {i} [{r}][{c}]"));
                }
            }
        }
        let (_, got) = export(&s, &req, "application/x-bvh").await;
        let got = String::from_utf8(got).unwrap();
        let (a, b): (Vec<&str>, Vec<&str>) = (bvh.split_whitespace().collect(), got.split_whitespace().collect());
        assert_eq!(a.len(), b.len(), "{what}: BVH words");
        for (k, (x, y)) in a.iter().zip(&b).enumerate() {
            match (x.parse::<f64>(), y.parse::<f64>()) {
                (Ok(p), Ok(q)) => close(p, q, 1e-9, &format!("{what}: BVH number {k}")),
                _ => assert_eq!(x, y, "{what}: BVH word {k}"),
            }
        }
    }
    s.shutdown().await;
}
