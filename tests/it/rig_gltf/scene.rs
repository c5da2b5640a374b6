//! What a rig request says about its scene besides the file: obstacles
//! named in the query instead of marked in the file.

use super::{adult_rig, container, plan_glb, query, same_via};
use crate::support::gltf::parse;
use serde_json::{json, Value};
use viapoint::api::rig::{RigQuery, MAX_RIG_BYTES};
use viapoint::api::Engine;

/// The adult rig with its obstacles' marks taken off.
fn unmarked() -> Vec<u8> {
    let g = parse(&adult_rig());
    let mut doc = g.doc.clone();
    for n in doc["nodes"].as_array_mut().unwrap() {
        if let Some(extras) = n.get_mut("extras").and_then(Value::as_object_mut) {
            extras.remove("viapoint");
        }
    }
    container(&doc, &g.bin)
}

#[test]
fn obstacles_named_in_the_query_plan_as_marked_ones() {
    let (_, marked) = plan_glb(&adult_rig(), &query());
    let rig = unmarked();
    // Without the marks the arm passes through nothing.
    let (_, bare) = plan_glb(&rig, &query());
    assert_eq!(bare["corrections"], json!([]), "{bare}");
    let q = RigQuery { obstacles: Some(vec!["Cy".into()]), ..query() };
    let (_, named) = plan_glb(&rig, &q);
    assert_eq!(named["status"], "collision_free");
    same_via(&named, &marked, 0.0);
    // Named and marked: one obstacle, not two.
    let request = Engine::default().rig_request(&adult_rig(), &q).unwrap();
    assert_eq!(request["obstacles"].as_array().unwrap().len(), 1, "{}", request["obstacles"]);

    let problem = |names: &[&str]| {
        let q = RigQuery { obstacles: Some(names.iter().map(|n| n.to_string()).collect()), ..query() };
        Engine::default().plan_glb(&rig, &q, MAX_RIG_BYTES).unwrap_err()
    };
    let p = problem(&["Cy", "Cz"]);
    assert_eq!((p.status, p.errors[0].path.as_str()), (422, "obstacles[1]"), "{p:?}");
    assert!(p.errors[0].reason.contains("no node is named 'Cz'; did you mean 'Cy'?"), "{p:?}");
    // A node without a mesh is not an obstacle: the group of the obstacles.
    let p = problem(&["obstacles"]);
    assert_eq!(p.errors[0].path, "obstacles[0]", "{p:?}");
    assert!(p.errors[0].reason.contains("has no mesh"), "{p:?}");
}

/// The service reads `obstacles` from the query as the CLI does.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_service_takes_obstacles_by_name() {
    let s = crate::support::TestServer::start(&[]).await;
    let res = s.post_raw("/v1/plan?animation=original&times=0,1&obstacles=Cy", "model/gltf-binary", unmarked()).await;
    assert_eq!(res.status(), 200);
    assert_eq!(res.headers()["x-viapoint-status"], "collision_free");
    let file = res.bytes().await.unwrap();
    let plan = &parse(&file).doc["extras"]["viapoint_plan"];
    assert_eq!(plan["corrections"][0]["obstacle"], "Cy", "{plan}");
    let res = s.post_raw("/v1/plan?animation=original&times=0,1&obstacles=Pole", "model/gltf-binary", unmarked()).await;
    let p = crate::support::expect_problem(res, 422).await;
    assert_eq!(p["errors"][0]["path"], "obstacles[0]", "{p}");
}

/// The adult rig with `options` in its scene's `extras.viapoint_options`.
fn with_file_options(options: Value) -> Vec<u8> {
    let g = parse(&adult_rig());
    let mut doc = g.doc.clone();
    doc["extras"] = json!({ "viapoint_options": options });
    container(&doc, &g.bin)
}

fn options(pairs: &[(&str, Value)]) -> serde_json::Map<String, Value> {
    pairs.iter().map(|(k, v)| (k.to_string(), v.clone())).collect()
}

#[test]
fn options_come_from_the_query_over_the_files_extras() {
    let engine = Engine::default();
    let rig = with_file_options(json!({ "clearance": 0.5, "include_frames": true }));
    let q = RigQuery { options: options(&[("clearance", json!(0.01))]), ..query() };
    let request = engine.rig_request(&rig, &q).unwrap();
    assert_eq!(request["options"], json!({ "clearance": 0.01, "include_frames": true }));
    // An option changes the plan: no keyframe may be inserted, so the
    // arm's collision stays.
    let q = RigQuery { options: options(&[("max_keyframes_inserted", json!(0))]), ..query() };
    let (_, plan) = plan_glb(&adult_rig(), &q);
    assert_eq!(plan["status"], "unresolved", "{plan}");

    // Each mistake at the place the client wrote it.
    let problem = |rig: &[u8], pairs: &[(&str, Value)]| {
        let q = RigQuery { options: options(pairs), ..query() };
        engine.plan_glb(rig, &q, MAX_RIG_BYTES).unwrap_err()
    };
    for (pairs, path) in [
        (vec![("clearance", json!(-1.0))], "clearance"),
        (vec![("frames", json!(1.5))], "frames"),
        (vec![("include_candidates", json!(1))], "include_candidates"),
        (vec![("caution", json!(7))], "caution"),
    ] {
        let p = problem(&adult_rig(), &pairs);
        assert_eq!((p.status, p.errors[0].path.as_str()), (422, path), "{p:?}");
    }
    for (file, path) in [
        (json!({ "clearance": -1.0 }), "extras.viapoint_options.clearance"),
        (json!({ "clearnce": 0.01 }), "extras.viapoint_options.clearnce"),
        (json!([0.01]), "extras.viapoint_options"),
    ] {
        let p = problem(&with_file_options(file), &[]);
        assert_eq!((p.status, p.errors[0].path.as_str()), (422, path), "{p:?}");
        // With a query option beside it, the file's mistake keeps its path.
        let p = problem(&with_file_options(json!({ "clearance": -1.0 })), &[("frames", json!(40))]);
        assert_eq!(p.errors[0].path, "extras.viapoint_options.clearance", "{p:?}");
    }
}

/// The service reads every plan option from the query, and names a
/// mistake by its parameter: NaN, out of range, an unknown name.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_service_takes_plan_options_as_query_parameters() {
    let s = crate::support::TestServer::start(&[]).await;
    let rig = adult_rig();
    let post = |query: &str| {
        let path = format!("/v1/plan?animation=original&times=0,1&{query}");
        let (s, rig) = (&s, rig.clone());
        async move { s.post_raw(&path, "model/gltf-binary", rig).await }
    };
    let res = post("max_keyframes_inserted=0&include_candidates=false").await;
    assert_eq!(res.status(), 200);
    assert_eq!(res.headers()["x-viapoint-status"], "unresolved");
    for (query, path, says) in [
        ("clearance=NaN", "clearance", "finite"),
        ("clearance=inf", "clearance", "finite"),
        ("clearance=-0.5", "clearance", ""),
        ("deadline_ms=soon", "deadline_ms", "a number"),
        ("divergence_limit_deg=-3", "divergence_limit_deg", ""),
        ("clearence=0.01", "clearence", "did you mean 'clearance'"),
        ("clearance=0.01&clearance=0.02", "clearance", "twice"),
    ] {
        let p = crate::support::expect_problem(post(query).await, 422).await;
        assert_eq!(p["errors"][0]["path"], path, "{query}: {p}");
        assert!(p["errors"][0]["reason"].as_str().unwrap().contains(says), "{query}: {p}");
    }
}
