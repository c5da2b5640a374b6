//! Your own rig, in and out: `adult-50th` exported as a skinned `.glb`
//! (the obstacles marked), planned as a rig and checked against the same
//! scene in the JSON form; the answer file read back by the test's own
//! glTF reader (`support::gltf`); the same rig renamed to Mixamo's bones,
//! turned to face −Z and in centimetres; and broken rigs. The `unity` and
//! `vrm` maps are in `maps`, what the request says of the scene in
//! `scene`, obstacles fitted as primitives in `fitted`.

mod fitted;
mod maps;
mod scene;

use crate::support;
use crate::support::gltf::parse;
use proptest::prelude::*;
use serde_json::{json, Value};
use viapoint::api::export::ExportFormat;
use viapoint::api::import::MapRef;
use viapoint::api::rig::{RigQuery, MAX_RIG_BYTES};
use viapoint::api::Engine;

/// A GLB container of `doc` and `bin`, as the specification lays it out.
fn container(doc: &Value, bin: &[u8]) -> Vec<u8> {
    let mut json = serde_json::to_vec(doc).unwrap();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let mut bin = bin.to_vec();
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = b"glTF".to_vec();
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((json.len() as u32).to_le_bytes());
    out.extend(0x4E4F_534Au32.to_le_bytes());
    out.extend(json);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(0x004E_4942u32.to_le_bytes());
    out.extend(bin);
    out
}

/// `adult-50th` with the Cy example's motion as a skinned scene: our own
/// export of the example, its obstacle nodes marked, the input keyframes
/// in the animation `original`.
fn adult_rig() -> Vec<u8> {
    let body = support::example("cy_right");
    let (bytes, _) = Engine::default().export_bytes(body.as_bytes(), ExportFormat::Gltf, None, "rate_hz").unwrap();
    bytes
}

fn query() -> RigQuery {
    RigQuery { animation: Some("original".into()), times: Some(vec![0.0, 1.0]), ..RigQuery::default() }
}

fn plan_glb(bytes: &[u8], q: &RigQuery) -> (Vec<u8>, Value) {
    let (file, plan) = Engine::default().plan_glb(bytes, q, MAX_RIG_BYTES).expect("the rig plans");
    (file, serde_json::to_value(&plan).unwrap())
}

/// The via postures of a plan: each inserted keyframe's angles.
fn via(plan: &Value) -> Vec<(f64, Vec<f64>)> {
    plan["keyframes"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|k| k["inserted"] == true)
        .map(|k| {
            let angles = k["pose"].as_object().unwrap().values().flat_map(|v| v.as_array().unwrap().clone());
            (k["time"].as_f64().unwrap(), angles.map(|a| a.as_f64().unwrap()).collect())
        })
        .collect()
}

fn same_via(a: &Value, b: &Value, tol_deg: f64) {
    let (va, vb) = (via(a), via(b));
    assert!(!va.is_empty(), "the scene needs a correction: {a}");
    assert_eq!(va.len(), vb.len());
    for ((ta, pa), (tb, pb)) in va.iter().zip(&vb) {
        assert!((ta - tb).abs() < 1e-9, "{ta} vs {tb}");
        for (x, y) in pa.iter().zip(pb) {
            assert!((x - y).abs() <= tol_deg, "via posture {pa:?} vs {pb:?}");
        }
    }
}

#[test]
fn the_built_in_adult_as_a_rig_plans_as_its_json_form() {
    let rig = adult_rig();
    let engine = Engine::default();
    let request = engine.rig_request(&rig, &query()).unwrap();
    // The figure is adult-50th's: every offset and limb, to rounding.
    let adult = engine.skeleton_spec("adult-50th").unwrap();
    let figure = &request["skeleton"];
    for (j, spec) in adult.joints.iter().enumerate() {
        for k in 0..3 {
            let got = figure["joints"][j]["offset"][k].as_f64().unwrap();
            assert!((got - spec.offset[k]).abs() < 1e-12, "{}: {got} vs {:?}", spec.name, spec.offset);
        }
    }
    for (l, spec) in adult.limbs.iter().enumerate() {
        assert_eq!(figure["limbs"][l]["mass"].as_f64().unwrap(), spec.mass, "{}", spec.name);
        assert_eq!(figure["limbs"][l]["radius"].as_f64().unwrap(), spec.radius, "{}", spec.name);
    }
    // The keyframes are the example's, to the file's single precision.
    let example = support::example_value("cy_right");
    for (k, key) in example["keyframes"].as_array().unwrap().iter().enumerate() {
        for (joint, angles) in key["pose"].as_object().unwrap() {
            for (d, a) in angles.as_array().unwrap().iter().enumerate() {
                let got = request["keyframes"][k]["pose"][joint][d].as_f64().unwrap();
                assert!((got - a.as_f64().unwrap()).abs() < 1e-4, "{joint}[{d}]: {got} vs {a}");
            }
        }
    }
    assert!(request["keyframes"][0].get("root").is_none(), "a figure at the origin has no roots");
    // The same scene in the JSON form, the built-in adult by name.
    let mut json_form = request.clone();
    json_form["skeleton"] = json!("adult-50th");
    let json_plan = serde_json::to_value(engine.plan_bytes(&serde_json::to_vec(&json_form).unwrap()).unwrap()).unwrap();
    let (file, rig_plan) = plan_glb(&rig, &query());
    assert_eq!(rig_plan["status"], "collision_free");
    assert_eq!(rig_plan["status"], json_plan["status"]);
    same_via(&rig_plan, &json_plan, 1e-6);

    // The answer: the file as it came, and `corrected` added.
    let (before, after) = (parse(&rig), parse(&file));
    assert!(after.bin[..before.bin.len()] == before.bin[..], "the BIN chunk's bytes are kept");
    for key in ["meshes", "materials", "skins", "asset"] {
        assert_eq!(after.doc[key], before.doc[key], "{key}");
    }
    // The via point: a marked node under a new node of the scene.
    let (roots, roots_before) =
        (after.doc["scenes"][0]["nodes"].as_array().unwrap(), before.doc["scenes"][0]["nodes"].as_array().unwrap());
    assert_eq!(&roots[..roots_before.len()], &roots_before[..]);
    assert_eq!(roots.len(), roots_before.len() + 1);
    let group = &after.doc["nodes"][roots[roots.len() - 1].as_u64().unwrap() as usize];
    let via = &after.doc["nodes"][group["children"][0].as_u64().unwrap() as usize];
    assert_eq!(via["extras"]["viapoint"], "via point", "{via}");
    assert_eq!(via["extras"]["obstacle"], "Cy", "{via}");
    assert!(via["name"].as_str().unwrap().contains("past Cy"), "{via}");
    for key in ["nodes", "accessors", "bufferViews", "animations"] {
        let (a, b) = (after.doc[key].as_array().unwrap(), before.doc[key].as_array().unwrap());
        assert_eq!(&a[..b.len()], &b[..], "{key} kept");
    }
    assert_eq!(after.doc["extras"]["viapoint_plan"]["status"], "collision_free");
    let animations = after.doc["animations"].as_array().unwrap();
    let corrected = &animations[animations.len() - 1];
    assert_eq!(corrected["name"], "corrected");
    let original = after.animation("original");
    // Only the right arm's rotations are new; every other channel reads
    // the original's own accessors.
    let target = |a: &Value, ch: &Value| {
        let s = &a["samplers"][ch["sampler"].as_u64().unwrap() as usize];
        (ch["target"]["node"].as_u64().unwrap(), ch["target"]["path"].clone(), s["input"].clone(), s["output"].clone())
    };
    let orig: Vec<_> = original["channels"].as_array().unwrap().iter().map(|c| target(original, c)).collect();
    let arm: Vec<u64> = ["r_shoulder", "r_elbow", "r_wrist"].iter().map(|n| after.node_index(n) as u64).collect();
    for ch in corrected["channels"].as_array().unwrap() {
        let t = target(corrected, ch);
        if arm.contains(&t.0) {
            assert!(!orig.contains(&t), "the arm's channels are new");
        } else {
            assert!(orig.contains(&t), "{t:?} is the original's");
        }
    }
    assert_eq!(corrected["channels"].as_array().unwrap().len(), orig.len());
    // The corrected shoulder at an input keyframe is the original's.
    let channels = after.channels(corrected);
    let shoulder = channels.iter().find(|(n, p, _)| *n as u64 == arm[0] && p == "rotation").unwrap();
    let orig_shoulder = after.channels(original).into_iter().find(|(n, p, _)| *n as u64 == arm[0] && p == "rotation");
    let (first, orig_first) = (&shoulder.2[0], &orig_shoulder.unwrap().2[0]);
    for k in 0..4 {
        assert!((first[k] - orig_first[k]).abs() < 1e-6, "{first:?} vs {orig_first:?}");
    }
}

/// The adult rig renamed to Mixamo's bones, its armature turned to face
/// −Z and in centimetres under a node scaled 0.01, the obstacles turned
/// with it: the same scene, so the same via posture.
#[test]
fn a_mixamo_rig_facing_minus_z_in_centimetres_plans_the_same() {
    let rig = adult_rig();
    let g = parse(&rig);
    let mut doc = g.doc.clone();
    let mixamo = viapoint::api::rig::bones::rig_map("mixamo").unwrap();
    let nodes = doc["nodes"].as_array_mut().unwrap();
    for n in nodes.iter_mut() {
        let name = n["name"].as_str().unwrap_or("").to_owned();
        let renamed = if name == "pelvis" {
            Some("mixamorig:Hips".to_owned())
        } else {
            mixamo.bones.get(&name).map(|b| format!("mixamorig:{b}"))
        };
        if let Some(r) = renamed {
            n["name"] = json!(r);
            if let Some(t) = n["translation"].as_array_mut() {
                for x in t.iter_mut() {
                    *x = json!(x.as_f64().unwrap() * 100.0);
                }
            }
        }
    }
    let pelvis = nodes.iter().position(|n| n["name"] == "mixamorig:Hips").unwrap();
    let obstacles = nodes.iter().position(|n| n["name"] == "obstacles").unwrap();
    let turn = json!([0.0, 1.0, 0.0, 0.0]);
    nodes.push(json!({ "name": "Armature", "rotation": turn, "scale": [0.01, 0.01, 0.01], "children": [pelvis] }));
    nodes.push(json!({ "name": "Props", "rotation": turn, "children": [obstacles] }));
    let (armature, props) = (nodes.len() - 2, nodes.len() - 1);
    let scene = doc["scenes"][0]["nodes"].as_array_mut().unwrap();
    for n in scene.iter_mut() {
        if *n == json!(pelvis) {
            *n = json!(armature);
        } else if *n == json!(obstacles) {
            *n = json!(props);
        }
    }
    // The inverse bind matrices of the turned, scaled bones, as an
    // exporter writes them: world = turn · translate(p) · scale(0.01).
    let mut bin = g.bin.clone();
    write_inverse_binds(&doc, &mut bin);
    let turned = container(&doc, &bin);
    let q = RigQuery { map: Some(MapRef::Name("mixamo".into())), ..query() };
    let request = Engine::default().rig_request(&turned, &q).unwrap();
    assert!(
        request["keyframes"][0]["root"].is_object(),
        "the figure is placed as the armature: {}",
        request["keyframes"][0]
    );
    let (file, turned_plan) = plan_glb(&turned, &q);
    let (_, plan) = plan_glb(&rig, &query());
    assert_eq!(turned_plan["status"], "collision_free");
    same_via(&turned_plan, &plan, 1e-6);
    let back = parse(&file);
    assert!(back.bin[..bin.len()] == bin[..], "the BIN chunk's bytes are kept");
}

/// Rewrites every skin joint's inverse bind matrix as the inverse of its
/// node's world transform at rest (`doc`'s nodes, translations and
/// rotations and scales).
fn write_inverse_binds(doc: &Value, bin: &mut [u8]) {
    use nalgebra::{Matrix4, Quaternion, UnitQuaternion, Vector3};
    let nodes = doc["nodes"].as_array().unwrap();
    let v3 = |n: &Value, key: &str, d: f64| {
        n[key].as_array().map_or(Vector3::repeat(d), |t| {
            Vector3::new(t[0].as_f64().unwrap(), t[1].as_f64().unwrap(), t[2].as_f64().unwrap())
        })
    };
    let local = |n: &Value| {
        let r = n["rotation"].as_array().map_or(UnitQuaternion::identity(), |r| {
            let f = |i: usize| r[i].as_f64().unwrap();
            UnitQuaternion::from_quaternion(Quaternion::new(f(3), f(0), f(1), f(2)))
        });
        Matrix4::new_translation(&v3(n, "translation", 0.0))
            * r.to_homogeneous()
            * Matrix4::new_nonuniform_scaling(&v3(n, "scale", 1.0))
    };
    let mut parent = vec![None; nodes.len()];
    for (i, n) in nodes.iter().enumerate() {
        for c in n["children"].as_array().into_iter().flatten() {
            parent[c.as_u64().unwrap() as usize] = Some(i);
        }
    }
    let world = |mut i: usize| {
        let mut m = local(&nodes[i]);
        while let Some(p) = parent[i] {
            m = local(&nodes[p]) * m;
            i = p;
        }
        m
    };
    let skin = &doc["skins"][0];
    let accessor = &doc["accessors"][skin["inverseBindMatrices"].as_u64().unwrap() as usize];
    let view = &doc["bufferViews"][accessor["bufferView"].as_u64().unwrap() as usize];
    let base =
        view["byteOffset"].as_u64().unwrap_or(0) as usize + accessor["byteOffset"].as_u64().unwrap_or(0) as usize;
    for (k, j) in skin["joints"].as_array().unwrap().iter().enumerate() {
        let inv = world(j.as_u64().unwrap() as usize).try_inverse().unwrap();
        for (c, x) in inv.as_slice().iter().enumerate() {
            let at = base + k * 64 + c * 4;
            bin[at..at + 4].copy_from_slice(&(*x as f32).to_le_bytes());
        }
    }
}

#[test]
fn a_rig_without_a_mapped_bone_or_with_a_singular_bind_matrix_is_a_422_naming_it() {
    let rig = adult_rig();
    let g = parse(&rig);
    let mut doc = g.doc.clone();
    let elbow = g.node_index("r_elbow");
    doc["nodes"][elbow]["name"] = json!("RightForeArm");
    let p = Engine::default().plan_glb(&container(&doc, &g.bin), &query(), MAX_RIG_BYTES).unwrap_err();
    assert_eq!((p.status, p.errors[0].path.as_str()), (422, "map.bones.r_elbow"), "{p:?}");
    assert!(p.errors[0].reason.contains("no bone 'r_elbow'"), "{p:?}");

    // The elbow's inverse bind matrix zeroed in the BIN chunk.
    let skin = &g.doc["skins"][0];
    let k = skin["joints"].as_array().unwrap().iter().position(|j| *j == json!(elbow)).unwrap();
    let accessor = &g.doc["accessors"][skin["inverseBindMatrices"].as_u64().unwrap() as usize];
    let view = &g.doc["bufferViews"][accessor["bufferView"].as_u64().unwrap() as usize];
    let at = view["byteOffset"].as_u64().unwrap_or(0) as usize
        + accessor["byteOffset"].as_u64().unwrap_or(0) as usize
        + k * 64;
    let mut bin = g.bin.clone();
    bin[at..at + 64].fill(0);
    let p = Engine::default().plan_glb(&container(&g.doc, &bin), &query(), MAX_RIG_BYTES).unwrap_err();
    assert_eq!(p.status, 422);
    assert_eq!(p.errors[0].path, format!("skins[0].inverseBindMatrices[{k}]"), "{p:?}");
    assert!(p.errors[0].reason.contains("bone 'r_elbow'"), "{p:?}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, .. ProptestConfig::default() })]

    /// A real rig cut short anywhere, or with any byte of its JSON or BIN
    /// chunk changed: an answer or a problem, never a panic.
    #[test]
    fn hostile_rigs_never_panic(cut in 0.0f64..1.0, at in 0.0f64..1.0, byte in any::<u8>(), truncate in any::<bool>()) {
        static RIG: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
        let mut f = RIG.get_or_init(adult_rig).clone();
        if truncate {
            f.truncate((cut * f.len() as f64) as usize);
        } else {
            let i = ((at * f.len() as f64) as usize).min(f.len() - 1);
            f[i] = byte;
        }
        let _ = Engine::default().plan_glb(&f, &query(), MAX_RIG_BYTES);
    }
}

/// The service answers a glTF body as the CLI does: the same file, with
/// the status in its header; a hostile body is a 422, an `Accept` that
/// allows no glTF a 406, a query parameter it does not take a 422.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_service_plans_a_glb_body_as_the_cli_does() {
    let s = crate::support::TestServer::start(&[]).await;
    let rig = adult_rig();
    let res = s.post_raw("/v1/plan?animation=original&times=0,1", "model/gltf-binary", rig.clone()).await;
    assert_eq!(res.status(), 200);
    assert_eq!(res.headers()["content-type"], "model/gltf-binary");
    assert_eq!(res.headers()["x-viapoint-status"], "collision_free");
    assert!(res.headers()["content-disposition"].to_str().unwrap().contains("corrected.glb"));
    let file = res.bytes().await.unwrap();
    let (cli, _) = Engine::default().plan_glb(&rig, &query(), MAX_RIG_BYTES).unwrap();
    let strip = |bytes: &[u8]| {
        let mut g = parse(bytes);
        g.doc["extras"]["viapoint_plan"]["stats"]["elapsed_ms"] = json!(0);
        (g.doc, g.bin)
    };
    assert!(strip(&file) == strip(&cli), "the service's file is the CLI's, but for the timing");

    let res = s.post_raw("/v1/plan", "model/gltf-binary", rig[..rig.len() / 2].to_vec()).await;
    let p = crate::support::expect_problem(res, 422).await;
    assert_eq!(p["errors"][0]["path"], "glb", "{p}");
    let res = s
        .url("/v1/plan")
        .parse::<reqwest::Url>()
        .map(|u| {
            reqwest::Client::new()
                .post(u)
                .header("content-type", "model/gltf-binary")
                .header("accept", "application/json")
        })
        .unwrap()
        .body(rig.clone())
        .send()
        .await
        .unwrap();
    assert_eq!(res.status(), 406);
    let res = s.post_raw("/v1/plan?rig=x", "model/gltf-binary", rig).await;
    let p = crate::support::expect_problem(res, 422).await;
    assert_eq!(p["errors"][0]["path"], "rig", "{p}");
}
