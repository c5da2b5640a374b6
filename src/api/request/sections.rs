//! A plan request read one top-level field at a time, for the answer to a
//! request whose whole reading failed: each field's own first shape
//! mistake, and the fields that did read, so that their rules can be
//! checked too and one answer lists every mistake it can find
//! (docs/contract.md §6, "Every mistake in one answer").

use super::parse::shape_problem;
use super::{obstacles, KeyframeSpec, OptionsSpec, PlanRequest, SkeletonRef};
use crate::api::convention::Convention;
use crate::core::error::FieldError;
use serde::de::DeserializeOwned;
use serde_json::value::RawValue;
use std::collections::BTreeMap;

/// Which of a request's fields did not read (each stands in the request
/// as its default: no keyframes, no obstacles, default options).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Broken {
    /// `skeleton`: the keyframes' poses cannot be checked without it.
    pub skeleton: bool,
    /// `keyframes`.
    pub keyframes: bool,
    /// `obstacles`.
    pub obstacles: bool,
    /// `options`: the keyframes' angles are then not held to the limits
    /// (whether they would be clamped is not known).
    pub options: bool,
    /// `convention`: every number's unit is then unknown, and nothing
    /// else is checked.
    pub convention: bool,
}

impl Broken {
    /// Whether any field did not read.
    pub fn any(&self) -> bool {
        *self != Broken::default()
    }
}

/// A request read field by field: what read, which did not, and the first
/// shape mistake of each that did not (paths from the body's root).
#[derive(Debug)]
pub struct Sections {
    /// The fields that read; the others at their defaults.
    pub request: PlanRequest,
    /// Which did not.
    pub broken: Broken,
    /// Their mistakes, in the fields' order.
    pub errors: Vec<FieldError>,
}

/// Reads `body` (JSON whose syntax is known to be sound) one top-level field
/// at a time. `None` when it is not an object of raw fields at all.
pub fn plan_sections(body: &[u8]) -> Option<Sections> {
    let fields: BTreeMap<String, &RawValue> = serde_json::from_slice(body).ok()?;
    let get = |name: &str| fields.get(name).copied();
    let mut broken = Broken::default();
    let mut errors = Vec::new();
    let skeleton: Option<SkeletonRef> = field(get("skeleton"), "skeleton", &mut broken.skeleton, &mut errors);
    let keyframes: Option<Vec<KeyframeSpec>> = field(get("keyframes"), "keyframes", &mut broken.keyframes, &mut errors);
    let obstacles = match get("obstacles") {
        None => Some(Vec::new()),
        Some(raw) => {
            let mut track = serde_path_to_error::Track::new();
            let de = &mut serde_json::Deserializer::from_str(raw.get());
            match obstacles::read(serde_path_to_error::Deserializer::new(de, &mut track)) {
                Ok(v) => Some(v),
                Err(e) => {
                    broken.obstacles = true;
                    errors.extend(
                        shape_problem(&prefixed("obstacles", &track.path().to_string()), &e.to_string()).errors,
                    );
                    None
                }
            }
        }
    };
    let options: Option<OptionsSpec> = field(get("options"), "options", &mut broken.options, &mut errors);
    let convention: Option<Convention> = field(get("convention"), "convention", &mut broken.convention, &mut errors);
    // A missing `keyframes` is a mistake of the whole request's reading.
    broken.keyframes |= keyframes.is_none();
    let request = PlanRequest {
        skeleton,
        keyframes: keyframes.unwrap_or_default(),
        obstacles: obstacles.unwrap_or_default(),
        options,
        convention,
    };
    Some(Sections { request, broken, errors })
}

/// Field `name` read from `raw` (absent: `None`, not broken); on a shape
/// mistake `broken` is set and the mistake recorded.
fn field<T: DeserializeOwned>(
    raw: Option<&RawValue>,
    name: &str,
    broken: &mut bool,
    errors: &mut Vec<FieldError>,
) -> Option<T> {
    let Some(raw) = raw else {
        *broken = false;
        return None;
    };
    let de = &mut serde_json::Deserializer::from_str(raw.get());
    match serde_path_to_error::deserialize::<_, T>(de) {
        Ok(v) => Some(v),
        Err(e) => {
            *broken = true;
            errors.extend(shape_problem(&prefixed(name, &e.path().to_string()), &e.inner().to_string()).errors);
            None
        }
    }
}

/// `name` followed by a path relative to its value (`.` for the value itself).
fn prefixed(name: &str, path: &str) -> String {
    match path {
        "" | "." => name.to_string(),
        p if p.starts_with('[') => format!("{name}{p}"),
        p => format!("{name}.{p}"),
    }
}
