//! The paper's experiments (Nebel 2000, section 5.2) on the scenes of
//! `examples/`: cylinders of radius 4 cm along X, Y and Z, placed in
//! upper-arm lengths (0.365 m) from the shoulder — see docs/method.md,
//! "The paper's experiments". Each test states what the paper reports and
//! checks or pins what our faithful model chooses; where the two differ the
//! test pins ours and the docs say why. Nothing here tunes the criterion.

use crate::support::{example, plan_json};
use serde_json::Value;
use viapoint::core::kinematics::forward;
use viapoint::core::skeleton::builtin;

/// Upper-arm length of the built-in figure: the paper's unit of placement.
const UPPER_ARM: f64 = 0.365;

/// The one inserted keyframe of a plan, as a full pose vector.
fn via(plan: &Value) -> Vec<f64> {
    let sk = builtin("adult-50th").unwrap();
    let inserted: Vec<&Value> =
        plan["keyframes"].as_array().unwrap().iter().filter(|k| k["inserted"] == true).collect();
    assert_eq!(inserted.len(), 1, "exactly one via point: {}", plan["keyframes"]);
    let mut q = vec![0.0; sk.dof_count];
    for (name, angles) in inserted[0]["pose"].as_object().unwrap() {
        let j = &sk.joints[sk.joint_index(name).unwrap()];
        for (i, a) in angles.as_array().unwrap().iter().enumerate() {
            q[j.dof(i)] = a.as_f64().unwrap();
        }
    }
    q
}

/// World positions of an arm's shoulder, elbow and hand point at a pose.
fn arm_points(q: &[f64], side: &str) -> ([f64; 3], [f64; 3], [f64; 3]) {
    let sk = builtin("adult-50th").unwrap();
    let f = forward(&sk, q);
    let p = |n: &str| {
        let o = f.origin(sk.joint_index(&format!("{side}_{n}")).unwrap());
        [o.x, o.y, o.z]
    };
    let hand = &sk.limbs[sk.limb_index(&format!("{side}_hand")).unwrap()];
    let h = f.point(hand.joint, &hand.end);
    (p("shoulder"), p("elbow"), [h.x, h.y, h.z])
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn elbow_flexion(q: &[f64], side: &str) -> f64 {
    let sk = builtin("adult-50th").unwrap();
    q[sk.joints[sk.joint_index(&format!("{side}_elbow")).unwrap()].first_dof]
}

/// The upper arm's angle to the downward vertical in the sagittal (Y–Z)
/// plane, degrees, positive forwards (+Z).
fn sagittal_angle(shoulder: [f64; 3], elbow: [f64; 3]) -> f64 {
    let u = sub(elbow, shoulder);
    u[2].atan2(-u[1]).to_degrees()
}

#[test]
fn the_obstacles_sit_where_the_paper_places_them_in_upper_arm_lengths() {
    // Every cylinder of the paper's experiments has a 4 cm radius.
    for name in ["cx_right", "cy_right", "cz_right", "cx_left", "cy_left", "cz_left"] {
        let req: Value = serde_json::from_str(&example(name)).unwrap();
        let o = &req["obstacles"][0];
        assert_eq!(o["shape"]["type"], "cylinder", "{name}");
        assert_eq!(o["shape"]["radius"], 0.04, "{name}");
    }
    // Cy stands 1.1 upper arms ahead of the right shoulder, its centre 1.2 below it.
    let cy: Value = serde_json::from_str(&example("cy_right")).unwrap();
    let p: Vec<f64> = cy["obstacles"][0]["position"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    assert!((p[2] / UPPER_ARM - 1.1).abs() < 1e-3, "{p:?}");
    assert!(((1.425 - p[1]) / UPPER_ARM - 1.2).abs() < 1e-3, "{p:?}");
}

#[test]
fn cy_passes_with_one_via_point_and_the_hand_between_body_and_pole() {
    // The paper: two main behaviours, "passing the obstacle with the arm
    // extended (3 participants) as our model predicted and passing the
    // obstacle with the hand close to the navel". Our model, with the
    // built-in figure and these keyframes, finds the hand-near-the-body
    // posture the most stable (its least-mobility axis points at the pole
    // from there); the extended arm beyond the pole diverges more. Pinned,
    // and explained in docs/method.md.
    for side in ["right", "left"] {
        let name = if side == "right" { "cy_right" } else { "cy_left" };
        let p = plan_json(&example(name));
        assert_eq!(p["status"], "collision_free");
        let s = if side == "right" { "r" } else { "l" };
        let q = via(&p);
        let (sh, el, hand) = arm_points(&q, s);
        let flex = elbow_flexion(&q, s);
        let sag = sagittal_angle(sh, el);
        assert!((105.0..=135.0).contains(&flex), "{side}: elbow flexion {flex}");
        assert!((-35.0..=-15.0).contains(&sag), "{side}: upper arm {sag}° to the vertical (backwards)");
        // The hand passes between the body and the pole (pole axis at z 0.4015, radius 0.04).
        assert!(hand[2] < 0.4015 - 0.04, "{side}: hand at z {}", hand[2]);
        assert!(p["corrections"][0]["divergence_deg"].as_f64().unwrap() < 5.0);
    }
}

#[test]
fn cz_keeps_the_upper_arm_in_the_plane_of_obstacle_and_shoulder_with_one_via_point() {
    // The paper: the participants who behaved like the model "had a position
    // in the plane defined by the obstacle and their shoulder as expected by
    // the model". The task is the elbow's.
    for (name, s) in [("cz_right", "r"), ("cz_left", "l")] {
        let p = plan_json(&example(name));
        assert_eq!(p["status"], "collision_free", "{name}");
        assert_eq!(p["corrections"][0]["task"], "elbow", "{name}");
        let q = via(&p);
        let (sh, el, _) = arm_points(&q, s);
        let req: Value = serde_json::from_str(&example(name)).unwrap();
        let c: Vec<f64> =
            req["obstacles"][0]["position"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        // The cylinder lies along Z: the plane through the shoulder holding
        // the axis has the normal Z × (shoulder → axis).
        let to_axis = [c[0] - sh[0], c[1] - sh[1], 0.0];
        let normal = [-to_axis[1], to_axis[0], 0.0];
        let n = (normal[0] * normal[0] + normal[1] * normal[1]).sqrt();
        let u = sub(el, sh);
        let un = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
        let angle = ((u[0] * normal[0] + u[1] * normal[1]) / (n * un)).abs().asin().to_degrees();
        assert!(angle < 10.0, "{name}: upper arm {angle}° out of the plane of obstacle and shoulder");
    }
}

#[test]
fn cx_passes_with_one_via_point() {
    // The paper: most participants (6 of 10) avoided Cx "in the way
    // predicted by our model"; its figure 9 is not in the text, so only the
    // single via point and the near-zero divergence are checked.
    for name in ["cx_right", "cx_left"] {
        let p = plan_json(&example(name));
        assert_eq!(p["status"], "collision_free", "{name}");
        let _ = via(&p);
        assert!(p["corrections"][0]["divergence_deg"].as_f64().unwrap() < 2.0, "{name}");
    }
}
