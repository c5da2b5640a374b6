//! Which node of a rig plays each joint of the figure (docs/engines.md,
//! "Bone mapping" and "Your own rig"):
//!
//! - **By name**, through a [`BoneMap`]: `adult-50th`'s own names,
//!   `mixamo`, `rigify`, `cmu`, or a map object. A bone is found among the
//!   skins' joints by its node name, or by the part after a `namespace:`
//!   prefix, or after Rigify's `DEF-`.
//! - **`unity`**: the names of Unity's `HumanBodyBones` (`Hips`,
//!   `UpperChest`, `LeftUpperArm`, `LeftLowerArm`, `LeftHand`, …), the
//!   names a Humanoid avatar's bones carry when they are named as Unity
//!   calls them. The chest the shoulders hang from is the topmost spine
//!   bone the rig has: `UpperChest`, else `Chest`, else `Spine` (Unity
//!   requires only `Spine`).
//! - **`vrm`**: a VRM avatar's own humanoid extension, by node index, not
//!   by name: VRM 0.x `extensions.VRM.humanoid.humanBones`, an array of
//!   `{bone, node}`, or VRM 1.0 `extensions.VRMC_vrm.humanoid.humanBones`,
//!   an object `{boneName: {node}}` (1.0 first when a file has both). Its
//!   bone names are Unity's with a lower-case first letter (`leftUpperArm`).

use super::glb::{bad, Glb};
use crate::api::import::{builtin_map, BoneMap, MapRef};
use crate::api::problem::Problem;
use crate::core::error::{did_you_mean, Errors};
use crate::core::skeleton::{JointId, Skeleton};
use serde_json::Value;
use std::collections::BTreeMap;

/// Names of the built-in rig maps.
pub const RIG_MAPS: [&str; 6] = ["adult-50th", "mixamo", "rigify", "cmu", "unity", "vrm"];

/// The joints every rig must map: the trunk the arms hang from and both
/// arms, down to the hands. The neck and the legs are optional (an
/// upper-body rig keeps `adult-50th`'s, scaled).
pub const REQUIRED: [&str; 7] = ["thorax", "r_shoulder", "r_elbow", "r_wrist", "l_shoulder", "l_elbow", "l_wrist"];

/// The humanoid root bone, in Unity's words (VRM's: `hips`).
const HUMANOID_ROOT: &str = "Hips";

/// Each joint's humanoid bone, in Unity's `HumanBodyBones` words, the
/// first the rig has: the thorax is the chest the arms hang from, so the
/// topmost spine bone; the neck joint carries the head, so `Head` (as the
/// Mixamo and Rigify maps take their head bones).
const HUMANOID: [(&str, &[&str]); 14] = [
    ("thorax", &["UpperChest", "Chest", "Spine"]),
    ("neck", &["Head"]),
    ("r_shoulder", &["RightUpperArm"]),
    ("r_elbow", &["RightLowerArm"]),
    ("r_wrist", &["RightHand"]),
    ("l_shoulder", &["LeftUpperArm"]),
    ("l_elbow", &["LeftLowerArm"]),
    ("l_wrist", &["LeftHand"]),
    ("r_hip", &["RightUpperLeg"]),
    ("r_knee", &["RightLowerLeg"]),
    ("r_ankle", &["RightFoot"]),
    ("l_hip", &["LeftUpperLeg"]),
    ("l_knee", &["LeftLowerLeg"]),
    ("l_ankle", &["LeftFoot"]),
];

/// The rig's bones found: which node plays the root and each joint.
#[derive(Debug, Clone)]
pub struct Found {
    /// The root bone's node (the figure's root joint, `pelvis`).
    pub root: usize,
    /// Figure joint (index into `adult-50th`) → the rig's node, the root's included.
    pub bones: BTreeMap<JointId, usize>,
    /// Where each joint's bone was named, for the errors about it
    /// (`map.bones.r_elbow`, `extensions.VRM.humanoid.humanBones[7]`).
    pub paths: BTreeMap<JointId, String>,
}

impl Found {
    /// The path that names joint `j`'s bone (`map.bones.<joint>` when none does).
    pub fn path(&self, builtin: &Skeleton, j: JointId) -> String {
        self.paths.get(&j).cloned().unwrap_or_else(|| format!("map.bones.{}", builtin.joints[j].name))
    }
}

/// A built-in name map by name (`unity` and `vrm` are not name maps).
pub fn rig_map(name: &str) -> Option<BoneMap> {
    match name {
        // The clips' maps, without their T-pose offset: a rig's rest is read
        // from the file.
        "mixamo" | "cmu" => builtin_map(name).map(|m| BoneMap { rest_pose: BTreeMap::new(), ..m }),
        "adult-50th" => {
            let sk = crate::core::skeleton::builtin_spec(name)?;
            Some(BoneMap {
                root: "pelvis".into(),
                bones: sk
                    .joints
                    .iter()
                    .filter(|j| j.parent.is_some())
                    .map(|j| (j.name.clone(), j.name.clone()))
                    .collect(),
                rest_pose: BTreeMap::new(),
                source_rotation: None,
            })
        }
        // Blender's Rigify human meta-rig: `spine` is the hips, `spine.003`
        // the chest the shoulders hang from, `spine.006` the head.
        "rigify" => {
            let bones = [
                ("thorax", "spine.003"),
                ("neck", "spine.006"),
                ("r_shoulder", "upper_arm.R"),
                ("r_elbow", "forearm.R"),
                ("r_wrist", "hand.R"),
                ("l_shoulder", "upper_arm.L"),
                ("l_elbow", "forearm.L"),
                ("l_wrist", "hand.L"),
                ("r_hip", "thigh.R"),
                ("r_knee", "shin.R"),
                ("r_ankle", "foot.R"),
                ("l_hip", "thigh.L"),
                ("l_knee", "shin.L"),
                ("l_ankle", "foot.L"),
            ];
            Some(BoneMap {
                root: "spine".into(),
                bones: bones.iter().map(|(j, b)| (j.to_string(), b.to_string())).collect(),
                rest_pose: BTreeMap::new(),
                source_rotation: None,
            })
        }
        _ => None,
    }
}

/// The bones of `glb` the map asks for (`adult-50th`'s names without one),
/// on `builtin`'s joints.
///
/// # Errors
/// 422 at `map` for an unknown map name; and the errors of
/// [`by_name`], and those of the `unity` and `vrm` maps (a required bone
/// the rig or the avatar lacks, a VRM entry that does not read).
pub fn find(glb: &Glb<'_>, map: Option<&MapRef>, builtin: &Skeleton) -> Result<Found, Problem> {
    match map {
        None => by_name(glb, &rig_map(crate::api::DEFAULT_SKELETON).ok_or_else(Problem::internal)?, builtin),
        Some(MapRef::Custom(m)) => by_name(glb, m, builtin),
        Some(MapRef::Name(n)) if n == "unity" => by_humanoid_names(glb, builtin),
        Some(MapRef::Name(n)) if n == "vrm" => by_vrm(glb, builtin),
        Some(MapRef::Name(name)) => match rig_map(name) {
            Some(m) => by_name(glb, &m, builtin),
            None => Err(bad(
                "map",
                format!(
                    "unknown map '{name}'; built-in: {} (or a map object){}",
                    RIG_MAPS.join(", "),
                    did_you_mean(name, RIG_MAPS)
                ),
            )),
        },
    }
}

/// Every skin's joint nodes, in the file's order.
fn skin_joints(glb: &Glb<'_>) -> Vec<usize> {
    glb.gltf.skins.iter().flat_map(|s| s.joints.iter().copied()).collect()
}

/// A node's name for messages: its own, or `node N`.
pub fn node_name(glb: &Glb<'_>, n: usize) -> String {
    glb.gltf.nodes.get(n).and_then(|x| x.name.clone()).unwrap_or_else(|| format!("node {n}"))
}

/// The skin joint called `name`: by its whole name, else by the part after
/// a `namespace:` prefix or Rigify's `DEF-`.
fn named(glb: &Glb<'_>, joints: &[usize], name: &str) -> Option<usize> {
    let names = |n: usize| glb.gltf.nodes.get(n).and_then(|x| x.name.as_deref());
    let bare = |s: &str| -> String {
        let s = s.rsplit_once(':').map_or(s, |(_, b)| b);
        s.strip_prefix("DEF-").unwrap_or(s).to_owned()
    };
    joints
        .iter()
        .copied()
        .find(|&n| names(n) == Some(name))
        .or_else(|| joints.iter().copied().find(|&n| names(n).is_some_and(|x| bare(x) == name)))
}

/// "the rig has no bone 'X'; did you mean 'Y'?"
fn no_bone(glb: &Glb<'_>, joints: &[usize], names: &[&str]) -> String {
    let have: Vec<String> = joints.iter().map(|&n| node_name(glb, n)).collect();
    let quoted: Vec<String> = names.iter().map(|n| format!("'{n}'")).collect();
    format!("the rig has no bone {}{}", quoted.join(" or "), did_you_mean(names[0], have.iter().map(String::as_str)))
}

/// The bones a name map names.
///
/// # Errors
/// 422 at `map` for a map with a rest pose or a facing (a rig's are read
/// from the file); at `map.root` or `map.bones.<joint>` for a bone the
/// rig lacks (with the nearest name it has), a name that is not a joint a
/// bone can drive, or a required joint left out.
pub fn by_name(glb: &Glb<'_>, map: &BoneMap, builtin: &Skeleton) -> Result<Found, Problem> {
    let mut e = Errors::default();
    if !map.rest_pose.is_empty() || map.source_rotation.is_some() {
        e.push("map", "a rig's rest pose and facing are read from the file: leave out rest_pose and source_rotation");
    }
    let joints = skin_joints(glb);
    let lookup = |e: &mut Errors, path: String, name: &str| {
        let found = named(glb, &joints, name);
        if found.is_none() {
            e.push(path, no_bone(glb, &joints, &[name]));
        }
        found
    };
    let root = lookup(&mut e, "map.root".into(), &map.root);
    let mut bones = BTreeMap::new();
    for (target, bone) in &map.bones {
        let path = format!("map.bones.{target}");
        match builtin.joint_index(target) {
            Some(j) if builtin.joints[j].parent.is_some() => {
                if let Some(n) = lookup(&mut e, path, bone) {
                    bones.insert(j, n);
                }
            }
            _ => e.push(
                path,
                format!(
                    "not a joint of {} that a bone can drive{}",
                    builtin.name,
                    builtin.joint_names().suggestion(target)
                ),
            ),
        }
    }
    for r in REQUIRED {
        if !map.bones.contains_key(r) {
            e.push(format!("map.bones.{r}"), format!("the figure needs the rig's bone for '{r}'"));
        }
    }
    e.finish().map_err(Problem::from)?;
    let root = root.unwrap_or(0);
    bones.insert(builtin.root(), root);
    Ok(Found { root, bones, paths: BTreeMap::new() })
}

/// The bones of a rig named as Unity's `HumanBodyBones` (the `unity` map).
///
/// # Errors
/// 422 at `map.root` or `map.bones.<joint>` for a required bone the rig
/// lacks; an optional one (the head, the legs) it lacks keeps
/// `adult-50th`'s, scaled.
fn by_humanoid_names(glb: &Glb<'_>, builtin: &Skeleton) -> Result<Found, Problem> {
    let joints = skin_joints(glb);
    let mut e = Errors::default();
    let root = named(glb, &joints, HUMANOID_ROOT);
    if root.is_none() {
        e.push("map.root", format!("{} (the unity map)", no_bone(glb, &joints, &[HUMANOID_ROOT])));
    }
    let mut bones = BTreeMap::new();
    for (joint, names) in HUMANOID {
        let j = builtin.joint_index(joint).ok_or_else(Problem::internal)?;
        match names.iter().find_map(|n| named(glb, &joints, n)) {
            Some(n) => {
                bones.insert(j, n);
            }
            None if REQUIRED.contains(&joint) => {
                e.push(format!("map.bones.{joint}"), format!("{} (the unity map)", no_bone(glb, &joints, names)))
            }
            None => {}
        }
    }
    e.finish().map_err(Problem::from)?;
    let root = root.unwrap_or(0);
    bones.insert(builtin.root(), root);
    Ok(Found { root, bones, paths: BTreeMap::new() })
}

/// VRM's name of a humanoid bone: Unity's with a lower-case first letter.
fn vrm_name(unity: &str) -> String {
    let mut c = unity.chars();
    c.next().map(|f| f.to_ascii_lowercase().to_string() + c.as_str()).unwrap_or_default()
}

/// The bones a VRM avatar's humanoid extension names (the `vrm` map).
///
/// # Errors
/// 422 at `extensions` for a file with neither extension; at the
/// extension's path (`extensions.VRM.humanoid.humanBones[3].node`,
/// `extensions.VRMC_vrm.humanoid.humanBones.leftHand.node`) for an entry
/// that does not read, a bone named twice, a node that does not exist or
/// is not a joint of a skin; at `….humanBones` for a required bone left
/// out.
fn by_vrm(glb: &Glb<'_>, builtin: &Skeleton) -> Result<Found, Problem> {
    let ext = glb.doc.get("extensions");
    let v1 = ext.and_then(|e| e.get("VRMC_vrm"));
    let v0 = ext.and_then(|e| e.get("VRM"));
    // Bone name → (node, the path that names it).
    let mut named: BTreeMap<String, (Value, String)> = BTreeMap::new();
    let base;
    if let Some(v1) = v1 {
        base = "extensions.VRMC_vrm.humanoid.humanBones".to_owned();
        let bones = v1.get("humanoid").and_then(|h| h.get("humanBones"));
        let bones = bones
            .and_then(Value::as_object)
            .ok_or_else(|| bad(&base, "must be an object {boneName: {node}} (VRM 1.0)"))?;
        for (name, b) in bones {
            let path = format!("{base}.{name}");
            let node = b.get("node").cloned().ok_or_else(|| bad(&path, "needs its node: {\"node\": index}"))?;
            named.insert(name.clone(), (node, format!("{path}.node")));
        }
    } else if let Some(v0) = v0 {
        base = "extensions.VRM.humanoid.humanBones".to_owned();
        let bones = v0.get("humanoid").and_then(|h| h.get("humanBones"));
        let bones =
            bones.and_then(Value::as_array).ok_or_else(|| bad(&base, "must be an array of {bone, node} (VRM 0.x)"))?;
        for (k, b) in bones.iter().enumerate() {
            let path = format!("{base}[{k}]");
            let name = b
                .get("bone")
                .and_then(Value::as_str)
                .ok_or_else(|| bad(format!("{path}.bone"), "must be a bone name"))?;
            let node =
                b.get("node").cloned().ok_or_else(|| bad(format!("{path}.node"), "missing: the bone's node index"))?;
            if named.insert(name.to_owned(), (node, format!("{path}.node"))).is_some() {
                return Err(bad(format!("{path}.bone"), format!("'{name}' is named twice")));
            }
        }
    } else {
        return Err(bad(
            "extensions",
            "the vrm map reads a VRM avatar's humanoid extension (extensions.VRMC_vrm or extensions.VRM); the file has neither: name the bones with another map",
        ));
    }
    let joints = skin_joints(glb);
    let node_of = |name: &str| -> Result<Option<(usize, String)>, Problem> {
        let Some((node, path)) = named.get(name) else { return Ok(None) };
        let n = node
            .as_u64()
            .and_then(|n| usize::try_from(n).ok())
            .ok_or_else(|| bad(path, format!("must be a node index, got {node}")))?;
        if n >= glb.gltf.nodes.len() {
            return Err(bad(path, format!("no node {n}: the file has {}", glb.gltf.nodes.len())));
        }
        if !joints.contains(&n) {
            return Err(bad(path, format!("node {n} ('{}') is not a joint of any skin", node_name(glb, n))));
        }
        Ok(Some((n, path.clone())))
    };
    let mut e = Errors::default();
    let root = node_of(&vrm_name(HUMANOID_ROOT))?;
    if root.is_none() {
        e.push(&base, format!("the avatar names no '{}' bone", vrm_name(HUMANOID_ROOT)));
    }
    let mut bones = BTreeMap::new();
    let mut paths = BTreeMap::new();
    for (joint, names) in HUMANOID {
        let j = builtin.joint_index(joint).ok_or_else(Problem::internal)?;
        let vrm: Vec<String> = names.iter().map(|n| vrm_name(n)).collect();
        let mut found = None;
        for n in &vrm {
            if let Some(f) = node_of(n)? {
                found = Some(f);
                break;
            }
        }
        match found {
            Some((n, path)) => {
                bones.insert(j, n);
                paths.insert(j, path);
            }
            None if REQUIRED.contains(&joint) => {
                let quoted: Vec<String> = vrm.iter().map(|n| format!("'{n}'")).collect();
                e.push(&base, format!("the avatar names no {} bone, which '{joint}' needs", quoted.join(" or ")))
            }
            None => {}
        }
    }
    e.finish().map_err(Problem::from)?;
    let (root, root_path) = root.unwrap_or((0, base));
    bones.insert(builtin.root(), root);
    paths.insert(builtin.root(), root_path);
    Ok(Found { root, bones, paths })
}
