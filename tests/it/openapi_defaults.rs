//! openapi.yaml as client generators read it: a schema `default` is what
//! the service assumes when a field is absent, and generated clients send
//! it (openapi-python-client fills every defaulted field of a model it
//! builds; any generator sends a defaulted query parameter). So:
//!
//! - no parameter has a `default` (a client would send it on every call,
//!   also where the service refuses it);
//! - every defaulted field of a request, sent with its default, gives the
//!   answer the service gives without it, in metres (`gltf`) and in
//!   centimetres (`unreal`, where a length's default is not the metre value);
//! - every `const` is a string: generators write `const: true` as code that
//!   does not parse (openapi-python-client 0.29's `if extra != Trueand …`).
//!
//! `.ci/openapi-client` runs the generated Python and TypeScript clients
//! themselves against the service.

use crate::support::{engine_scene, example_value, plan_json};
use serde_json::{Map, Value};
use viapoint::api::Engine;

const OPENAPI_YAML: &str = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/openapi.yaml"));

fn doc() -> Value {
    serde_norway::from_str(OPENAPI_YAML).expect("valid YAML")
}

/// Every object of the document under `v`, with its JSON pointer.
fn objects<'a>(v: &'a Value, at: String, out: &mut Vec<(String, &'a Map<String, Value>)>) {
    match v {
        Value::Object(m) => {
            out.push((at.clone(), m));
            for (k, x) in m {
                objects(x, format!("{at}/{k}"), out);
            }
        }
        Value::Array(a) => a.iter().enumerate().for_each(|(i, x)| objects(x, format!("{at}/{i}"), out)),
        _ => {}
    }
}

#[test]
fn no_parameter_has_a_default() {
    let d = doc();
    let mut all = Vec::new();
    objects(&d, String::new(), &mut all);
    // A parameter object: `in` and `name` (in paths or components.parameters).
    let offenders: Vec<String> = all
        .iter()
        .filter(|(_, m)| m.contains_key("in") && m.contains_key("name"))
        .filter(|(_, m)| m.get("schema").and_then(|s| s.get("default")).is_some() || m.contains_key("default"))
        .map(|(at, m)| format!("{at} ({})", m["name"]))
        .collect();
    assert!(offenders.is_empty(), "parameters with a default a client would send on every request: {offenders:?}");
}

#[test]
fn every_const_is_a_string() {
    let d = doc();
    let mut all = Vec::new();
    objects(&d, String::new(), &mut all);
    let offenders: Vec<String> = all
        .iter()
        .filter(|(at, _)| !at.contains("/examples/") && !at.contains("/example/"))
        .filter_map(|(at, m)| m.get("const").filter(|c| !c.is_string()).map(|c| format!("{at}: const {c}")))
        .collect();
    assert!(offenders.is_empty(), "write these as their type (a boolean, an enum): {offenders:?}");
}

/// The schema at a `$ref` (or the schema itself).
fn resolve<'a>(d: &'a Value, s: &'a Value) -> &'a Value {
    match s.get("$ref").and_then(Value::as_str) {
        Some(r) => d.pointer(r.trim_start_matches('#')).unwrap_or_else(|| panic!("no {r}")),
        None => s,
    }
}

/// `v` with every absent defaulted property of `schema` filled in, down
/// through the properties present that are objects; the names filled.
fn fill_defaults(d: &Value, schema: &Value, v: &mut Value, at: &str, filled: &mut Vec<String>) {
    let schema = resolve(d, schema);
    let (Some(props), Some(obj)) = (schema.get("properties").and_then(Value::as_object), v.as_object_mut()) else {
        return;
    };
    for (name, p) in props {
        let p = resolve(d, p);
        match obj.get_mut(name) {
            Some(x) if x.is_object() => fill_defaults(d, p, x, &format!("{at}.{name}"), filled),
            Some(_) => {}
            None => {
                if let Some(def) = p.get("default") {
                    obj.insert(name.clone(), def.clone());
                    filled.push(format!("{at}.{name} = {def}"));
                }
            }
        }
    }
}

fn schema(d: &Value, name: &str) -> Value {
    d["components"]["schemas"][name].clone()
}

/// The answer to `request` with and without its defaults sent is the same.
fn same_with_defaults(
    d: &Value,
    what: &str,
    request: Value,
    schema: &Value,
    answer: impl Fn(&Value) -> Value,
) -> Vec<String> {
    let mut sent = request.clone();
    let mut filled = Vec::new();
    fill_defaults(d, schema, &mut sent, "$", &mut filled);
    assert!(!filled.is_empty(), "{what}: no default to send");
    if answer(&request) == answer(&sent) {
        return Vec::new();
    }
    // Name the culprits, one default at a time.
    let mut differ = Vec::new();
    for f in &filled {
        let (path, value) = f.split_once(" = ").unwrap();
        let mut one = request.clone();
        let mut node = &mut one;
        let keys: Vec<&str> = path.trim_start_matches("$.").split('.').collect();
        for k in &keys[..keys.len() - 1] {
            node = node.as_object_mut().unwrap().entry(*k).or_insert_with(|| Value::Object(Map::new()));
        }
        node[keys[keys.len() - 1]] = serde_json::from_str(value).unwrap();
        if answer(&request) != answer(&one) {
            differ.push(format!("{what}: sending {f} changes the answer"));
        }
    }
    differ
}

#[test]
fn every_request_default_sent_means_what_its_absence_means() {
    let d = doc();
    let plan = schema(&d, "PlanRequest");
    let answer = |r: &Value| plan_json(&serde_json::to_string(r).unwrap());
    let mut differ = Vec::new();

    // Metres: Cy as it ships, with an empty options object to fill.
    let mut cy = example_value("cy_right");
    cy.as_object_mut().unwrap().insert("options".into(), Value::Object(Map::new()));
    differ.extend(same_with_defaults(&d, "cy_right", cy, &plan, answer));

    // Centimetres: the engine scene under `unreal`, its lengths left to their defaults.
    let mut unreal = engine_scene();
    let options = unreal["options"].as_object_mut().unwrap();
    options.remove("clearance");
    differ.extend(same_with_defaults(&d, "unreal engine scene", unreal, &plan, answer));

    // A BVH import without the root (nothing that only goes with the root may have a default).
    let clip = std::fs::read_to_string(format!("{}/tests/data/mixamo_reach.bvh", env!("CARGO_MANIFEST_DIR"))).unwrap();
    let import = serde_json::json!({ "bvh": clip, "map": "mixamo", "times": [0, 0.5] });
    let imported = |r: &Value| match Engine::default().import_bvh_bytes(&serde_json::to_vec(r).unwrap()) {
        Ok(a) => serde_json::to_value(a).unwrap(),
        Err(p) => serde_json::json!({ "refused": serde_json::to_value(p).unwrap() }),
    };
    differ.extend(same_with_defaults(&d, "import without root", import, &schema(&d, "ImportBvhRequest"), imported));

    assert!(differ.is_empty(), "defaults that do not mean what their absence means:\n  {}", differ.join("\n  "));
}
