//! `POST /v1/import/bvh` over a real socket: the keyframes are the CLI's
//! `import-bvh` output for the same clip, map and times (with and without
//! the root); clamped angles come back as `clamped_to_limits` warnings;
//! every mistake is a problem+json with the path of its field (the BVH's
//! with its line); the route is authenticated like `/v1/plan`.

use crate::support::{expect_problem, TestServer};
use serde_json::{json, Value};
use std::process::Command;

fn clip_text() -> String {
    std::fs::read_to_string(format!("{}/tests/data/mixamo_reach.bvh", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

/// What `viapoint import-bvh` prints for the test clip.
fn cli(args: &[&str]) -> Value {
    let out = Command::new(env!("CARGO_BIN_EXE_viapoint"))
        .args(["import-bvh", "tests/data/mixamo_reach.bvh"])
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).unwrap()
}

/// A clip of two bones in centimetres whose elbow bends backwards past
/// straight at 0.5 s (half as far at 0.25 s), and a map of its own.
fn small_clip() -> Value {
    let bvh = "HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0 0\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation \
               Yrotation\n\tJOINT RightArm\n\t{\n\t\tOFFSET -20 40 0\n\t\tCHANNELS 3 Zrotation Xrotation Yrotation\n\t\t\
               JOINT RightForeArm\n\t\t{\n\t\t\tOFFSET -28 0 0\n\t\t\tCHANNELS 3 Zrotation Xrotation Yrotation\n\t\t\t\
               End Site\n\t\t\t{\n\t\t\t\tOFFSET -25 0 0\n\t\t\t}\n\t\t}\n\t}\n}\nMOTION\nFrames: 2\nFrame Time: 0.5\n\
               0 95 0 0 0 0 0 0 0 0 0 0\n0 95 10 0 0 45 0 0 0 0 0 -30\n";
    json!({
        "bvh": bvh,
        "map": { "root": "Hips", "bones": { "r_shoulder": "RightArm", "r_elbow": "RightForeArm" },
                 "rest_pose": { "r_shoulder": [0, 90, 0] } },
        "times": [0, 0.25, 0.5]
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_route_answers_the_cli_s_keyframes() {
    let s = TestServer::start(&[]).await;
    let body = json!({ "bvh": clip_text(), "map": "mixamo", "times": [0, 0.25, 0.5] });
    let res = s.post_json("/v1/import/bvh", &body).await;
    assert_eq!(res.status(), 200);
    assert_eq!(res.headers()["content-type"], "application/json");
    let answer: Value = res.json().await.unwrap();
    assert_eq!(answer["keyframes"], cli(&["--map", "mixamo", "--times", "0,0.25,0.5"])["keyframes"]);
    assert_eq!(answer["warnings"], json!([]));
    assert!(answer["keyframes"][0].get("root").is_none(), "no root unless asked");

    // With the root, in the clip's centimetres.
    let mut rooted = body.clone();
    rooted["root"] = json!(true);
    rooted["scale"] = json!(0.01);
    let answer: Value = s.post_json("/v1/import/bvh", &rooted).await.json().await.unwrap();
    let by_cli = cli(&["--map", "mixamo", "--times", "0,0.25,0.5", "--root", "--scale", "0.01"]);
    assert_eq!(answer["keyframes"], by_cli["keyframes"]);
    // The hips walk 10 cm forward and turn 45° about +Y by 0.5 s: the
    // figure's floor point, 0.95 m below them, goes with them.
    let last = &answer["keyframes"][2]["root"];
    let p: Vec<f64> = last["position"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert!(p.iter().zip([0.0, 0.0, 0.1]).all(|(a, b)| (a - b).abs() < 1e-12), "{last}");
    let half = std::f64::consts::FRAC_PI_8;
    let q: Vec<f64> = last["rotation"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert!(q.iter().zip([0.0, half.sin(), 0.0, half.cos()]).all(|(a, b)| (a - b).abs() < 1e-12), "{last}");

    // The imported keyframes are a plan request's.
    let plan = json!({ "keyframes": answer["keyframes"] });
    assert_eq!(s.post_json("/v1/plan", &plan).await.status(), 200);
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn clamped_angles_are_warnings_with_their_keyframe() {
    let s = TestServer::start(&[]).await;
    let answer: Value = s.post_json("/v1/import/bvh", &small_clip()).await.json().await.unwrap();
    let warnings = answer["warnings"].as_array().unwrap();
    assert_eq!(warnings.len(), 2, "{answer}");
    for (w, (keyframe, angle)) in warnings.iter().zip([(1, -15.0), (2, -30.0)]) {
        assert_eq!(
            (&w["kind"], &w["joint"], &w["dof"]),
            (&json!("clamped_to_limits"), &json!("r_elbow"), &json!("flexion"))
        );
        assert_eq!((&w["keyframe"], &w["limit"]), (&json!(keyframe), &json!(0.0)));
        assert!((w["angle"].as_f64().unwrap() - angle).abs() < 1e-9, "{w}");
    }
    // The keyframes hold the clamped angle, the limit.
    assert_eq!(answer["keyframes"][2]["pose"]["r_elbow"][0], json!(0.0));
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_mistake_is_a_problem_with_its_path() {
    let s = TestServer::start(&["--max-keyframes", "8"]).await;
    let base = small_clip();
    let with = |f: &dyn Fn(&mut Value)| {
        let mut b = base.clone();
        f(&mut b);
        b
    };
    let cases: Vec<(Value, &str, &str)> = vec![
        (
            with(&|b| {
                b["bvh"] = json!(base["bvh"].as_str().unwrap().replace(
                    "CHANNELS 3 Zrotation Xrotation Yrotation\n\t\tJOINT",
                    "CHANNELS 3 Zrotation Xrotation Wrotation\n\t\tJOINT"
                ))
            }),
            "bvh",
            "line 9: unknown channel 'Wrotation'",
        ),
        (with(&|b| b["bvh"] = json!("")), "bvh", "line 1: the file is empty"),
        (with(&|b| b["map"] = json!("mixamoo")), "map", "did you mean 'mixamo'?"),
        (
            with(&|b| b["map"]["bones"]["r_elbow"] = json!("RightForArm")),
            "map.bones.r_elbow",
            "did you mean 'RightForeArm'?",
        ),
        (with(&|b| b["map"]["bonez"] = json!({})), "map.bonez", "unknown field `bonez`"),
        (with(&|b| b["times"] = json!([0, 0.7])), "times[1]", "outside the clip, which lasts 0.5 s"),
        (with(&|b| b["times"] = json!([])), "times", "at least one time"),
        (with(&|b| b["times"] = json!([0, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4])), "times", "the limit is 8"),
        (with(&|b| b["scale"] = json!(0.01)), "scale", "needs the root"),
        (
            with(&|b| {
                b["root"] = json!(true);
                b["scale"] = json!(0);
            }),
            "scale",
            "above 0",
        ),
        (with(&|b| b["colour"] = json!("red")), "colour", "unknown field"),
    ];
    for (body, path, reason) in cases {
        let res = s.post_json("/v1/import/bvh", &body).await;
        assert_eq!(res.headers()["content-type"], "application/problem+json", "{path}");
        let p = expect_problem(res, 422).await;
        let e = &p["errors"][0];
        assert_eq!(e["path"], path, "{p}");
        assert!(e["reason"].as_str().unwrap().contains(reason), "{path}: {p}");
    }
    // Not JSON, not declared JSON.
    let res = s.post_raw("/v1/import/bvh", "application/json", "{").await;
    expect_problem(res, 400).await;
    let res = s.post_raw("/v1/import/bvh", "text/plain", clip_text()).await;
    expect_problem(res, 415).await;
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_clip_past_the_frame_limit_is_refused_at_its_line() {
    let s = TestServer::start(&[]).await;
    let frames = 100_001;
    let mut bvh = format!("HIERARCHY\nROOT Hips\n{{\nOFFSET 0 0 0\nCHANNELS 1 Yrotation\n}}\nMOTION\nFrames: {frames}\nFrame Time: 0.01\n");
    bvh.push_str(&"0\n".repeat(frames));
    let body = json!({ "bvh": bvh, "map": { "bones": { "thorax": "Hips" } }, "times": [0] });
    let p = expect_problem(s.post_json("/v1/import/bvh", &body).await, 422).await;
    assert_eq!(p["errors"][0]["path"], "bvh");
    assert!(p["errors"][0]["reason"].as_str().unwrap().contains("line 100010: more than 100000 frames"), "{p}");
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_joint_with_thousands_of_channels_is_refused_at_its_line_and_a_plan_beside_it_is_answered() {
    // One joint declaring 100,000 rotation channels and 256 times asked: the
    // work such a clip makes grows with channels x times (450,000 channels
    // held a worker 13.7 s); a joint has at most six.
    let s = TestServer::start(&[]).await;
    let n = 100_000;
    let bvh = format!(
        "HIERARCHY\nROOT Hips\n{{\nOFFSET 0 0 0\nCHANNELS {n}{}\n}}\nMOTION\nFrames: 1\nFrame Time: 0.01\n{}\n",
        " Yrotation".repeat(n),
        "0 ".repeat(n)
    );
    let times: Vec<f64> = (0..256).map(|k| k as f64 * 0.01 / 256.0).collect();
    let body = json!({ "bvh": bvh, "map": { "bones": { "thorax": "Hips" } }, "times": times });
    let cy = crate::support::example_value("cy_right");
    let (wide, plan) = tokio::join!(s.post_json("/v1/import/bvh", &body), s.post_json("/v1/plan", &cy));
    let p = expect_problem(wide, 422).await;
    assert_eq!(p["errors"][0]["path"], "bvh");
    assert!(p["errors"][0]["reason"].as_str().unwrap().contains("line 5: CHANNELS lists 100000 channels"), "{p}");
    assert_eq!(plan.status(), 200);
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_import_never_answers_keyframe_times_a_plan_would_refuse() {
    // A clip of two frames 10,000 s apart, asked at 15,000 s: a plan takes
    // keyframe times within ±10,000 s, so the import refuses the time.
    let s = TestServer::start(&[]).await;
    let bvh = "HIERARCHY\nROOT Hips\n{\nOFFSET 0 0 0\nCHANNELS 1 Yrotation\n}\nMOTION\nFrames: 3\nFrame Time: 10000\n0\n0\n0\n";
    let body = json!({ "bvh": bvh, "map": { "bones": { "thorax": "Hips" } }, "times": [0, 15000] });
    let p = expect_problem(s.post_json("/v1/import/bvh", &body).await, 422).await;
    assert_eq!(p["errors"][0]["path"], "times[1]", "{p}");
    assert!(p["errors"][0]["reason"].as_str().unwrap().contains("past the ±10000 s a plan accepts"), "{p}");
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_route_needs_the_token_like_plans() {
    let s = TestServer::start(&["--api-token", "0123456789abcdef-test"]).await;
    let res = s.post_json("/v1/import/bvh", &small_clip()).await;
    expect_problem(res, 401).await;
    let res = s
        .json_request("/v1/import/bvh", &small_clip())
        .header("authorization", "Bearer 0123456789abcdef-test")
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 200);
    s.shutdown().await;
}
