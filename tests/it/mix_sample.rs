//! A fixed sample of the load test's mix (every eighth of its 512 scenes,
//! `loadtest/gen_scenes.py`: random arm motions, every obstacle shape, one
//! to four obstacles, distractors), each with what the planner concluded
//! when it was taken. A change to the search may improve any of them but
//! must not make one worse: a scene that planned `collision_free` stays
//! so, and none takes more corrections or leaves more contacts unresolved.
//! The Cy-like scenes alone did not catch a change that turned two of
//! these `unresolved` (BENCHMARKS.md, fifth session).

use crate::support::plan_json;
use serde_json::Value;

#[test]
fn no_scene_of_the_mix_sample_plans_worse_than_when_it_was_taken() {
    let path = format!("{}/tests/data/mix_sample.json", env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let rows: Vec<Value> = serde_json::from_str(&text).expect("the sample reads");
    assert_eq!(rows.len(), 64);
    let count = |v: &Value, key: &str| v[key].as_array().map_or(0, Vec::len);
    let mut worse = Vec::new();
    for row in &rows {
        let (name, expect) = (row["name"].as_str().expect("a name"), &row["expect"]);
        let plan = plan_json(&row["request"].to_string());
        let (status, corrections, unresolved) =
            (plan["status"].as_str().unwrap_or(""), count(&plan, "corrections"), count(&plan, "unresolved"));
        let was_clear = expect["status"] == "collision_free";
        let n = |key: &str| expect[key].as_u64().expect("a count") as usize;
        if (was_clear && status != "collision_free")
            || unresolved > n("unresolved")
            || (was_clear && corrections > n("corrections"))
        {
            worse.push(format!(
                "{name}: {status}, {corrections} corrections, {unresolved} unresolved (was {}, {}, {})",
                expect["status"],
                n("corrections"),
                n("unresolved")
            ));
        }
    }
    assert!(worse.is_empty(), "planned worse than when taken:\n{}", worse.join("\n"));
}
