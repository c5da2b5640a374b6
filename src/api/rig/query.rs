//! What a rig request asks besides the file — the bone map, the animation,
//! the keyframe times, the rate of the corrected channels, the obstacles
//! by name — read from the text of a query parameter or a CLI flag, each
//! value checked and a mistake named by its parameter.

use super::glb::bad;
use super::OPTIONS_KEY;
use crate::api::import::{BoneMap, MapRef};
use crate::api::problem::Problem;
use crate::api::request::OptionsSpec;
use serde_json::{Map, Value};

/// What a rig request asks besides the file (query parameters of
/// `POST /v1/plan` with a glTF body, flags of the CLI).
#[derive(Debug, Clone, Default)]
pub struct RigQuery {
    /// The bone map: a built-in's name ([`super::RIG_MAPS`]) or a map object;
    /// default `adult-50th`'s own names.
    pub map: Option<MapRef>,
    /// The animation to plan, by name; default the file's first.
    pub animation: Option<String>,
    /// Keyframe times (seconds of the animation); default its own keyframe times.
    pub times: Option<Vec<f64>>,
    /// Sample rate of the corrected arm channels, Hz; default 30.
    pub rate_hz: Option<f64>,
    /// Mesh nodes to plan as obstacles, by name, besides those marked
    /// `"extras": {"viapoint": "obstacle"}`.
    pub obstacles: Option<Vec<String>>,
    /// Plan options given with the request (`?clearance=0.02`), each read
    /// by [`parse_option`]; over the file's `extras.viapoint_options`.
    pub options: Map<String, Value>,
}

/// The names of the plan options (the fields of a JSON request's
/// `options`), read from the contract's own type so the two cannot differ.
pub fn option_names() -> Vec<String> {
    match serde_json::to_value(OptionsSpec::default()) {
        Ok(Value::Object(m)) => m.keys().cloned().collect(),
        _ => Vec::new(),
    }
}

/// One plan option's value as text (`0.02`, `40`, `true`): a JSON number
/// or boolean, checked as the JSON request's option is once it is planned.
///
/// # Errors
/// 422 at `key` for a number that is not finite (`NaN`, `inf`, `1e999`)
/// or text that is neither a number nor `true`/`false`.
pub fn parse_option(key: &str, text: &str) -> Result<Value, Problem> {
    let t = text.trim();
    match t {
        "true" => return Ok(Value::Bool(true)),
        "false" => return Ok(Value::Bool(false)),
        _ => {}
    }
    if let Ok(n) = t.parse::<u64>() {
        return Ok(n.into());
    }
    if let Ok(n) = t.parse::<i64>() {
        return Ok(n.into());
    }
    match t.parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number)),
        Ok(_) => Err(bad(key, format!("must be a finite number, got '{t}'"))),
        Err(_) => Err(bad(key, format!("must be a number or true/false, got '{t}'"))),
    }
}

/// `problem` with the paths of the plan's options put back where the
/// client wrote them: `options.clearance` is the query parameter
/// `clearance` where the request gave it, else the file's
/// `extras.viapoint_options.clearance`.
pub fn options_at_their_source(problem: Problem, given: &Map<String, Value>) -> Problem {
    if problem.status != 422 || problem.errors.is_empty() {
        return problem;
    }
    let mut errors = problem.errors;
    for e in &mut errors {
        let Some(rest) = e.path.strip_prefix("options") else { continue };
        if !(rest.is_empty() || rest.starts_with('.') || rest.starts_with('[')) {
            continue;
        }
        let key = rest.trim_start_matches('.').split(['.', '[']).next().unwrap_or("");
        e.path = if !key.is_empty() && given.contains_key(key) {
            rest.trim_start_matches('.').to_owned()
        } else {
            format!("extras.{OPTIONS_KEY}{rest}")
        };
    }
    Problem::invalid(errors)
}

/// A bone map as text: a built-in map's name, or a map object in JSON
/// (as `?map=` and `--map` take it).
///
/// # Errors
/// 422 at `map` (with the path inside the object) for JSON that is not a
/// bone map.
pub fn parse_map(text: &str) -> Result<MapRef, Problem> {
    if !text.trim_start().starts_with('{') {
        return Ok(MapRef::Name(text.to_owned()));
    }
    let mut de = serde_json::Deserializer::from_str(text);
    serde_path_to_error::deserialize::<_, BoneMap>(&mut de).map(MapRef::Custom).map_err(|e| {
        let inner = e.path().to_string();
        let path = if inner == "." { "map".to_owned() } else { format!("map.{inner}") };
        bad(path, e.into_inner().to_string())
    })
}

/// Keyframe times as text, comma-separated seconds (as `?times=` and
/// `--times` take them); `path` names the parameter.
///
/// # Errors
/// 422 at `path[k]` for an entry that is not a finite number.
pub fn parse_times(text: &str, path: &str) -> Result<Vec<f64>, Problem> {
    text.split(',')
        .enumerate()
        .map(|(k, t)| {
            t.trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| bad(format!("{path}[{k}]"), format!("'{}' is not a number of seconds", t.trim())))
        })
        .collect()
}

/// Obstacle names as text, comma-separated (as `?obstacles=` and
/// `--obstacles` take them); `path` names the parameter.
///
/// # Errors
/// 422 at `path[k]` for an empty name.
pub fn parse_names(text: &str, path: &str) -> Result<Vec<String>, Problem> {
    text.split(',')
        .enumerate()
        .map(|(k, n)| {
            let n = n.trim();
            if n.is_empty() {
                Err(bad(format!("{path}[{k}]"), "an empty name: give the mesh nodes' names, comma-separated"))
            } else {
                Ok(n.to_owned())
            }
        })
        .collect()
}
