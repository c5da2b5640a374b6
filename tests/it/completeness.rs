//! The three kinds of scene the search once left `unresolved` although a
//! plain random search clears each (docs/method.md §5): lowering an
//! abducted arm past a short bar (the elbow task, and the DOF limits of the
//! re-interpolated arm), a large ball met by the hand and the forearm and a
//! box met later, and both arms meeting obstacles at the same instant. Each
//! must end `collision_free`, with the keyframes it takes asserted, and be
//! clear on an independent dense re-check of the answer's own motion.

use crate::pipeline::dense_min_distance;
use crate::support::{plan_json, spline_of};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::shape::{Ball, Cuboid, Cylinder, Shape};
use serde_json::Value;
use viapoint::core::plan::VERIFY_CLEARANCE_FRACTION;
use viapoint::core::skeleton::builtin;
use viapoint::core::spline::Spline;

/// The default clearance, metres (docs/contract.md).
const CLEARANCE: f64 = 0.005;

fn scene(path: &str) -> String {
    let path = format!("{}/tests/data/{path}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The request's obstacles as parry shapes placed in the world, for the
/// dense re-check (spheres, boxes and cylinders; rotations `[x, y, z, w]`).
fn parry_obstacles(req: &Value) -> Vec<(Box<dyn Shape>, Isometry3<f64>)> {
    let f = |v: &Value| v.as_f64().expect("a number");
    req["obstacles"]
        .as_array()
        .expect("obstacles")
        .iter()
        .map(|o| {
            let s = &o["shape"];
            let shape: Box<dyn Shape> = match s["type"].as_str() {
                Some("sphere") => Box::new(Ball::new(f(&s["radius"]))),
                Some("box") => {
                    let h = &s["half_extents"];
                    Box::new(Cuboid::new(Vector3::new(f(&h[0]), f(&h[1]), f(&h[2]))))
                }
                Some("cylinder") => Box::new(Cylinder::new(f(&s["half_height"]), f(&s["radius"]))),
                other => panic!("no parry shape for {other:?} here"),
            };
            let p = &o["position"];
            let r = o.get("rotation").cloned().unwrap_or(serde_json::json!([0.0, 0.0, 0.0, 1.0]));
            let q = UnitQuaternion::from_quaternion(Quaternion::new(f(&r[3]), f(&r[0]), f(&r[1]), f(&r[2])));
            (shape, Isometry3::from_parts(Translation3::new(f(&p[0]), f(&p[1]), f(&p[2])), q))
        })
        .collect()
}

fn inserted(p: &Value) -> Vec<&Value> {
    p["keyframes"].as_array().expect("keyframes").iter().filter(|k| k["inserted"] == true).collect()
}

/// The contacts of the motion before any correction: what the plan reports
/// when it may insert nothing, as (limb, obstacle) pairs.
fn contacts(body: &str) -> Vec<(String, String)> {
    let mut req: Value = serde_json::from_str(body).expect("json");
    req["options"]["max_keyframes_inserted"] = 0.into();
    let p = plan_json(&req.to_string());
    assert_eq!(p["status"], "unresolved", "the scene collides to begin with: {p}");
    let mut v: Vec<(String, String)> = p["unresolved"]
        .as_array()
        .expect("unresolved")
        .iter()
        .map(|u| (u["limb"].as_str().unwrap_or_default().into(), u["obstacle"].as_str().unwrap_or_default().into()))
        .collect();
    v.sort();
    v
}

/// `collision_free`, and clear of every obstacle on a dense re-check by
/// parry's own distances (the certificate's fraction of the clearance
/// between the planner's samples).
fn assert_clear(body: &str, p: &Value) {
    assert_eq!(p["status"], "collision_free", "{p}");
    let req: Value = serde_json::from_str(body).expect("json");
    let sk = builtin("adult-50th").expect("built-in");
    let min = dense_min_distance(&sk, p, &parry_obstacles(&req), 40, false);
    assert!(min >= VERIFY_CLEARANCE_FRACTION * CLEARANCE - 1e-9, "the answer comes within {min} m of an obstacle");
}

/// The worst excursion of any DOF outside its limits (degrees) over 4001
/// samples of a motion.
fn worst_overshoot(spline: &Spline) -> f64 {
    let sk = builtin("adult-50th").expect("built-in");
    let (t0, t1) = spline.span();
    let mut worst: f64 = 0.0;
    for i in 0..=4000 {
        let q = spline.eval(t0 + (t1 - t0) * i as f64 / 4000.0);
        for j in &sk.joints {
            for (k, d) in j.dofs.iter().enumerate() {
                let v = q[j.dof(k)];
                worst = worst.max(v - d.max_deg).max(d.min_deg - v);
            }
        }
    }
    worst
}

/// Lowering a strongly abducted arm past a short cylinder in front of the
/// upper arm (tests/data/completeness_lowering_elbow.json): one contact of
/// the upper arm. The via points must not swing the re-interpolated arm
/// outside its DOF limits — before that was part of a path's validity, the
/// answer's motion reached −117° on the shoulder's rotation (limits
/// −90..70) and then nothing valid was found. Held by sampling the answer's
/// own spline densely, not by the planner's closed form; the input motion is
/// checked the same way, so the limits are the via points' doing.
///
/// Two keyframes, not one: the first via posture the search certifies
/// leaves 0.74–0.79 s of contact (a partial correction), which a second
/// clears. Whether one posture could clear the whole contact is open.
#[test]
fn lowering_an_abducted_arm_past_a_short_bar_ends_clear_within_its_limits() {
    let body = scene("completeness_lowering_elbow.json");
    assert_eq!(contacts(&body), [("r_upper_arm".to_string(), "Cz".to_string())]);
    let sk = builtin("adult-50th").expect("built-in");
    let input: Value = serde_json::from_str(&body).expect("json");
    assert!(worst_overshoot(&spline_of(&sk, &input["keyframes"])) <= 1e-9, "the input motion is within limits");
    let p = plan_json(&body);
    assert_clear(&body, &p);
    assert_eq!(inserted(&p).len(), 2, "keyframes inserted: {}", p["keyframes"]);
    let over = worst_overshoot(&spline_of(&sk, &p["keyframes"]));
    assert!(over <= 1e-6, "the answer's motion leaves a DOF's limits by {over:.3}°");
    assert!(
        p["warnings"].as_array().expect("warnings").iter().all(|w| w["kind"] != "limit_overshoot"),
        "no limit_overshoot warning: {}",
        p["warnings"]
    );
}

/// A 2 s raise of the arm overhead past a large ball (r 10 cm) that the hand
/// and the forearm both meet, and a box the hand and forearm meet later
/// (tests/data/completeness_ball_and_box.json): four contacts, which one
/// via keyframe clears.
#[test]
fn a_ball_met_by_hand_and_forearm_and_a_box_after_it_are_cleared_by_one_keyframe() {
    let body = scene("completeness_ball_and_box.json");
    let pairs = |limb: &str, obstacle: &str| (limb.to_string(), obstacle.to_string());
    assert_eq!(
        contacts(&body),
        [pairs("r_forearm", "ball"), pairs("r_forearm", "crate"), pairs("r_hand", "ball"), pairs("r_hand", "crate")]
    );
    let p = plan_json(&body);
    assert_clear(&body, &p);
    assert_eq!(inserted(&p).len(), 1, "keyframes inserted: {}", p["keyframes"]);
}

/// Both arms meet an obstacle each at the same instant
/// (tests/data/oracle_scenes/both_arms.json): one keyframe carries both
/// arms' via postures, each the one its correction selected.
#[test]
fn both_arms_meeting_obstacles_at_one_instant_share_one_keyframe() {
    let body = scene("oracle_scenes/both_arms.json");
    let p = plan_json(&body);
    assert_clear(&body, &p);
    let keys = inserted(&p);
    assert_eq!(keys.len(), 1, "keyframes inserted: {}", p["keyframes"]);
    let key = keys[0];
    let corrections = p["corrections"].as_array().expect("corrections");
    let mut arms: Vec<&str> = corrections.iter().map(|c| c["arm"].as_str().unwrap_or_default()).collect();
    arms.sort();
    assert_eq!(arms, ["left", "right"]);
    for c in corrections {
        assert_eq!(c["time"], key["time"], "the correction of the {} arm is at the keyframe's time", c["arm"]);
        let selected = &c["candidates"][c["selected"].as_u64().expect("selected") as usize]["pose"];
        let shoulder = if c["arm"] == "left" { "l_shoulder" } else { "r_shoulder" };
        assert_eq!(
            key["pose"][shoulder], selected[shoulder],
            "the keyframe carries the {} arm's via posture",
            c["arm"]
        );
    }
}
