//! Keyframes from BVH clips: a clip in Mixamo's names and T-pose gives the
//! angles worked out by hand (tests/data/mixamo_reach.bvh: the arms lowered
//! from the T-pose, the right elbow bent forward, the chest bent, the hips
//! turned), and so does the same motion in the CMU conversions' hierarchy
//! (clavicles, two spine bones, `Zrotation Yrotation Xrotation`); viapoint's
//! own BVH export imports back to the JSON answer's
//! angles; the CLI prints keyframes a plan request accepts.

use crate::support;

use serde_json::Value;
use std::collections::BTreeMap;
use std::process::Command;
use viapoint::api::export::ExportFormat;
use viapoint::api::import::{builtin_map, import, parse::parse_bvh, BoneMap};
use viapoint::api::Engine;
use viapoint::core::skeleton::builtin;

fn clip_text() -> String {
    std::fs::read_to_string(format!("{}/tests/data/mixamo_reach.bvh", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

fn angles(kf: &Value, joint: &str) -> Vec<f64> {
    kf["pose"][joint].as_array().map_or(vec![], |a| a.iter().map(|x| x.as_f64().unwrap()).collect())
}

fn close(got: &[f64], want: &[f64], what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: {got:?}");
    for (g, w) in got.iter().zip(want) {
        assert!((g - w).abs() < 1e-6, "{what}: {got:?}, expected {want:?}");
    }
}

/// The reach clips' keyframes against the angles worked by hand: per
/// keyframe its time, the thorax's, right and left shoulders' angles and
/// the right elbow's flexion (every other joint at 0).
fn check_reach(keys: &Value, expected: &[(f64, [[f64; 3]; 3], f64)]) {
    for (k, (t, [thorax, r_shoulder, l_shoulder], r_flex)) in expected.iter().enumerate() {
        let kf = &keys[k];
        assert_eq!(kf["time"], *t);
        close(&angles(kf, "thorax"), thorax, &format!("thorax at {t}"));
        close(&angles(kf, "r_shoulder"), r_shoulder, &format!("r_shoulder at {t}"));
        close(&angles(kf, "l_shoulder"), l_shoulder, &format!("l_shoulder at {t}"));
        close(&angles(kf, "r_elbow"), &[*r_flex, 0.0], &format!("r_elbow at {t}"));
        close(&angles(kf, "l_elbow"), &[0.0, 0.0], &format!("l_elbow at {t}"));
        close(&angles(kf, "r_knee"), &[0.0], &format!("r_knee at {t}"));
    }
}

#[test]
fn a_mixamo_clip_in_t_pose_gives_the_hand_worked_angles() {
    let sk = builtin("adult-50th").unwrap();
    let clip = parse_bvh(&clip_text()).unwrap();
    let out = import(&sk, &clip, &builtin_map("mixamo").unwrap(), &[0.0, 0.25, 0.5]).unwrap();
    assert!(out.clamped.is_empty(), "{:?}", out.clamped);
    let keys = serde_json::to_value(&out.keyframes).unwrap();
    // Frame 0 is the clip's rest: the T-pose, both shoulders abducted 90°.
    let expected = [
        (0.0, [[0.0, 0.0, 0.0], [0.0, 90.0, 0.0], [0.0, 90.0, 0.0]], 0.0),
        // Half-way (every bone's rotation slerped): half of each turn.
        (0.25, [[10.0, 0.0, 0.0], [0.0, 45.0, 0.0], [0.0, 45.0, 0.0]], 45.0),
        // Frame 1: arms lowered to the sides (Z ±90° from the T-pose), the
        // right forearm turned 90° about the vertical (forward), the chest
        // bent 20° forward; the hips' own 45° turn is dropped.
        (0.5, [[20.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], 90.0),
    ];
    check_reach(&keys, &expected);
}

#[test]
fn viapoint_s_own_bvh_imports_back_to_the_answer() {
    let sk = builtin("adult-50th").unwrap();
    let mut request = support::example_value("cy_right");
    request["options"] = serde_json::json!({ "frames": 31, "include_frames": true });
    let body = serde_json::to_vec(&request).unwrap();
    let (bvh, plan) = Engine::default().export_bytes(&body, ExportFormat::Bvh, Some(30.0), "rate_hz").unwrap();
    let clip = parse_bvh(std::str::from_utf8(&bvh).unwrap()).unwrap();
    // The identity map: every joint with DOFs to the bone of its name; the
    // export's rest is the figure's own, so no rest pose offset.
    let map = BoneMap {
        root: "pelvis".into(),
        bones: sk.joints.iter().filter(|j| !j.dofs.is_empty()).map(|j| (j.name.clone(), j.name.clone())).collect(),
        rest_pose: BTreeMap::new(),
        source_rotation: None,
    };
    let frames = [0usize, 9, 14, 30];
    let times: Vec<f64> = frames.iter().map(|&f| f as f64 / 30.0).collect();
    let out = import(&sk, &clip, &map, &times).unwrap();
    assert!(out.clamped.is_empty(), "{:?}", out.clamped);
    let plan = serde_json::to_value(plan).unwrap();
    let keys = serde_json::to_value(&out.keyframes).unwrap();
    for (k, &f) in frames.iter().enumerate() {
        let want = &plan["frames"][f]["pose"];
        for (joint, a) in want.as_object().unwrap() {
            let a: Vec<f64> = a.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
            close(&angles(&keys[k], joint), &a, &format!("{joint} at frame {f}"));
        }
    }
}

#[test]
fn bad_maps_and_times_name_their_field() {
    let sk = builtin("adult-50th").unwrap();
    let clip = parse_bvh(&clip_text()).unwrap();
    let mut map = builtin_map("cmu").unwrap();
    // CMU files name the chest Spine1 like Mixamo's Spine1, so that exists;
    // a misspelt bone and joint do not.
    map.bones.insert("r_elbow".into(), "RightForArm".into());
    map.bones.insert("r_sholder".into(), "RightArm".into());
    let p = import(&sk, &clip, &map, &[0.0]).unwrap_err();
    let paths: Vec<(&str, &str)> = p.errors.iter().map(|e| (e.path.as_str(), e.reason.as_str())).collect();
    assert!(
        paths.contains(&("map.bones.r_elbow", "the clip has no bone 'RightForArm'; did you mean 'RightForeArm'?")),
        "{paths:?}"
    );
    assert!(
        paths.iter().any(|(p, r)| *p == "map.bones.r_sholder" && r.contains("did you mean 'r_shoulder'")),
        "{paths:?}"
    );
    let map = builtin_map("mixamo").unwrap();
    let p = import(&sk, &clip, &map, &[0.0, 0.7]).unwrap_err();
    assert_eq!(p.errors[0].path, "times[1]");
    assert!(p.errors[0].reason.contains("outside the clip, which lasts 0.5 s"), "{p:?}");
    let p = import(&sk, &clip, &map, &[0.3, 0.2]).unwrap_err();
    assert!(p.errors[0].reason.contains("strictly increase"), "{p:?}");
}

#[test]
fn the_cli_prints_keyframes_a_plan_accepts() {
    let out = Command::new(env!("CARGO_BIN_EXE_viapoint"))
        .args(["import-bvh", "tests/data/mixamo_reach.bvh", "--map", "mixamo", "--times", "0,0.5"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let keys: Value = serde_json::from_slice(&out.stdout).unwrap();
    let mut request = support::example_value("cy_right");
    request["keyframes"] = keys["keyframes"].clone();
    let plan = Engine::default().plan_bytes(&serde_json::to_vec(&request).unwrap()).expect("a valid request");
    let plan = serde_json::to_value(plan).unwrap();
    // Input keyframes are echoed: the T-pose first, the lowered arms last.
    close(&angles(&plan["keyframes"][0], "r_shoulder"), &[0.0, 90.0, 0.0], "first keyframe");
    let last = plan["keyframes"].as_array().unwrap().last().unwrap();
    close(&angles(last, "r_elbow"), &[90.0, 0.0], "last keyframe");
    // An unknown map is an error with its field.
    let out = Command::new(env!("CARGO_BIN_EXE_viapoint"))
        .args(["import-bvh", "tests/data/mixamo_reach.bvh", "--map", "mixamoo", "--times", "0"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let p: Value = serde_json::from_slice(&out.stderr).unwrap();
    assert_eq!(p["errors"][0]["path"], "map");
}

/// The Mixamo clip's hierarchy with a motion of `frames` rows, 0.25 s
/// apart: every bone at its T-pose rest but the hips, which walk a curve
/// (centimetres), rise, bend and turn.
fn walking_clip(frames: usize) -> (String, Vec<[f64; 6]>) {
    let text = clip_text();
    let (hierarchy, motion) = text.split_once("MOTION").unwrap();
    let rest: Vec<&str> = motion.lines().nth(3).unwrap().split_whitespace().skip(6).collect();
    let hips: Vec<[f64; 6]> = (0..frames)
        .map(|k| {
            let k = k as f64;
            [30.0 * k.sin(), 95.0 + 2.0 * k, 20.0 * k, 5.0 * k, 3.0, 30.0 * k]
        })
        .collect();
    let mut out = format!("{hierarchy}MOTION\nFrames: {frames}\nFrame Time: 0.25\n");
    for h in &hips {
        let row: Vec<String> = h.iter().map(|x| x.to_string()).chain(rest.iter().map(|s| s.to_string())).collect();
        out.push_str(&row.join(" "));
        out.push('\n');
    }
    (out, hips)
}

#[test]
fn the_root_follows_the_hips_and_a_bvh_export_gives_their_path_back() {
    use viapoint::api::import::import_with;
    let sk = builtin("adult-50th").unwrap();
    let (text, hips) = walking_clip(5);
    let clip = parse_bvh(&text).unwrap();
    let times = [0.0, 0.25, 0.5, 0.75, 1.0];
    // Mixamo clips are in centimetres.
    let out = import_with(&sk, &clip, &builtin_map("mixamo").unwrap(), &times, Some(0.01)).unwrap();
    // Without the root the angles are the same: the hips' motion was
    // dropped before, and the joints are fitted relative to the hips.
    let without = import(&sk, &clip, &builtin_map("mixamo").unwrap(), &times).unwrap();
    let keyframes = serde_json::to_value(&out.keyframes).unwrap();
    for (k, w) in serde_json::to_value(&without.keyframes).unwrap().as_array().unwrap().iter().enumerate() {
        assert_eq!(keyframes[k]["pose"], w["pose"], "keyframe {k}");
        assert!(w.get("root").is_none());
    }
    // The imported keyframes planned and written as BVH at the clip's own
    // rate: the root channels are the hips' path, in metres.
    let request = serde_json::json!({ "keyframes": keyframes, "options": { "include_candidates": false } });
    let body = serde_json::to_vec(&request).unwrap();
    let (bvh, _) = Engine::default().export_bytes(&body, ExportFormat::Bvh, Some(4.0), "rate_hz").unwrap();
    let back = parse_bvh(std::str::from_utf8(&bvh).unwrap()).unwrap();
    assert_eq!(back.joints[0].name, "pelvis");
    assert_eq!(back.frames.len(), hips.len());
    for (f, h) in hips.iter().enumerate() {
        let p = back.local_translation(0, f);
        for c in 0..3 {
            assert!((p[c] - 0.01 * h[c]).abs() < 1e-9, "frame {f} position {c}: {} vs {}", p[c], 0.01 * h[c]);
        }
        let want = clip.local_rotation(0, f);
        let got = back.local_rotation(0, f);
        assert!(got.angle_to(&want) < 1e-9, "frame {f}: the hips turned {}", got.angle_to(&want));
    }
}

#[test]
fn the_cli_writes_roots_with_root_and_refuses_a_scale_without() {
    let dir = std::env::temp_dir().join(format!("viapoint-import-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("walk.bvh");
    std::fs::write(&path, walking_clip(3).0).unwrap();
    let run = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_viapoint"))
            .args(["import-bvh", path.to_str().unwrap(), "--map", "mixamo", "--times", "0,0.5"])
            .args(extra)
            .output()
            .unwrap()
    };
    let out = run(&["--root", "--scale", "0.01"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let keys: Value = serde_json::from_slice(&out.stdout).unwrap();
    // At 0 s the hips stand 95 cm above the origin, bent 3° forward about
    // +X: the figure's frame turns with them about the pelvis, so its floor
    // point swings back from under it by 0.95 m·sin 3°.
    let root = &keys["keyframes"][0]["root"];
    let a = 3f64.to_radians();
    let want = [0.0, 0.95 * (1.0 - a.cos()), -0.95 * a.sin()];
    let turn = [(a / 2.0).sin(), 0.0, 0.0, (a / 2.0).cos()];
    for c in 0..3 {
        assert!((root["position"][c].as_f64().unwrap() - want[c]).abs() < 1e-12, "{root}");
    }
    for c in 0..4 {
        assert!((root["rotation"][c].as_f64().unwrap() - turn[c]).abs() < 1e-12, "{root}");
    }
    let lib = viapoint::api::import::import_with(
        &builtin("adult-50th").unwrap(),
        &parse_bvh(&walking_clip(3).0).unwrap(),
        &builtin_map("mixamo").unwrap(),
        &[0.0, 0.5],
        Some(0.01),
    )
    .unwrap();
    assert_eq!(keys["keyframes"], serde_json::to_value(&lib.keyframes).unwrap());
    let out = run(&["--scale", "0.01"]);
    assert_eq!(out.status.code(), Some(2));
    let p: Value = serde_json::from_slice(&out.stderr).unwrap();
    assert_eq!(p["errors"][0]["path"], "--scale");
    let out = run(&["--root", "--scale", "0"]);
    assert_eq!(out.status.code(), Some(2));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A clip in the hierarchy, names and channel order of the CMU motion
/// capture database's BVH conversions: hip joints, a lower back and two
/// spine bones, clavicles (`LeftShoulder`) between the chest and the arms,
/// finger and thumb bones, and every rotation as `Zrotation Yrotation
/// Xrotation`. `motion` gives each joint's three angles (Z, Y, X) for the
/// second frame, by name; the first frame is the rest (the T-pose).
fn cmu_clip(motion: &[(&str, [f64; 3])]) -> String {
    // (name, parent, offset); the root first, parents before children.
    let bones: [(&str, &str, [f64; 3]); 31] = [
        ("Hips", "", [0.0, 0.0, 0.0]),
        ("LHipJoint", "Hips", [0.0, 0.0, 0.0]),
        ("LeftUpLeg", "LHipJoint", [1.65, -1.8, 0.84]),
        ("LeftLeg", "LeftUpLeg", [2.6, -7.1, 0.0]),
        ("LeftFoot", "LeftLeg", [2.6, -7.2, 0.0]),
        ("LeftToeBase", "LeftFoot", [0.16, -0.43, 2.1]),
        ("RHipJoint", "Hips", [0.0, 0.0, 0.0]),
        ("RightUpLeg", "RHipJoint", [-1.6, -1.8, 0.84]),
        ("RightLeg", "RightUpLeg", [-2.5, -6.9, 0.0]),
        ("RightFoot", "RightLeg", [-2.6, -7.1, 0.0]),
        ("RightToeBase", "RightFoot", [-0.15, -0.42, 2.2]),
        ("LowerBack", "Hips", [0.0, 0.0, 0.0]),
        ("Spine", "LowerBack", [0.03, 2.06, -0.01]),
        ("Spine1", "Spine", [0.01, 2.07, 0.0]),
        ("Neck", "Spine1", [0.0, 0.0, 0.0]),
        ("Neck1", "Neck", [-0.02, 1.65, 0.03]),
        ("Head", "Neck1", [-0.02, 1.68, -0.03]),
        ("LeftShoulder", "Spine1", [0.0, 0.0, 0.0]),
        ("LeftArm", "LeftShoulder", [3.5, 0.0, 0.0]),
        ("LeftForeArm", "LeftArm", [5.0, 0.0, 0.0]),
        ("LeftHand", "LeftForeArm", [3.4, 0.0, 0.0]),
        ("LeftFingerBase", "LeftHand", [0.0, 0.0, 0.0]),
        ("LeftHandIndex1", "LeftFingerBase", [0.7, 0.0, 0.0]),
        ("LThumb", "LeftHand", [0.0, 0.0, 0.0]),
        ("RightShoulder", "Spine1", [0.0, 0.0, 0.0]),
        ("RightArm", "RightShoulder", [-3.5, 0.0, 0.0]),
        ("RightForeArm", "RightArm", [-5.0, 0.0, 0.0]),
        ("RightHand", "RightForeArm", [-3.4, 0.0, 0.0]),
        ("RightFingerBase", "RightHand", [0.0, 0.0, 0.0]),
        ("RightHandIndex1", "RightFingerBase", [-0.7, 0.0, 0.0]),
        ("RThumb", "RightHand", [0.0, 0.0, 0.0]),
    ];
    fn write(bones: &[(&str, &str, [f64; 3])], i: usize, depth: usize, out: &mut String, order: &mut Vec<usize>) {
        let (name, parent, o) = bones[i];
        let pad = "\t".repeat(depth);
        let kind = if parent.is_empty() { "ROOT" } else { "JOINT" };
        let channels = if parent.is_empty() {
            "CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation"
        } else {
            "CHANNELS 3 Zrotation Yrotation Xrotation"
        };
        out.push_str(&format!(
            "{pad}{kind} {name}\n{pad}{{\n{pad}\tOFFSET {} {} {}\n{pad}\t{channels}\n",
            o[0], o[1], o[2]
        ));
        order.push(i);
        let children: Vec<usize> = (0..bones.len()).filter(|&c| bones[c].1 == name).collect();
        if children.is_empty() {
            out.push_str(&format!("{pad}\tEnd Site\n{pad}\t{{\n{pad}\t\tOFFSET 0 0.5 0\n{pad}\t}}\n"));
        }
        for c in children {
            write(bones, c, depth + 1, out, order);
        }
        out.push_str(&format!("{pad}}}\n"));
    }
    let mut text = String::from("HIERARCHY\n");
    let mut order = Vec::new();
    write(&bones, 0, 0, &mut text, &mut order);
    text.push_str("MOTION\nFrames: 2\nFrame Time: 0.5\n");
    for frame in 0..2 {
        let mut line = vec![0.0, 17.0, 0.0];
        for &i in &order {
            let angles = motion.iter().find(|(n, _)| *n == bones[i].0).map_or([0.0; 3], |m| m.1);
            line.extend(if frame == 0 { [0.0; 3] } else { angles });
        }
        text.push_str(&line.iter().map(|x| x.to_string()).collect::<Vec<_>>().join(" "));
        text.push('\n');
    }
    text
}

#[test]
fn a_clip_in_cmu_s_hierarchy_gives_the_hand_worked_angles() {
    // The second frame as the Mixamo clip's, in CMU's bones: the chest
    // (Spine1) bent 20° forward, the right arm lowered by its clavicle
    // (10°) and the arm itself (80°) together, the left arm by the arm
    // alone, the right forearm turned 90° about the vertical, the hips
    // turned 45° (dropped without `root`).
    let text = cmu_clip(&[
        ("Hips", [0.0, 45.0, 0.0]),
        ("Spine1", [0.0, 0.0, 20.0]),
        ("RightShoulder", [10.0, 0.0, 0.0]),
        ("RightArm", [80.0, 0.0, 0.0]),
        ("RightForeArm", [0.0, 90.0, 0.0]),
        ("LeftArm", [-90.0, 0.0, 0.0]),
    ]);
    let sk = builtin("adult-50th").unwrap();
    let clip = parse_bvh(&text).unwrap();
    let out = import(&sk, &clip, &builtin_map("cmu").unwrap(), &[0.0, 0.5]).unwrap();
    assert!(out.clamped.is_empty(), "{:?}", out.clamped);
    let keys = serde_json::to_value(&out.keyframes).unwrap();
    let expected = [
        (0.0, [[0.0, 0.0, 0.0], [0.0, 90.0, 0.0], [0.0, 90.0, 0.0]], 0.0),
        (0.5, [[20.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]], 90.0),
    ];
    check_reach(&keys, &expected);
}
