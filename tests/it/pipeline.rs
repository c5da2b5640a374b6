//! Pipeline tests on the example scenes and on random scenes: what the
//! planner promises (docs/contract.md §3), checked from the outside.

use crate::support::{example, example_value, plan_json};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::query;
use parry3d_f64::shape::{Ball, Capsule, Cuboid, Cylinder, Shape};
use proptest::prelude::*;
use serde_json::Value;
use std::time::Instant;
use viapoint::api::{Engine, PlanRequest};
use viapoint::core::kinematics::forward;
use viapoint::core::plan::{plan, VERIFY_CLEARANCE_FRACTION};
use viapoint::core::skeleton::{builtin, LimbId, Skeleton};
use viapoint::core::spline::Spline;

#[test]
fn paper_scenes_end_collision_free_with_the_right_task() {
    let cases = [
        ("cy_right", "right", "hand"),
        ("cy_left", "left", "hand"),
        ("cx_right", "right", "hand"),
        ("cx_left", "left", "hand"),
        ("cz_right", "right", "elbow"),
        ("cz_left", "left", "elbow"),
    ];
    for (name, arm, task) in cases {
        let p = plan_json(&example(name));
        assert_eq!(p["status"], "collision_free", "{name}: {}", p["unresolved"]);
        let inserted = p["keyframes"].as_array().unwrap().iter().filter(|k| k["inserted"] == true).count();
        assert!(inserted >= 1, "{name}: no keyframe inserted");
        let first = &p["corrections"][0];
        assert_eq!(first["arm"], arm, "{name}");
        assert_eq!(first["task"], task, "{name}: {first:?}");
        // The chosen candidate is valid and its divergence is the reported one.
        let sel = &first["candidates"][first["selected"].as_u64().unwrap() as usize];
        assert_eq!(sel["status"], "valid");
        assert_eq!(sel["divergence_deg"], first["divergence_deg"]);
    }
}

#[test]
fn left_and_right_scenes_mirror_each_other() {
    // The left arm's axes mirror the right's, so mirrored scenes give
    // identical angles.
    for (r, l) in [("cy_right", "cy_left"), ("cz_right", "cz_left")] {
        let (pr, pl) = (plan_json(&example(r)), plan_json(&example(l)));
        let kr = &pr["keyframes"][1]["pose"]["r_shoulder"];
        let kl = &pl["keyframes"][1]["pose"]["l_shoulder"];
        for k in 0..3 {
            let (a, b) = (kr[k].as_f64().unwrap(), kl[k].as_f64().unwrap());
            assert!((a - b).abs() < 1e-6, "{r} vs {l}: {kr} {kl}");
        }
    }
}

#[test]
fn every_cylinder_scene_is_solved_by_the_most_stable_valid_candidate() {
    for name in ["cy_right", "cx_right", "cz_right"] {
        let p = plan_json(&example(name));
        for c in p["corrections"].as_array().unwrap() {
            let cands = c["candidates"].as_array().unwrap();
            let sel = &cands[c["selected"].as_u64().unwrap() as usize];
            let best = cands
                .iter()
                .filter(|x| x["status"] == "valid")
                .map(|x| x["divergence_deg"].as_f64().unwrap())
                .fold(f64::INFINITY, f64::min);
            // The selection is the most stable valid candidate: every more
            // stable posture was passed over because its path collides,
            // and says so.
            assert_eq!(sel["status"], "valid", "{sel}");
            assert!((sel["divergence_deg"].as_f64().unwrap() - best).abs() < 1e-12, "{name}: {sel} vs {best}");
            for x in cands {
                match x["status"].as_str().unwrap() {
                    "valid" => assert!(x["divergence_deg"].as_f64().is_some() && x["eigenvalues"].is_array()),
                    "path_collides" => {
                        assert!(x["divergence_deg"].as_f64().is_some(), "{x}");
                        assert!(x["reason"].as_str().unwrap().starts_with("on the path: "), "{x}");
                    }
                    "collides" | "joint_limit" | "too_far" => assert!(x["reason"].is_string(), "{x}"),
                    other => panic!("unknown status {other}"),
                }
            }
        }
    }
}

#[test]
fn input_keyframes_come_back_bit_identical() {
    for name in ["cy_right", "cz_left", "two_obstacles", "unsolvable"] {
        let body = example(name);
        let input: Value = serde_json::from_str(&body).unwrap();
        let p = plan_json(&body);
        let out: Vec<&Value> = p["keyframes"].as_array().unwrap().iter().filter(|k| k["inserted"] == false).collect();
        let inp = input["keyframes"].as_array().unwrap();
        assert_eq!(out.len(), inp.len());
        for (o, i) in out.iter().zip(inp) {
            assert_eq!(o["time"].as_f64().unwrap().to_bits(), i["time"].as_f64().unwrap().to_bits());
            let keys = |v: &Value| v.as_object().unwrap().keys().cloned().collect::<Vec<_>>();
            assert_eq!(keys(&o["pose"]), keys(&i["pose"]), "{name}: the same joints as given");
            for (joint, angles) in i["pose"].as_object().unwrap() {
                for (a, b) in angles.as_array().unwrap().iter().zip(o["pose"][joint].as_array().unwrap()) {
                    assert_eq!(a.as_f64().unwrap().to_bits(), b.as_f64().unwrap().to_bits());
                }
            }
        }
    }
}

#[test]
fn two_runs_give_byte_identical_json() {
    for name in ["cy_right", "two_obstacles", "cz_right"] {
        let a = serde_json::to_string(&plan_json(&example(name))).unwrap();
        let b = serde_json::to_string(&plan_json(&example(name))).unwrap();
        assert_eq!(a, b, "{name}");
    }
}

#[test]
fn two_obstacles_are_cleared_with_one_keyframe_per_correction_the_lower_bar_first() {
    // The bars are met one after the other; the via point of the first
    // correction may clear the second too (it does: the paper's loop then
    // finds no second contact), but never more than one keyframe per
    // correction, and the answer is clear of both.
    let p = plan_json(&example("two_obstacles"));
    assert_eq!(p["status"], "collision_free");
    let corrections = p["corrections"].as_array().unwrap();
    assert!((1..=2).contains(&corrections.len()), "{} corrections", corrections.len());
    assert_eq!(corrections[0]["obstacle"], "Cx_low", "the earlier contact is corrected first");
    let inserted = p["keyframes"].as_array().unwrap().iter().filter(|k| k["inserted"] == true).count();
    assert_eq!(inserted, corrections.len(), "one keyframe per correction");
    assert!(p["unresolved"].as_array().is_none_or(|u| u.is_empty()), "{}", p["unresolved"]);
}

#[test]
fn the_unsolvable_scene_reports_keyframe_collides() {
    let p = plan_json(&example("unsolvable"));
    assert_eq!(p["status"], "unresolved");
    let u = &p["unresolved"][0];
    assert_eq!(u["reason"], "keyframe_collides");
    assert_eq!(u["obstacle"], "Ball");
    assert_eq!(u["interval"][1].as_f64().unwrap(), 1.0, "the contact runs into the final keyframe");
}

/// Plans `req` with `divergence_limit_deg: limit` and checks that the
/// search stopped at its first acceptable candidate (valid, at or under
/// the limit) and chose it; returns the answer, the number of candidates
/// and the chosen one's divergence.
fn plan_with_limit(req: &mut Value, limit: f64) -> (Value, u64, f64) {
    req["options"] = serde_json::json!({ "divergence_limit_deg": limit });
    let limited = plan_json(&req.to_string());
    assert_eq!(limited["status"], "collision_free");
    let c = &limited["corrections"][0];
    let cands = c["candidates"].as_array().unwrap();
    let sel = c["selected"].as_u64().unwrap() as usize;
    let count = c["candidates_evaluated"].as_u64().unwrap();
    assert_eq!(cands.len() as u64, count);
    assert_eq!(sel + 1, cands.len(), "generation stopped at the chosen one");
    assert_eq!(cands[sel]["status"], "valid");
    let theta = cands[sel]["divergence_deg"].as_f64().unwrap();
    assert!(theta <= limit, "the limit {limit}° is met: {theta}°");
    // Every earlier candidate was not acceptable: invalid, over the limit,
    // or its path collides.
    for x in &cands[..sel] {
        let ok = x["status"] == "valid" && x["divergence_deg"].as_f64().unwrap() <= limit;
        assert!(!ok, "an earlier acceptable candidate was passed over: {x}");
    }
    (limited, count, theta)
}

#[test]
fn divergence_limit_takes_the_first_acceptable_candidate() {
    // The paper offers the limit for "time and precision constraints":
    // generation stops at the first candidate at or under it whose path
    // clears, and the answer says how many were made.
    let mut req = example_value("cy_right");
    let free = plan_json(&req.to_string());
    let free_count = free["corrections"][0]["candidates_evaluated"].as_u64().unwrap();
    let (_, count, _) = plan_with_limit(&mut req, 20.0);
    assert!(count < free_count, "{count} evaluated with the limit, {free_count} without");
}

#[test]
fn a_divergence_limit_the_grid_misses_sends_the_search_on_until_it_is_met() {
    // On Cy the coarse grid's most stable posture is about 18° off; a 5°
    // limit must not end there (the full search reaches 0.09°): the
    // refinement and polish go on until the first acceptable candidate.
    let mut req = example_value("cy_right");
    let free = plan_json(&req.to_string());
    let free_count = free["corrections"][0]["candidates_evaluated"].as_u64().unwrap();
    let optimum = free["corrections"][0]["divergence_deg"].as_f64().unwrap();
    let limit = 5.0;
    assert!(optimum < limit, "the limit is reachable: {optimum}");
    let (_, count, _) = plan_with_limit(&mut req, limit);
    assert!(count < free_count, "{count} candidates with the limit, {free_count} without");
    // A loose limit stops in the grid, at a posture this limit refuses.
    let (_, loose_count, loose_theta) = plan_with_limit(&mut req, 20.0);
    assert!(loose_theta > limit, "the grid's first acceptable posture at 20° is {loose_theta}°");
    assert!(loose_count < count);
    // A limit just above the optimum ends on the way to it: postures under
    // it whose path fails are passed over (and say so, checked in
    // `plan_with_limit`), and the search walks on as it does without a limit
    // until the first that clears, no later than the optimum itself.
    let (_, tight_count, theta) = plan_with_limit(&mut req, 2.0);
    assert!(theta >= optimum && theta <= 2.0, "{theta}° between the optimum {optimum}° and the limit");
    assert!(tight_count >= count && tight_count <= free_count, "{tight_count} of {free_count}, after {count}");
}

#[test]
fn an_expired_deadline_answers_unresolved_with_reason_deadline() {
    let engine = Engine::default();
    let req: PlanRequest = serde_json::from_str(&example("cy_right")).unwrap();
    let mut scene = engine.scene(req, Instant::now()).unwrap();
    scene.options.deadline = Some(Instant::now());
    let p = plan(&scene);
    assert_eq!(p.verdict, viapoint::core::plan::Verdict::Unresolved);
    assert!(p.unresolved.iter().all(|u| u.reason == viapoint::core::plan::Reason::Deadline), "{:?}", p.unresolved);
    assert!(!p.unresolved.is_empty());
}

#[test]
fn caution_zero_prefers_short_paths() {
    let mut req = example_value("cz_right");
    req["options"] = serde_json::json!({ "caution": 0.0 });
    let p = plan_json(&req.to_string());
    assert_eq!(p["status"], "collision_free", "{}", p["unresolved"]);
}

#[test]
fn self_collision_is_checked_only_when_asked() {
    // The forearm swings into the belly: the final keyframe collides with the body.
    let body = r#"{"keyframes":[{"time":0,"pose":{"r_shoulder":[0,10,-60],"r_elbow":[90,0]}},
                               {"time":1,"pose":{"r_shoulder":[0,10,70],"r_elbow":[90,0]}}]}"#;
    let p = plan_json(body);
    assert_eq!(p["status"], "unresolved");
    assert!(p["unresolved"]
        .as_array()
        .unwrap()
        .iter()
        .any(|u| u["obstacle"] == "abdomen" && u["reason"] == "keyframe_collides"));
    let mut v: Value = serde_json::from_str(body).unwrap();
    v["options"] = serde_json::json!({ "self_collision": false });
    let p = plan_json(&v.to_string());
    assert_eq!(p["status"], "collision_free");
}

#[test]
fn collisions_between_samples_are_found_and_corrected_at_their_centre() {
    // With frames = 2 only the two keyframes are sampled, and both are
    // clear: the forearm's pass through the pole lies wholly between them.
    let mut req = example_value("cy_right");
    req["options"] = serde_json::json!({ "frames": 2 });
    let p = plan_json(&req.to_string());
    assert_eq!(p["status"], "collision_free", "{}", p["unresolved"]);
    let c = &p["corrections"][0];
    assert_eq!(c["obstacle"], "Cy");
    let (a, b) = (c["interval"][0].as_f64().unwrap(), c["interval"][1].as_f64().unwrap());
    // The scan walks on from the first instant in steps of 1/32 of the
    // sample interval: an extent of more than one step shows it did.
    assert!(b - a > 1.0 / 32.0, "the contact's extent is found, not just its first instant: {a}..{b}");
    assert!((c["time"].as_f64().unwrap() - 0.5 * (a + b)).abs() < 1e-12);
}

#[test]
fn limit_overshoot_between_keyframes_is_warned() {
    // Elbow 0 → 150 (its limit) → 150: the spline overshoots 150 in between.
    let body = r#"{"keyframes":[{"time":0,"pose":{"r_elbow":[0,0]}},{"time":0.5,"pose":{"r_elbow":[150,0]}},{"time":1,"pose":{"r_elbow":[150,0]}}],
                   "options":{"self_collision":false}}"#;
    let p = plan_json(body);
    let w = &p["warnings"][0];
    assert_eq!(w["kind"], "limit_overshoot");
    assert_eq!(w["joint"], "r_elbow");
    assert_eq!(w["dof"], "flexion");
    assert!(w["angle"].as_f64().unwrap() > 150.0);
}

// ---------------------------------------------------------------------------
// Random scenes
// ---------------------------------------------------------------------------

/// An independent dense re-check of a plan: the answer's keyframes are
/// re-interpolated and every arm limb, as a parry `Capsule` shape (not the
/// planner's segment-based queries), is measured against every obstacle
/// (and, with `self_collision`, every non-adjacent body limb) at ten times
/// the planner's sampling density.
pub(crate) fn dense_min_distance(
    sk: &Skeleton,
    plan: &Value,
    obstacles: &[(Box<dyn Shape>, Isometry3<f64>)],
    frames: usize,
    self_collision: bool,
) -> f64 {
    let keys = plan["keyframes"].as_array().unwrap();
    let times: Vec<f64> = keys.iter().map(|k| k["time"].as_f64().unwrap()).collect();
    let poses: Vec<Vec<f64>> = keys
        .iter()
        .map(|k| {
            let mut q = vec![0.0; sk.dof_count];
            for (name, angles) in k["pose"].as_object().unwrap() {
                let j = &sk.joints[sk.joint_index(name).unwrap()];
                for (i, a) in angles.as_array().unwrap().iter().enumerate() {
                    q[j.dof(i)] = a.as_f64().unwrap();
                }
            }
            q
        })
        .collect();
    let refs: Vec<&[f64]> = poses.iter().map(|p| p.as_slice()).collect();
    let spline = Spline::interpolate(&times, &refs);
    let (t0, t1) = spline.span();
    let n = frames * 10;
    let mut min = f64::INFINITY;
    for i in 0..=n {
        let f = forward(sk, &spline.eval(t0 + (t1 - t0) * i as f64 / n as f64));
        let capsule = |l: LimbId| {
            let limb = &sk.limbs[l];
            Capsule::new(f.point(limb.joint, &limb.start), f.point(limb.joint, &limb.end), limb.radius)
        };
        if self_collision {
            for &(a, b) in &sk.self_pairs {
                let d =
                    query::distance(&Isometry3::identity(), &capsule(a), &Isometry3::identity(), &capsule(b)).unwrap();
                min = min.min(d);
            }
        }
        for arm in &sk.arms {
            for &l in &arm.limbs {
                let limb = &sk.limbs[l];
                let (a, b) = (f.point(limb.joint, &limb.start), f.point(limb.joint, &limb.end));
                let cap = Capsule::new(a, b, limb.radius);
                for (shape, iso) in obstacles {
                    let d = query::distance(&Isometry3::identity(), &cap, iso, shape.as_ref()).unwrap();
                    min = min.min(d);
                }
            }
        }
    }
    min
}

#[derive(Debug, Clone)]
enum RandomShape {
    Sphere(f64),
    Box(f64, f64, f64),
    Cylinder(f64, f64),
}

fn shape_strategy() -> impl Strategy<Value = RandomShape> {
    prop_oneof![
        (0.02..0.12f64).prop_map(RandomShape::Sphere),
        (0.02..0.15f64, 0.02..0.15f64, 0.02..0.15f64).prop_map(|(a, b, c)| RandomShape::Box(a, b, c)),
        (0.02..0.08f64, 0.05..0.4f64).prop_map(|(r, h)| RandomShape::Cylinder(r, h)),
    ]
}

fn arm_pose() -> impl Strategy<Value = (f64, f64, f64, f64)> {
    // Shoulder flexion, abduction, rotation and elbow flexion within limits.
    (-40.0..150.0f64, -20.0..120.0f64, -80.0..60.0f64, 0.0..140.0f64)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, .. ProptestConfig::default() })]

    /// Random right-arm motions among random obstacles in front of the
    /// figure never panic, and every `collision_free` answer is clear on a
    /// ten-times denser grid, by an independent distance computation —
    /// against the obstacles and, when self-collision is on, the body.
    #[test]
    fn random_scenes_never_panic_and_collision_free_is_really_clear(
        k0 in arm_pose(),
        k1 in arm_pose(),
        mid in proptest::option::of(arm_pose()),
        shapes in proptest::collection::vec((shape_strategy(), -0.6..0.2f64, 0.8..1.7f64, 0.1..0.8f64, 0.0..3.1f64), 1..4),
        self_collision in any::<bool>(),
    ) {
        let pose = |p: (f64, f64, f64, f64)| serde_json::json!({"r_shoulder": [p.0, p.1, p.2], "r_elbow": [p.3, 0]});
        let mut keyframes = vec![serde_json::json!({"time": 0.0, "pose": pose(k0)})];
        if let Some(m) = mid {
            keyframes.push(serde_json::json!({"time": 0.5, "pose": pose(m)}));
        }
        keyframes.push(serde_json::json!({"time": 1.0, "pose": pose(k1)}));
        let mut obstacles = Vec::new();
        let mut shapes_for_check: Vec<(Box<dyn Shape>, Isometry3<f64>)> = Vec::new();
        for (i, (shape, x, y, z, angle)) in shapes.iter().enumerate() {
            let h = angle / 2.0;
            let rot = [h.sin() * 0.6, 0.0, h.sin() * 0.8, h.cos()];
            let (json, parry): (Value, Box<dyn Shape>) = match shape {
                RandomShape::Sphere(r) => (serde_json::json!({"type": "sphere", "radius": r}), Box::new(Ball::new(*r))),
                RandomShape::Box(a, b, c) => (serde_json::json!({"type": "box", "half_extents": [a, b, c]}), Box::new(Cuboid::new(Vector3::new(*a, *b, *c)))),
                RandomShape::Cylinder(r, hh) => (serde_json::json!({"type": "cylinder", "radius": r, "half_height": hh}), Box::new(Cylinder::new(*hh, *r))),
            };
            obstacles.push(serde_json::json!({"id": format!("o{i}"), "shape": json, "position": [x, y, z], "rotation": rot}));
            let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(rot[3], rot[0], rot[1], rot[2]));
            shapes_for_check.push((parry, Isometry3::from_parts(Translation3::new(*x, *y, *z), q)));
        }
        let body = serde_json::json!({
            "keyframes": keyframes, "obstacles": obstacles,
            "options": {"self_collision": self_collision, "max_keyframes_inserted": 4, "include_candidates": false}
        });
        let p = plan_json(&body.to_string());
        let sk = builtin("adult-50th").unwrap();
        if p["status"] == "collision_free" {
            let min = dense_min_distance(&sk, &p, &shapes_for_check, 20, self_collision);
            // Samples keep the full clearance; between them the certificate
            // guarantees the verification fraction of it.
            prop_assert!(min >= VERIFY_CLEARANCE_FRACTION * 0.005 - 1e-9, "min distance {min} in {body}");
        } else {
            prop_assert!(!p["unresolved"].as_array().unwrap().is_empty());
        }
        // Input keyframes always survive.
        let out: Vec<&Value> = p["keyframes"].as_array().unwrap().iter().filter(|k| k["inserted"] == false).collect();
        prop_assert_eq!(out.len(), body["keyframes"].as_array().unwrap().len());
    }

    /// Arbitrary JSON-ish garbage never panics the request layer.
    #[test]
    fn arbitrary_bodies_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..200)) {
        let _ = Engine::default().plan_bytes(&bytes);
        let _ = Engine::default().mobility_bytes(&bytes);
    }
}

/// With `output_rate_hz`, every via posture sits on a frame of the bake, so
/// playback at that rate passes through it exactly: on every example at 24,
/// 30, 60 and 90 Hz each inserted keyframe's time × rate is a whole number
/// (the examples start at 0), moved from its contact's centre by half a
/// frame at most, one of the answer's frames carries it with the keyframe's
/// own pose, and the status is the one planned without a rate.
#[test]
fn via_postures_land_on_the_frames_of_the_output_rate() {
    for name in crate::support::example_names() {
        let base = example_value(&name);
        let status = plan_json(&base.to_string())["status"].clone();
        for rate in [24.0, 30.0, 60.0, 90.0] {
            let mut req = base.clone();
            req["options"]["output_rate_hz"] = rate.into();
            let p = plan_json(&req.to_string());
            assert_eq!(p["status"], status, "{name} at {rate} Hz");
            let frames = p["frames"].as_array().expect("frames");
            for k in p["keyframes"].as_array().unwrap().iter().filter(|k| k["inserted"] == true) {
                let t = k["time"].as_f64().unwrap();
                let n = t * rate;
                assert!((n - n.round()).abs() < 1e-9, "{name} at {rate} Hz: a via posture at {t} s, frame {n}");
                let c = &p["corrections"][k["correction"].as_u64().unwrap() as usize];
                let centre = 0.5 * (c["interval"][0].as_f64().unwrap() + c["interval"][1].as_f64().unwrap());
                assert_eq!(c["time"], k["time"], "{name} at {rate} Hz");
                assert!((t - centre).abs() <= 0.5 / rate + 1e-12, "{name} at {rate} Hz: moved {} s", t - centre);
                let frame = frames
                    .iter()
                    .find(|f| f["time"] == k["time"])
                    .unwrap_or_else(|| panic!("{name} at {rate} Hz: no frame at the via posture's {t} s"));
                for (joint, angles) in k["pose"].as_object().unwrap() {
                    for (a, b) in angles.as_array().unwrap().iter().zip(frame["pose"][joint].as_array().unwrap()) {
                        let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
                        assert!(
                            (a - b).abs() < 1e-9,
                            "{name} at {rate} Hz: {joint} {a} in the keyframe, {b} in the frame"
                        );
                    }
                }
            }
        }
    }
}
