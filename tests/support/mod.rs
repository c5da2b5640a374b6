//! Helpers shared by the core-level suites: example loading and the plan
//! as JSON with its one wall-clock number zeroed.
#![allow(dead_code)] // each suite uses its own subset

use serde_json::Value;
use viapoint::api::Engine;

/// The text of `examples/NAME.json`.
pub fn example(name: &str) -> String {
    std::fs::read_to_string(format!("{}/examples/{name}.json", env!("CARGO_MANIFEST_DIR"))).expect("example exists")
}

/// Names of the plan requests in `examples/` (every file but the mobility
/// request), sorted.
pub fn example_names() -> Vec<String> {
    let dir = format!("{}/examples", env!("CARGO_MANIFEST_DIR"));
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("examples/ exists")
        .filter_map(|e| e.ok()?.file_name().into_string().ok())
        .filter_map(|f| f.strip_suffix(".json").map(str::to_owned))
        .filter(|n| !n.starts_with("mobility"))
        .collect();
    names.sort();
    names
}

/// The plan of a request body as JSON, `stats.elapsed_ms` zeroed.
pub fn plan_json(body: &str) -> Value {
    let p = Engine::default().plan_bytes(body.as_bytes()).expect("valid request");
    let mut v = serde_json::to_value(p).expect("serialises");
    v["stats"]["elapsed_ms"] = Value::from(0.0);
    v
}

/// The plan of `examples/NAME.json`, pretty-printed with a final newline.
pub fn plan_text(name: &str) -> String {
    let mut s = serde_json::to_string_pretty(&plan_json(&example(name))).expect("serialises");
    s.push('\n');
    s
}
