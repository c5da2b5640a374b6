//! Bone maps: how a clip's bones drive a skeleton's joints, built in
//! (CMU, Mixamo) or given in full (see the parent module).

use serde::de::{self, value::MapAccessDeserializer, Deserializer, MapAccess, Visitor};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;

/// Names of the built-in bone maps (onto `adult-50th`).
pub const BUILTIN_MAPS: [&str; 2] = ["cmu", "mixamo"];

/// How a clip's bones drive a skeleton's joints (the JSON form of a custom
/// map).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoneMap {
    /// The clip's root bone (its motion is dropped); default `Hips`.
    #[serde(default = "default_root")]
    pub root: String,
    /// Target joint → source bone.
    pub bones: BTreeMap<String, String>,
    /// The target's angles (degrees, per joint, one per DOF) that put it in
    /// the clip's rest pose: the T-pose offset. Joints left out are at 0.
    #[serde(default)]
    pub rest_pose: BTreeMap<String, Vec<f64>>,
    /// Rotation `[x, y, z, w]` from the clip's frame to viapoint's (+Y up,
    /// facing +Z, +X the figure's left); identity when the clip already
    /// faces +Z with +Y up, as CMU and Mixamo files do.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source_rotation: Option<[f64; 4]>,
}

fn default_root() -> String {
    "Hips".to_owned()
}

/// A built-in map by name: CMU and Mixamo share their limb bone names
/// (Mixamo's `mixamorig:` prefix is ignored by the lookup) and differ in
/// the spine: the chest is `Spine1` in CMU files, `Spine2` in Mixamo's.
pub fn builtin_map(name: &str) -> Option<BoneMap> {
    let chest = match name {
        "cmu" => "Spine1",
        "mixamo" => "Spine2",
        _ => return None,
    };
    let bones = [
        ("thorax", chest),
        ("neck", "Head"),
        ("r_shoulder", "RightArm"),
        ("r_elbow", "RightForeArm"),
        ("r_wrist", "RightHand"),
        ("l_shoulder", "LeftArm"),
        ("l_elbow", "LeftForeArm"),
        ("l_wrist", "LeftHand"),
        ("r_hip", "RightUpLeg"),
        ("r_knee", "RightLeg"),
        ("r_ankle", "RightFoot"),
        ("l_hip", "LeftUpLeg"),
        ("l_knee", "LeftLeg"),
        ("l_ankle", "LeftFoot"),
    ];
    Some(BoneMap {
        root: "Hips".to_owned(),
        bones: bones.iter().map(|(t, s)| (t.to_string(), s.to_string())).collect(),
        // Both arms raised sideways to the horizontal: abduction 90°.
        rest_pose: [("r_shoulder", vec![0.0, 90.0, 0.0]), ("l_shoulder", vec![0.0, 90.0, 0.0])]
            .into_iter()
            .map(|(j, a)| (j.to_owned(), a))
            .collect(),
        source_rotation: None,
    })
}

/// A bone map by built-in name or in full, as `POST /v1/import/bvh` takes it.
///
/// Read by looking at the JSON type, as a skeleton reference is: a string
/// is a built-in map's name, an object a map read in place (so its errors
/// keep their paths, `map.bones.r_elbow`).
#[derive(Debug, Clone, PartialEq)]
pub enum MapRef {
    /// `cmu` or `mixamo`.
    Name(String),
    /// A custom map.
    Custom(BoneMap),
}

impl<'de> Deserialize<'de> for MapRef {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct NameOrMap;

        impl<'de> Visitor<'de> for NameOrMap {
            type Value = MapRef;

            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a built-in map's name (\"cmu\" or \"mixamo\") or a bone map object")
            }

            fn visit_str<E: de::Error>(self, v: &str) -> Result<MapRef, E> {
                Ok(MapRef::Name(v.to_string()))
            }

            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<MapRef, A::Error> {
                BoneMap::deserialize(MapAccessDeserializer::new(map)).map(MapRef::Custom)
            }
        }

        d.deserialize_any(NameOrMap)
    }
}
