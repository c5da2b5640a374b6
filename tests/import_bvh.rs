//! Keyframes from BVH clips: a clip in Mixamo's names and T-pose gives the
//! angles worked out by hand (tests/data/mixamo_reach.bvh: the arms lowered
//! from the T-pose, the right elbow bent forward, the chest bent, the hips
//! turned); viapoint's own BVH export imports back to the JSON answer's
//! angles; the CLI prints keyframes a plan request accepts.

mod support;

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
