//! The docs say what the service does: the README's sample answer is the
//! golden answer of `examples/cy_right.json` (every number it quotes, at
//! the precision it quotes it), and docs/engines.md's Blender import is
//! the call CI's Blender check makes, character for character.
//!
//! The sample is read as JSON from the README's block after "A plan
//! answer, abridged:". Its abridgements are JSON too: a key `"…"` in an
//! object stands for fields left out (an object is always read as a part
//! of the golden one), an element `"…"` in an array for elements left out
//! (the elements shown are then some of the golden ones, in order, the
//! first of them the first), a value `"…"` for any value. An array
//! without `"…"` is the golden array whole. A number matches when it is
//! the golden number rounded to the digits shown; `stats.elapsed_ms`
//! (a timing) is not compared.

use serde_json::Value;

const ELIDED: &str = "…";

fn read(path: &str) -> String {
    let full = format!("{}/{path}", env!("CARGO_MANIFEST_DIR"));
    std::fs::read_to_string(&full).unwrap_or_else(|e| panic!("{full}: {e}"))
}

/// The text of the first fenced block of `lang` after `marker` in `doc`.
fn block_after<'a>(doc: &'a str, marker: &str, lang: &str) -> &'a str {
    let at = doc.find(marker).unwrap_or_else(|| panic!("no {marker:?} in the document"));
    let fence = format!("```{lang}\n");
    let start =
        at + doc[at..].find(&fence).unwrap_or_else(|| panic!("no ```{lang} block after {marker:?}")) + fence.len();
    let end = start + doc[start..].find("```").expect("the block is closed");
    &doc[start..end]
}

/// Half a unit of the last digit `x` is written with (its shortest form).
fn half_last_digit(x: f64) -> f64 {
    let text = format!("{x}");
    let decimals = text.split_once('.').map_or(0, |(_, f)| f.len());
    0.5 * 10f64.powi(-(decimals as i32))
}

/// Where `shown` (the README's) is not a part of `golden`, one line each, at `path`.
fn compare(shown: &Value, golden: &Value, path: &str, out: &mut Vec<String>) {
    match (shown, golden) {
        (Value::String(s), _) if s == ELIDED => {}
        (Value::Number(a), Value::Number(b)) => {
            let ok = match (a.as_i64(), b.as_i64()) {
                (Some(x), Some(y)) => x == y,
                _ => {
                    let (x, y) = (a.as_f64().unwrap(), b.as_f64().unwrap());
                    (x - y).abs() <= half_last_digit(x) * (1.0 + 1e-9)
                }
            };
            if !ok {
                out.push(format!("{path}: the README says {a}, the golden answer {b}"));
            }
        }
        (Value::Object(a), Value::Object(b)) => {
            for (k, v) in a {
                let here = format!("{path}.{k}");
                if k == ELIDED || here == "$.stats.elapsed_ms" {
                    continue;
                }
                match b.get(k) {
                    Some(g) => compare(v, g, &here, out),
                    None => out.push(format!("{here}: the README shows it, the golden answer has no such field")),
                }
            }
        }
        (Value::Array(a), Value::Array(b)) => {
            let elided = a.iter().any(|v| v.as_str() == Some(ELIDED));
            let shown: Vec<&Value> = a.iter().filter(|v| v.as_str() != Some(ELIDED)).collect();
            if !elided {
                if shown.len() != b.len() {
                    out.push(format!(
                        "{path}: the README shows {} elements, the golden answer has {}",
                        shown.len(),
                        b.len()
                    ));
                    return;
                }
                for (i, (v, g)) in shown.iter().zip(b).enumerate() {
                    compare(v, g, &format!("{path}[{i}]"), out);
                }
                return;
            }
            // Some of the golden elements, in order, the first one first.
            let mut next = 0;
            for (k, v) in shown.iter().enumerate() {
                let found = (next..b.len()).take(if k == 0 { 1 } else { usize::MAX }).find(|&i| {
                    let mut diffs = Vec::new();
                    compare(v, &b[i], path, &mut diffs);
                    diffs.is_empty()
                });
                match found {
                    Some(i) => next = i + 1,
                    None => {
                        let which = if k == 0 {
                            "the first golden element".to_string()
                        } else {
                            format!("any golden element after #{}", next.saturating_sub(1))
                        };
                        let mut diffs = Vec::new();
                        compare(v, &b[next.min(b.len().saturating_sub(1))], &format!("{path}[{next}]"), &mut diffs);
                        out.push(format!("{path}: the README's element {k} is not {which} ({})", diffs.join("; ")));
                        return;
                    }
                }
            }
        }
        _ if shown == golden => {}
        _ => out.push(format!("{path}: the README says {shown}, the golden answer {golden}")),
    }
}

#[test]
fn the_readme_sample_answer_is_the_golden_cy_answer() {
    let readme = read("README.md");
    let sample: Value = serde_json::from_str(block_after(&readme, "A plan answer, abridged:", "json"))
        .expect("the README's sample answer is JSON (abridgements included)");
    let golden: Value = serde_json::from_str(&read("tests/golden/cy_right.json")).unwrap();
    let mut out = Vec::new();
    compare(&sample, &golden, "$", &mut out);
    assert!(
        out.is_empty(),
        "README.md's sample answer drifted from tests/golden/cy_right.json:\n  {}",
        out.join("\n  ")
    );
    // The sample says what it is: every top-level field of the answer is shown.
    let (s, g) = (sample.as_object().unwrap(), golden.as_object().unwrap());
    let missing: Vec<&String> = g.keys().filter(|k| !s.contains_key(*k)).collect();
    assert!(missing.is_empty(), "the README's sample leaves out {missing:?}");
}

#[test]
fn the_comparison_catches_a_drifted_number_and_a_wrong_count() {
    let golden =
        serde_json::json!({"a": 0.4473684, "n": 68, "list": [1, 2, 3], "xs": [{"s": "x"}, {"s": "y"}, {"s": "z"}]});
    let diffs = |shown: Value| {
        let mut out = Vec::new();
        compare(&shown, &golden, "$", &mut out);
        out
    };
    assert!(diffs(serde_json::json!({"a": 0.447, "n": 68, "list": [1, 2, 3], "xs": [{"s": "x"}, {"s": "z"}, "…"]}))
        .is_empty());
    assert_eq!(diffs(serde_json::json!({"a": 0.448})).len(), 1, "0.448 is not 0.4474 rounded");
    assert_eq!(diffs(serde_json::json!({"n": 67})).len(), 1);
    assert_eq!(diffs(serde_json::json!({"list": [1, 2]})).len(), 1, "a whole array has the golden length");
    assert_eq!(diffs(serde_json::json!({"xs": [{"s": "y"}, "…"]})).len(), 1, "the first shown is the first");
    assert_eq!(diffs(serde_json::json!({"xs": [{"s": "x"}, {"s": "w"}, "…"]})).len(), 1);
    assert_eq!(diffs(serde_json::json!({"b": 1})).len(), 1, "a field the answer lacks");
}

/// The lines of `text` between the line holding `# [name]` and the next
/// holding `# [end name]`, each with the indentation of the first taken off.
fn marked(text: &str, name: &str, what: &str) -> String {
    let open = format!("# [{name}]");
    let close = format!("# [end {name}]");
    let lines: Vec<&str> = text.lines().collect();
    let start = lines.iter().position(|l| l.trim() == open).unwrap_or_else(|| panic!("{what} has no {open:?} line"));
    let end = start
        + lines[start..]
            .iter()
            .position(|l| l.trim() == close)
            .unwrap_or_else(|| panic!("{what} has no {close:?} line"));
    let body = &lines[start + 1..end];
    let indent = body.iter().find(|l| !l.trim().is_empty()).map_or(0, |l| l.len() - l.trim_start().len());
    body.iter().map(|l| l.get(indent..).unwrap_or(l.trim_start())).collect::<Vec<_>>().join("\n")
}

#[test]
fn the_engines_doc_blender_steps_are_the_ones_ci_runs() {
    let doc = read("docs/engines.md");
    let script = read("tests/export_check/check_blender.py");
    // The script CI runs is the one .ci/export-check names, and the doc names it too.
    assert!(
        read(".ci/export-check").contains("tests/export_check/check_blender.py"),
        ".ci/export-check runs check_blender.py"
    );
    let section = &doc[doc.find("\n## Blender\n").expect("docs/engines.md has a Blender section")..];
    assert!(section.contains("tests/export_check/check_blender.py"), "the Blender section names the script CI runs");
    let quoted = block_after(section, "\n", "python");
    for step in ["blender-import-gltf", "blender-import-bvh"] {
        let ci = marked(&script, step, "tests/export_check/check_blender.py");
        let shown = marked(quoted, step, "docs/engines.md's Blender block");
        assert_eq!(shown, ci, "docs/engines.md quotes {step} as it is not in tests/export_check/check_blender.py");
    }
}

#[test]
fn the_engines_doc_rig_round_trip_is_the_one_ci_runs() {
    let doc = read("docs/engines.md");
    let script = read("tests/export_check/check_rig_blender.py");
    assert!(read(".ci/export-check").contains("tests/export_check/check_rig_blender.py"), ".ci/export-check runs it");
    let section = &doc[doc.find("\n## Your own rig").expect("docs/engines.md has a rig section")..];
    assert!(section.contains("tests/export_check/check_rig_blender.py"), "the rig section names the script CI runs");
    let quoted = block_after(section, "\n", "python");
    for step in ["blender-export-rig", "blender-import-rig"] {
        let ci = marked(&script, step, "tests/export_check/check_rig_blender.py");
        let shown = marked(quoted, step, "docs/engines.md's rig block");
        assert_eq!(shown, ci, "docs/engines.md quotes {step} as it is not in tests/export_check/check_rig_blender.py");
    }
}
