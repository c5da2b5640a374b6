//! The command line: `viapoint plan|mobility FILE` print the service's JSON,
//! exit 0 (also for `unresolved`), and exit 2 with a problem on stderr.

use crate::support;

use std::io::Write;
use std::process::{Command, Output, Stdio};

fn viapoint(args: &[&str], stdin: Option<&str>) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_viapoint"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("binary runs");
    if let Some(text) = stdin {
        child.stdin.take().expect("piped").write_all(text.as_bytes()).expect("write stdin");
    }
    drop(child.stdin.take());
    child.wait_with_output().expect("binary exits")
}

fn json(bytes: &[u8]) -> serde_json::Value {
    serde_json::from_slice(bytes).expect("JSON output")
}

#[test]
fn plan_prints_the_plan_and_exits_zero() {
    let out = viapoint(&["plan", "examples/cy_right.json"], None);
    assert!(out.status.success());
    assert_eq!(json(&out.stdout)["status"], "collision_free");
    // Unresolved is an answer, not an error.
    let out = viapoint(&["plan", "examples/unsolvable.json"], None);
    assert_eq!(out.status.code(), Some(0));
    assert_eq!(json(&out.stdout)["unresolved"][0]["reason"], "keyframe_collides");
}

#[test]
fn a_dash_reads_standard_input() {
    let body = support::example("mobility_right_hand");
    let out = viapoint(&["mobility", "-"], Some(&body));
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let m = json(&out.stdout);
    assert_eq!(m["dofs"].as_array().unwrap().len(), 4);
    assert_eq!(m["inertia"].as_array().unwrap().len(), 4);
}

#[test]
fn invalid_input_prints_a_problem_and_exits_two() {
    let out =
        viapoint(&["plan", "-"], Some(r#"{"keyframes":[{"time":0,"pose":{"r_elbow":[1]}},{"time":1,"pose":{}}]}"#));
    assert_eq!(out.status.code(), Some(2));
    assert!(out.stdout.is_empty());
    let p = json(&out.stderr);
    assert_eq!(p["status"], 422);
    assert_eq!(p["errors"][0]["path"], "keyframes[0].pose.r_elbow");

    let out = viapoint(&["plan", "-"], Some("{not json"));
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(json(&out.stderr)["status"], 400);

    let out = viapoint(&["plan", "no/such/file.json"], None);
    assert_eq!(out.status.code(), Some(2));
    assert!(json(&out.stderr)["detail"].as_str().unwrap().contains("no/such/file.json"));
}

#[test]
fn plan_of_a_glb_scene_writes_it_corrected() {
    let dir = std::env::temp_dir().join(format!("viapoint-cli-rig-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (scene, corrected) = (dir.join("cy.glb"), dir.join("cy.corrected.glb"));
    let (s, c) = (scene.to_str().unwrap(), corrected.to_str().unwrap());
    assert!(viapoint(&["plan", "examples/cy_right.json", "--gltf", s], None).status.success());
    let out = viapoint(&["plan", s, "-o", c, "--animation", "original", "--times", "0,1"], None);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(json(&out.stdout)["status"], "collision_free");
    assert!(String::from_utf8_lossy(&out.stderr).contains("plan collision_free"));
    let file = std::fs::read(&corrected).unwrap();
    let glb = crate::support::gltf::parse(&file);
    assert_eq!(glb.doc["extras"]["viapoint_plan"]["status"], "collision_free");
    // Without -o there is nowhere to write the scene; an unknown map names itself.
    let out = viapoint(&["plan", s], None);
    assert_eq!(out.status.code(), Some(2));
    let out = viapoint(&["plan", s, "-o", c, "--map", "mixamoo"], None);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("did you mean"), "{}", String::from_utf8_lossy(&out.stderr));
    std::fs::remove_dir_all(&dir).ok();
}
