//! The JSON form of a skeleton (docs/contract.md §2), read and written with serde.
//!
//! Every struct refuses unknown fields, so a misspelt field (`mas` for
//! `mass`) is reported at its own path with the fields that exist. The one
//! choice of shapes, a limb's inertia, is read by looking at the JSON type
//! (a string is a model, an array a tensor) rather than by trying each
//! shape in turn, so a mistake inside a tensor keeps its path.

use serde::de::value::SeqAccessDeserializer;
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::{Deserialize, Serialize};
use std::fmt;

/// A skeleton as clients send and receive it (docs/contract.md §2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a skeleton object")]
pub struct SkeletonSpec {
    /// Skeleton name.
    pub name: String,
    /// Free text: sources of the numbers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
    /// Joints; parents may be declared after their children.
    pub joints: Vec<JointSpec>,
    /// Rigid limbs, each carried by one joint.
    pub limbs: Vec<LimbSpec>,
    /// Arms: the chains the planner corrects.
    #[serde(default)]
    pub arms: Vec<ArmSpec>,
}

/// A joint in JSON form.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a joint object")]
pub struct JointSpec {
    /// Unique joint name.
    pub name: String,
    /// Parent joint name; `null` for the root.
    pub parent: Option<String>,
    /// Origin in the parent's frame at rest, metres.
    pub offset: [f64; 3],
    /// Rotational DOFs, applied in this order.
    #[serde(default)]
    pub dofs: Vec<DofSpec>,
    /// Free text: sources of the numbers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// A rotational degree of freedom in JSON form; limits in degrees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a DOF object")]
pub struct DofSpec {
    /// Name, unique within the joint (e.g. `flexion`).
    pub name: String,
    /// Rotation axis in the joint frame (normalised on input).
    pub axis: [f64; 3],
    /// Lower limit, degrees.
    pub min: f64,
    /// Upper limit, degrees.
    pub max: f64,
}

/// A limb in JSON form.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a limb object")]
pub struct LimbSpec {
    /// Unique limb name.
    pub name: String,
    /// The joint that carries it.
    pub joint: String,
    /// Segment start in the joint frame, metres.
    pub start: [f64; 3],
    /// Segment end in the joint frame, metres.
    pub end: [f64; 3],
    /// Collision capsule radius, metres.
    pub radius: f64,
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass as a fraction from start to end.
    pub com: f64,
    /// Inertia model about the centre of mass.
    #[serde(default = "InertiaSpec::rod")]
    pub inertia: InertiaSpec,
    /// Free text: sources of the numbers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// Inertia model of a limb: a named model or an explicit tensor.
///
/// Written as the bare string or array; read by [`InertiaSpec`]'s
/// `Deserialize`, which looks at the JSON type.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(untagged)]
pub enum InertiaSpec {
    /// `"rod"`, `"cylinder"` or `"point"`.
    Model(String),
    /// 3×3 tensor about the centre of mass, in the carrying joint's frame, kg·m².
    Tensor([[f64; 3]; 3]),
}

impl InertiaSpec {
    /// The default model: a thin uniform rod.
    pub(crate) fn rod() -> Self {
        InertiaSpec::Model("rod".into())
    }
}

/// What an inertia may be, for messages.
const INERTIA_EXPECTED: &str = "\"rod\", \"cylinder\", \"point\" or a 3x3 tensor (an array of 3 rows of 3 numbers)";

impl<'de> Deserialize<'de> for InertiaSpec {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct ModelOrTensor;

        impl<'de> Visitor<'de> for ModelOrTensor {
            type Value = InertiaSpec;

            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(INERTIA_EXPECTED)
            }

            fn visit_str<E: de::Error>(self, v: &str) -> Result<InertiaSpec, E> {
                // The model name is checked with the rest of the skeleton,
                // which lists the models.
                Ok(InertiaSpec::Model(v.to_string()))
            }

            fn visit_seq<A: SeqAccess<'de>>(self, seq: A) -> Result<InertiaSpec, A::Error> {
                // The rows are read from the same sequence, so an error in
                // one names its index (`inertia[1][2]`).
                <[[f64; 3]; 3]>::deserialize(SeqAccessDeserializer::new(seq)).map(InertiaSpec::Tensor)
            }
        }

        d.deserialize_any(ModelOrTensor)
    }
}

/// An arm in JSON form.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, expecting = "an arm object")]
pub struct ArmSpec {
    /// Arm name, e.g. `right`.
    pub name: String,
    /// Shoulder joint.
    pub shoulder: String,
    /// Elbow joint (its first DOF is the flexion the model uses).
    pub elbow: String,
    /// Wrist joint, optional.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wrist: Option<String>,
    /// Upper-arm limb.
    pub upper: String,
    /// Forearm limb.
    pub lower: String,
    /// Hand limb, optional.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hand: Option<String>,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn inertia(json: &str) -> Result<InertiaSpec, String> {
        let de = &mut serde_json::Deserializer::from_str(json);
        serde_path_to_error::deserialize(de).map_err(|e| format!("{}: {}", e.path(), e.inner()))
    }

    #[test]
    fn inertia_is_read_by_its_json_type() {
        assert_eq!(inertia(r#""cylinder""#), Ok(InertiaSpec::Model("cylinder".into())));
        let t = inertia("[[1,0,0],[0,2,0],[0,0,3]]").unwrap();
        assert_eq!(t, InertiaSpec::Tensor([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]]));
        // A mistake inside the tensor keeps its place.
        let e = inertia(r#"[[1,0,0],[0,"x",0],[0,0,3]]"#).unwrap_err();
        assert!(e.starts_with("[1][1]: invalid type: string \"x\""), "{e}");
        let e = inertia("[[1,0,0],[0,2]]").unwrap_err();
        assert!(e.starts_with("[1]: invalid length 2"), "{e}");
        // Neither a string nor an array: say what would do.
        let e = inertia("5").unwrap_err();
        assert!(e.contains(INERTIA_EXPECTED), "{e}");
    }

    #[test]
    fn inertia_is_written_bare() {
        assert_eq!(serde_json::to_string(&InertiaSpec::rod()).unwrap(), r#""rod""#);
        let t = InertiaSpec::Tensor([[1.0, 0.0, 0.0]; 3]);
        assert_eq!(serde_json::to_string(&t).unwrap(), "[[1.0,0.0,0.0],[1.0,0.0,0.0],[1.0,0.0,0.0]]");
    }

    #[test]
    fn a_misspelt_field_is_named_with_the_fields_that_exist() {
        let json = r#"{"name":"l","joint":"a","start":[0,0,0],"end":[0,1,0],"radius":0.1,"mas":1,"com":0.5}"#;
        let de = &mut serde_json::Deserializer::from_str(json);
        let e = serde_path_to_error::deserialize::<_, LimbSpec>(de).unwrap_err();
        assert_eq!(e.path().to_string(), "mas");
        assert!(e.inner().to_string().starts_with("unknown field `mas`, expected one of `name`, `joint`"), "{e}");
    }
}
