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
