//! The request shapes of the JSON contract (docs/contract.md §2) and how raw
//! bytes become them, with the JSON path and a plain reason on every error.
//!
//! Bytes are read twice (module `parse`). The first pass only checks that the
//! body is JSON (any syntax error or truncation, wherever it is, is a 400)
//! and a JSON object; the second reads the shapes through
//! `serde_path_to_error`, so every shape mistake is a 422 naming its field.
//! Where a field may take more than one shape (a skeleton by name or
//! inline, an obstacle's geometry: module `obstacles`), the reader looks at the
//! JSON type or the `type` tag and reads the rest in place, never by trying
//! each shape in turn: a mistake deep inside an inline skeleton keeps its
//! full path. Reasons are serde's messages in the words of JSON (`an
//! array`, `a number`), never the names of the Rust types behind them.

mod obstacles;
mod parse;
pub mod scan;
pub mod sections;
mod world;

pub use parse::{from_value, parse_batch, parse_item, parse_json, parse_json_within};

use crate::api::convention::Convention;
use crate::core::collision::ObstacleSpec;
use crate::core::skeleton::SkeletonSpec;
use serde::de::value::MapAccessDeserializer;
use serde::de::{self, Deserializer, MapAccess, Visitor};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt;

// ---------------------------------------------------------------------------
// Request shapes
// ---------------------------------------------------------------------------

/// `POST /v1/plan` body.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, expecting = "a plan request object")]
pub struct PlanRequest {
    /// A built-in name or a full skeleton; `adult-50th` when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skeleton: Option<SkeletonRef>,
    /// At least two keyframes, times strictly increasing.
    pub keyframes: Vec<KeyframeSpec>,
    /// The obstacle scene.
    #[serde(default, deserialize_with = "obstacles::read")]
    pub obstacles: Vec<ObstacleSpec>,
    /// Planner options.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub options: Option<OptionsSpec>,
    /// The client's axes and units for every world-space number (obstacles,
    /// roots, clearance, proximity, distances in the answer); `gltf` when
    /// absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub convention: Option<Convention>,
}

/// A skeleton by name or inline.
///
/// Written as the bare string or object; read by looking at the JSON type
/// (a string is a name, an object a skeleton read in place).
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
pub enum SkeletonRef {
    /// A built-in skeleton's name.
    Name(String),
    /// A full skeleton object.
    Inline(Box<SkeletonSpec>),
}

impl<'de> Deserialize<'de> for SkeletonRef {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct NameOrSkeleton;

        impl<'de> Visitor<'de> for NameOrSkeleton {
            type Value = SkeletonRef;

            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a built-in skeleton's name (a string) or a skeleton object")
            }

            fn visit_str<E: de::Error>(self, v: &str) -> Result<SkeletonRef, E> {
                Ok(SkeletonRef::Name(v.to_string()))
            }

            fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<SkeletonRef, A::Error> {
                // Read from the same map: errors inside keep their paths
                // (`skeleton.limbs[3].mas`).
                let spec = SkeletonSpec::deserialize(MapAccessDeserializer::new(map))?;
                Ok(SkeletonRef::Inline(Box::new(spec)))
            }
        }

        d.deserialize_any(NameOrSkeleton)
    }
}

/// A keyframe in JSON form: angles in degrees, one array per joint.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, expecting = "a keyframe object")]
pub struct KeyframeSpec {
    /// Seconds.
    pub time: f64,
    /// `{ joint: [angle per DOF] }`; missing joints are at rest.
    pub pose: BTreeMap<String, Vec<f64>>,
    /// Where the figure stands at this keyframe; every keyframe gives one
    /// or none does (the figure then stands at the world origin).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub root: Option<RootSpec>,
}

/// The figure's root transform in JSON form: the world pose of its own
/// frame (the root joint's parent), in the request's convention.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, expecting = "a root object {position, rotation}")]
pub struct RootSpec {
    /// World position, in the convention's unit (metres, or centimetres for `unreal`).
    pub position: [f64; 3],
    /// Orientation quaternion `[x, y, z, w]`; identity when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotation: Option<[f64; 4]>,
}

/// Planner options in JSON form (docs/contract.md §2); every field optional.
/// An absent field takes its value from [`crate::core::scene::Options::default`].
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields, expecting = "an options object")]
pub struct OptionsSpec {
    /// Samples over the animation.
    pub frames: Option<usize>,
    /// Metres.
    pub clearance: Option<f64>,
    /// Metres.
    pub proximity: Option<f64>,
    /// Degrees; absent = the most stable candidate.
    pub divergence_limit_deg: Option<f64>,
    /// Most keyframes the planner may insert.
    pub max_keyframes_inserted: Option<usize>,
    /// Check arm limbs against the rest of the body.
    pub self_collision: Option<bool>,
    /// 0..1.
    pub caution: Option<f64>,
    /// Milliseconds, capped by the server's limit.
    pub deadline_ms: Option<u64>,
    /// Return the sampled frames.
    pub include_frames: Option<bool>,
    /// Return every candidate's diagnostics.
    pub include_candidates: Option<bool>,
    /// Frames per second at which the answer's `frames` bake the final motion.
    pub output_rate_hz: Option<f64>,
    /// Clamp input angles beyond a DOF's limits (with a warning) instead of rejecting them.
    pub clamp_to_limits: Option<bool>,
    /// Add the world positions of the joints and task points to every
    /// keyframe and frame of the answer, in the request's convention.
    pub include_positions: Option<bool>,
}

/// `POST /v1/mobility` body.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields, expecting = "a mobility request object")]
pub struct MobilityRequest {
    /// Skeleton (default `adult-50th`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skeleton: Option<SkeletonRef>,
    /// Pose, degrees.
    #[serde(default)]
    pub pose: BTreeMap<String, Vec<f64>>,
    /// Arm name.
    pub arm: String,
    /// `hand` or `elbow`.
    pub point: String,
    /// The axes and unit of the answer's world-space numbers (positions,
    /// Jacobian, vectors); `gltf` when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub convention: Option<Convention>,
}

/// `POST /v1/plan/batch` body.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a batch request object")]
pub struct BatchRequest {
    /// Plan requests, kept as raw JSON so each is validated on its own:
    /// one bad scene does not fail the others.
    pub requests: Vec<serde_json::Value>,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `(status, path, reason)` of a plan request body's problem.
    pub(super) fn plan(body: &str) -> (u16, String, String) {
        let p = parse_json::<PlanRequest>(body.as_bytes()).unwrap_err();
        match p.errors.first() {
            Some(e) => (p.status, e.path.clone(), e.reason.clone()),
            None => (p.status, String::new(), p.detail),
        }
    }

    /// Two empty keyframes, to complete a body.
    pub(super) const KF: &str = r#""keyframes":[{"time":0,"pose":{}},{"time":1,"pose":{}}]"#;

    #[test]
    fn an_inline_skeleton_keeps_every_path() {
        let mut sk: serde_json::Value =
            serde_json::to_value(crate::core::skeleton::builtin_spec("adult-50th").unwrap()).unwrap();
        let limb = sk["limbs"][3].as_object_mut().unwrap();
        let mass = limb.remove("mass").unwrap();
        limb.insert("mas".into(), mass);
        let body = format!(r#"{{{KF},"skeleton":{sk}}}"#);
        let (status, path, reason) = plan(&body);
        assert_eq!((status, path.as_str()), (422, "skeleton.limbs[3].mas"));
        assert!(reason.starts_with("unknown field `mas`, expected one of `name`, `joint`, "), "{reason}");
    }

    #[test]
    fn a_skeleton_is_a_name_or_an_object() {
        let (status, path, reason) = plan(&format!(r#"{{{KF},"skeleton":[1]}}"#));
        assert_eq!((status, path.as_str()), (422, "skeleton"));
        assert_eq!(reason, "invalid type: array, expected a built-in skeleton's name (a string) or a skeleton object");
        let r: PlanRequest = parse_json(format!(r#"{{{KF},"skeleton":"adult-50th"}}"#).as_bytes()).unwrap();
        assert!(matches!(r.skeleton, Some(SkeletonRef::Name(n)) if n == "adult-50th"));
        let (status, path, reason) = plan(&format!(r#"{{{KF},"skeleton":null}}"#));
        assert_eq!((status, path.as_str()), (422, "skeleton"));
        assert_eq!(reason, "null is not allowed here: leave the field out to take its default");
    }
}
