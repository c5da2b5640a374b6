//! Fitted primitives: an obstacle mesh that is a sphere, a box or a
//! cylinder is planned as that primitive, and the plan of the adult rig,
//! whose pole is a 32-sided mesh in the file, is the plan of the same scene
//! in the JSON form with the pole as the cylinder it was made from.

use super::{adult_rig, container, plan_glb, query, same_via};
use crate::support;
use crate::support::gltf::parse;
use serde_json::{json, Value};
use std::f64::consts::{PI, TAU};
use viapoint::api::Engine;

/// A mesh to add: its name, vertices and the translation of its node.
type Added<'a> = (&'a str, Vec<[f64; 3]>, [f64; 3]);

/// The adult rig with `meshes` added as marked obstacle nodes, the
/// vertices appended to the BIN chunk.
fn with_meshes(meshes: &[Added<'_>]) -> Vec<u8> {
    let g = parse(&adult_rig());
    let (mut doc, mut bin) = (g.doc.clone(), g.bin.clone());
    for (name, vertices, at) in meshes {
        let offset = bin.len();
        for v in vertices {
            for x in v {
                bin.extend((*x as f32).to_le_bytes());
            }
        }
        let push = |doc: &mut Value, key: &str, item: Value| {
            let list = doc[key].as_array_mut().unwrap();
            list.push(item);
            list.len() - 1
        };
        let view = push(
            &mut doc,
            "bufferViews",
            json!({ "buffer": 0, "byteOffset": offset, "byteLength": bin.len() - offset }),
        );
        let accessor = push(
            &mut doc,
            "accessors",
            json!({ "bufferView": view, "componentType": 5126, "count": vertices.len(), "type": "VEC3" }),
        );
        let mesh = push(
            &mut doc,
            "meshes",
            json!({ "name": name, "primitives": [{ "attributes": { "POSITION": accessor } }] }),
        );
        let node = push(
            &mut doc,
            "nodes",
            json!({ "name": name, "mesh": mesh, "translation": at, "extras": { "viapoint": "obstacle" } }),
        );
        doc["scenes"][0]["nodes"].as_array_mut().unwrap().push(json!(node));
    }
    doc["buffers"][0]["byteLength"] = json!(bin.len());
    container(&doc, &bin)
}

fn uv_sphere(r: f64, segments: usize, rings: usize) -> Vec<[f64; 3]> {
    let mut v = vec![[0.0, r, 0.0], [0.0, -r, 0.0]];
    for i in 1..rings {
        let polar = PI * i as f64 / rings as f64;
        for j in 0..segments {
            let a = TAU * j as f64 / segments as f64;
            v.push([r * polar.sin() * a.cos(), r * polar.cos(), r * polar.sin() * a.sin()]);
        }
    }
    v
}

#[test]
fn a_uv_sphere_is_a_sphere_a_cube_a_box_and_a_rock_its_hull() {
    let mut cube = Vec::new();
    for x in [-0.1, 0.1] {
        for y in [-0.2, 0.2] {
            for z in [-0.05, 0.05] {
                cube.push([x, y, z]);
            }
        }
    }
    let rock: Vec<[f64; 3]> = uv_sphere(0.1, 12, 6)
        .into_iter()
        .enumerate()
        .map(|(i, p)| p.map(|x| x * (1.0 + 0.3 * ((i * 7919 % 13) as f64 / 13.0))))
        .collect();
    let rig = with_meshes(&[
        ("Ball", uv_sphere(0.08, 32, 16), [1.0, 1.0, 1.0]),
        ("Crate", cube, [-1.0, 0.5, 1.0]),
        ("Rock", rock, [0.0, 0.1, 2.0]),
    ]);
    let request = Engine::default().rig_request(&rig, &query()).unwrap();
    let by_id = |id: &str| request["obstacles"].as_array().unwrap().iter().find(|o| o["id"] == id).unwrap().clone();
    let ball = by_id("Ball");
    assert_eq!(ball["shape"]["type"], "sphere", "{ball}");
    assert!((ball["shape"]["radius"].as_f64().unwrap() - 0.08).abs() < 1e-7, "{ball}");
    for (k, want) in [1.0, 1.0, 1.0].iter().enumerate() {
        assert!((ball["position"][k].as_f64().unwrap() - want).abs() < 1e-7, "{ball}");
    }
    let crate_ = by_id("Crate");
    assert_eq!(crate_["shape"]["type"], "box", "{crate_}");
    for (k, want) in [0.1, 0.2, 0.05].iter().enumerate() {
        assert!((crate_["shape"]["half_extents"][k].as_f64().unwrap() - want).abs() < 1e-7, "{crate_}");
    }
    assert_eq!(by_id("Rock")["shape"]["type"], "convex");
}

#[test]
fn a_fitted_pole_plans_as_the_json_scene_with_its_cylinder() {
    let rig = adult_rig();
    let engine = Engine::default();
    let request = engine.rig_request(&rig, &query()).unwrap();
    let example = support::example_value("cy_right");
    let (pole, cy) = (&request["obstacles"][0], &example["obstacles"][0]);
    assert_eq!(pole["shape"]["type"], "cylinder", "{pole}");
    for key in ["radius", "half_height"] {
        let (got, want) = (pole["shape"][key].as_f64().unwrap(), cy["shape"][key].as_f64().unwrap());
        assert!((got - want).abs() < 1e-6, "{key}: {got} vs {want}");
    }
    for k in 0..3 {
        let (got, want) = (pole["position"][k].as_f64().unwrap(), cy["position"][k].as_f64().unwrap());
        assert!((got - want).abs() < 1e-6, "position: {pole} vs {cy}");
    }
    // The rig's own keyframes with the example's exact cylinder: the
    // same plan but for the single precision of the file's vertices
    // (radius and axis to about 1e-8 m; the via posture differs by under
    // 1e-6°, where the hull of 64 vertices would differ by its facets).
    let mut json_form = request.clone();
    json_form["skeleton"] = json!("adult-50th");
    json_form["obstacles"] = example["obstacles"].clone();
    let json_plan = serde_json::to_value(engine.plan_bytes(&serde_json::to_vec(&json_form).unwrap()).unwrap()).unwrap();
    let (_, rig_plan) = plan_glb(&rig, &query());
    assert_eq!(rig_plan["status"], "collision_free");
    same_via(&rig_plan, &json_plan, 1e-5);
}
