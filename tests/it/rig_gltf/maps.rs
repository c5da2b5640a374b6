//! The `unity` and `vrm` maps: the adult rig with its bones renamed as
//! Unity's `HumanBodyBones`, and with its names made meaningless and a VRM
//! avatar's humanoid extension (0.x and 1.0) naming the bones by node
//! index — each the same scene, so the same via posture as the rig with
//! `adult-50th`'s own names; and the 422s of a file the map cannot read.

use super::{adult_rig, container, plan_glb, query, same_via};
use crate::support::gltf::parse;
use serde_json::{json, Value};
use viapoint::api::import::MapRef;
use viapoint::api::rig::{RigQuery, MAX_RIG_BYTES};
use viapoint::api::Engine;

/// Each joint of `adult-50th` and its bone in Unity's `HumanBodyBones` words.
const UNITY: [(&str, &str); 15] = [
    ("pelvis", "Hips"),
    ("thorax", "Chest"),
    ("neck", "Head"),
    ("r_shoulder", "RightUpperArm"),
    ("r_elbow", "RightLowerArm"),
    ("r_wrist", "RightHand"),
    ("l_shoulder", "LeftUpperArm"),
    ("l_elbow", "LeftLowerArm"),
    ("l_wrist", "LeftHand"),
    ("r_hip", "RightUpperLeg"),
    ("r_knee", "RightLowerLeg"),
    ("r_ankle", "RightFoot"),
    ("l_hip", "LeftUpperLeg"),
    ("l_knee", "LeftLowerLeg"),
    ("l_ankle", "LeftFoot"),
];

fn map(name: &str) -> RigQuery {
    RigQuery { map: Some(MapRef::Name(name.into())), ..query() }
}

/// The adult rig's document with each bone renamed by `rename`.
fn renamed(rename: impl Fn(&str) -> Option<String>) -> (Value, Vec<u8>) {
    let g = parse(&adult_rig());
    let mut doc = g.doc.clone();
    for n in doc["nodes"].as_array_mut().unwrap() {
        if let Some(r) = n["name"].as_str().and_then(&rename) {
            n["name"] = json!(r);
        }
    }
    (doc, g.bin)
}

fn unity_name(joint: &str) -> Option<String> {
    UNITY.iter().find(|(j, _)| *j == joint).map(|(_, u)| u.to_string())
}

/// VRM's name of a Unity bone: a lower-case first letter.
fn vrm_name(unity: &str) -> String {
    unity[..1].to_lowercase() + &unity[1..]
}

#[test]
fn a_rig_named_as_unity_humanoid_plans_as_the_adult() {
    let (_, plan) = plan_glb(&adult_rig(), &query());
    // The chest the arms hang from is the topmost spine bone the rig has.
    for chest in ["Chest", "UpperChest", "Spine"] {
        let (doc, bin) = renamed(|n| if n == "thorax" { Some(chest.into()) } else { unity_name(n) });
        let (file, unity_plan) = plan_glb(&container(&doc, &bin), &map("unity"));
        assert_eq!(unity_plan["status"], "collision_free", "{chest}");
        same_via(&unity_plan, &plan, 1e-9);
        assert!(parse(&file).bin[..bin.len()] == bin[..], "the BIN chunk's bytes are kept");
    }
    // A missing arm bone: a 422 naming the map's joint and the bone.
    let (doc, bin) = renamed(|n| if n == "l_elbow" { Some("LeftForearm".into()) } else { unity_name(n) });
    let p = Engine::default().plan_glb(&container(&doc, &bin), &map("unity"), MAX_RIG_BYTES).unwrap_err();
    assert_eq!((p.status, p.errors[0].path.as_str()), (422, "map.bones.l_elbow"), "{p:?}");
    assert!(p.errors[0].reason.contains("'LeftLowerArm'") && p.errors[0].reason.contains("LeftForearm"), "{p:?}");
    // No chest at all: the three names it looks for.
    let (doc, bin) = renamed(|n| if n == "thorax" { Some("Torso".into()) } else { unity_name(n) });
    let p = Engine::default().plan_glb(&container(&doc, &bin), &map("unity"), MAX_RIG_BYTES).unwrap_err();
    assert_eq!(p.errors[0].path, "map.bones.thorax", "{p:?}");
    assert!(p.errors[0].reason.contains("'UpperChest' or 'Chest' or 'Spine'"), "{p:?}");
}

/// The adult rig's nodes renamed `bone 0`, `bone 1`, … and the humanoid
/// bones named by a VRM extension: `version` 0 (an array of `{bone,
/// node}`) or 1 (an object `{boneName: {node}}`).
fn vrm_rig(version: u8, mut edit: impl FnMut(&mut Value)) -> Vec<u8> {
    let g = parse(&adult_rig());
    let mut doc = g.doc.clone();
    let mut bones: Vec<(String, usize)> = Vec::new();
    for (i, n) in doc["nodes"].as_array_mut().unwrap().iter_mut().enumerate() {
        let name = n["name"].as_str().unwrap_or("").to_owned();
        if let Some(u) = unity_name(&name) {
            bones.push((vrm_name(&u), i));
            n["name"] = json!(format!("bone {i}"));
        }
    }
    assert_eq!(bones.len(), UNITY.len());
    // Bones the figure has no joint for are named too, and ignored.
    bones.push(("leftThumbProximal".into(), 0));
    if version == 0 {
        let list: Vec<Value> =
            bones.iter().map(|(b, n)| json!({ "bone": b, "node": n, "useDefaultValues": true })).collect();
        doc["extensions"] = json!({ "VRM": { "specVersion": "0.0", "humanoid": { "humanBones": list } } });
        doc["extensionsUsed"] = json!(["VRM"]);
    } else {
        let object: serde_json::Map<String, Value> =
            bones.iter().map(|(b, n)| (b.clone(), json!({ "node": n }))).collect();
        doc["extensions"] = json!({ "VRMC_vrm": { "specVersion": "1.0", "humanoid": { "humanBones": object } } });
        doc["extensionsUsed"] = json!(["VRMC_vrm"]);
    }
    edit(&mut doc);
    container(&doc, &g.bin)
}

#[test]
fn a_vrm_avatar_is_mapped_by_its_humanoid_extension_not_by_names() {
    let (_, plan) = plan_glb(&adult_rig(), &query());
    for version in [0, 1] {
        let rig = vrm_rig(version, |_| {});
        let (file, vrm_plan) = plan_glb(&rig, &map("vrm"));
        assert_eq!(vrm_plan["status"], "collision_free", "VRM {version}");
        same_via(&vrm_plan, &plan, 1e-9);
        let (before, after) = (parse(&rig), parse(&file));
        assert_eq!(after.doc["extensions"], before.doc["extensions"], "the avatar's extension is kept");
        assert_eq!(after.doc["extensionsUsed"], before.doc["extensionsUsed"]);
    }
}

#[test]
fn a_vrm_extension_that_does_not_read_is_a_422_at_its_entry() {
    let engine = Engine::default();
    let problem = |rig: Vec<u8>| engine.plan_glb(&rig, &map("vrm"), MAX_RIG_BYTES).unwrap_err();
    // No extension: the map has nothing to read.
    let p = problem(adult_rig());
    assert_eq!((p.status, p.errors[0].path.as_str()), (422, "extensions"), "{p:?}");
    let entry = |doc: &Value, bone: &str| {
        let list = doc["extensions"]["VRM"]["humanoid"]["humanBones"].as_array().unwrap();
        list.iter().position(|b| b["bone"] == bone).unwrap()
    };
    // A node out of range, a node that is no bone, a bone left out.
    for (edit, path, says) in [
        ("node 9999", "node", "no node 9999"),
        ("node -1", "node", "must be a node index"),
        ("not a joint", "node", "not a joint of any skin"),
        ("left out", "", "'rightLowerArm'"),
        ("twice", "bone", "named twice"),
    ] {
        let mut at = 0;
        let rig = vrm_rig(0, |doc| {
            at = entry(doc, "rightLowerArm");
            // A node no skin lists: the obstacles' group.
            let skin = doc["skins"][0]["joints"].as_array().unwrap().clone();
            let free = (0..doc["nodes"].as_array().unwrap().len()).find(|i| !skin.contains(&json!(i))).unwrap();
            let list = doc["extensions"]["VRM"]["humanoid"]["humanBones"].as_array_mut().unwrap();
            match edit {
                "node 9999" => list[at]["node"] = json!(9999),
                "node -1" => list[at]["node"] = json!(-1),
                "not a joint" => list[at]["node"] = json!(free),
                "left out" => {
                    list.remove(at);
                }
                _ => {
                    let dup = list[at].clone();
                    list.push(dup);
                    at = list.len() - 1;
                }
            }
        });
        let p = problem(rig);
        let want = if path.is_empty() {
            "extensions.VRM.humanoid.humanBones".to_owned()
        } else {
            format!("extensions.VRM.humanoid.humanBones[{at}].{path}")
        };
        assert_eq!((p.status, p.errors[0].path.as_str()), (422, want.as_str()), "{edit}: {p:?}");
        assert!(p.errors[0].reason.contains(says), "{edit}: {p:?}");
    }
    // VRM 1.0: an entry without its node.
    let rig = vrm_rig(1, |doc| {
        doc["extensions"]["VRMC_vrm"]["humanoid"]["humanBones"]["leftHand"] = json!({});
    });
    let p = problem(rig);
    assert_eq!(p.errors[0].path, "extensions.VRMC_vrm.humanoid.humanBones.leftHand", "{p:?}");
}
