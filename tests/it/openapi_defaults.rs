//! openapi.yaml as client generators read it. A schema `default` is
//! mistranslated by the common ones: openapi-python-client fills every
//! defaulted field of a model it builds and sends it, any generator sends
//! a defaulted query parameter on every call, and openapi-typescript 7
//! makes a defaulted request field required. So:
//!
//! - no schema and no parameter has a `default`; what the service assumes
//!   for a field left out is its `x-when-absent` (and in its description);
//! - every field of a request, sent with its `x-when-absent` value, gives
//!   the answer the service gives without it, in metres (`gltf`) and in
//!   centimetres (`unreal`, where a length's value when absent is not the
//!   metre one: lengths have no `x-when-absent`);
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
fn no_schema_or_parameter_has_a_default() {
    let d = doc();
    let mut all = Vec::new();
    objects(&d, String::new(), &mut all);
    // Examples are values, not schemas: a field of one may be named `default`.
    let offenders: Vec<String> = all
        .iter()
        .filter(|(at, m)| m.contains_key("default") && !at.contains("/examples/") && !at.contains("/example/"))
        .map(|(at, _)| at.clone())
        .collect();
    assert!(offenders.is_empty(), "a `default` generated clients send or require (write x-when-absent): {offenders:?}");
    let absent = all.iter().filter(|(_, m)| m.contains_key("x-when-absent")).count();
    assert!(absent >= 10, "the values assumed when absent are stated: {absent}");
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

/// `v` with every absent property of `schema` that has an `x-when-absent`
/// filled in with it, down through the properties present that are
/// objects; the names filled.
fn fill_when_absent(d: &Value, schema: &Value, v: &mut Value, at: &str, filled: &mut Vec<String>) {
    let schema = resolve(d, schema);
    let (Some(props), Some(obj)) = (schema.get("properties").and_then(Value::as_object), v.as_object_mut()) else {
        return;
    };
    for (name, p) in props {
        let p = resolve(d, p);
        match obj.get_mut(name) {
            Some(x) if x.is_object() => fill_when_absent(d, p, x, &format!("{at}.{name}"), filled),
            Some(_) => {}
            None => {
                if let Some(def) = p.get("x-when-absent") {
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

/// The answer to `request` is the same with its `x-when-absent` values sent.
fn same_when_sent(
    d: &Value,
    what: &str,
    request: Value,
    schema: &Value,
    answer: impl Fn(&Value) -> Value,
) -> Vec<String> {
    let mut sent = request.clone();
    let mut filled = Vec::new();
    fill_when_absent(d, schema, &mut sent, "$", &mut filled);
    assert!(!filled.is_empty(), "{what}: no x-when-absent to send");
    if answer(&request) == answer(&sent) {
        return Vec::new();
    }
    // Name the culprits, one value at a time.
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
fn every_value_when_absent_sent_means_what_leaving_it_out_means() {
    let d = doc();
    let plan = schema(&d, "PlanRequest");
    let answer = |r: &Value| plan_json(&serde_json::to_string(r).unwrap());
    let mut differ = Vec::new();

    // Metres: Cy as it ships, with an empty options object to fill.
    let mut cy = example_value("cy_right");
    cy.as_object_mut().unwrap().insert("options".into(), Value::Object(Map::new()));
    differ.extend(same_when_sent(&d, "cy_right", cy, &plan, answer));

    // Centimetres: the engine scene under `unreal`, its lengths left out.
    let mut unreal = engine_scene();
    let options = unreal["options"].as_object_mut().unwrap();
    options.remove("clearance");
    differ.extend(same_when_sent(&d, "unreal engine scene", unreal, &plan, answer));

    // A BVH import without the root (nothing that only goes with the root may have a value when absent).
    let clip = std::fs::read_to_string(format!("{}/tests/data/mixamo_reach.bvh", env!("CARGO_MANIFEST_DIR"))).unwrap();
    let import = serde_json::json!({ "bvh": clip, "map": "mixamo", "times": [0, 0.5] });
    let imported = |r: &Value| match Engine::default().import_bvh_bytes(&serde_json::to_vec(r).unwrap()) {
        Ok(a) => serde_json::to_value(a).unwrap(),
        Err(p) => serde_json::json!({ "refused": serde_json::to_value(p).unwrap() }),
    };
    differ.extend(same_when_sent(&d, "import without root", import, &schema(&d, "ImportBvhRequest"), imported));

    assert!(
        differ.is_empty(),
        "x-when-absent values that do not mean what leaving the field out means:\n  {}",
        differ.join("\n  ")
    );
}
