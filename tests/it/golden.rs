//! Golden answers: the plan of every request in `examples/` is kept under
//! `tests/golden/`, and this test fails on any byte of difference. A change
//! that alters an answer on purpose regenerates them with
//! `VIAPOINT_BLESS=1 cargo test --test it golden::` and says why in its commit.

use crate::support::{example_names, plan_text};

#[test]
fn every_example_answers_exactly_its_golden_plan() {
    let bless = std::env::var_os("VIAPOINT_BLESS").is_some();
    let dir = format!("{}/tests/golden", env!("CARGO_MANIFEST_DIR"));
    let mut differ = Vec::new();
    let names = example_names();
    assert!(names.len() >= 8, "examples/ lost files: {names:?}");
    for name in names {
        let got = plan_text(&name);
        let path = format!("{dir}/{name}.json");
        if bless {
            std::fs::write(&path, &got).expect("golden folder is writable");
            continue;
        }
        let want = std::fs::read_to_string(&path).unwrap_or_else(|_| panic!("{path} missing: bless the goldens"));
        if want != got {
            differ.push(name);
        }
    }
    assert!(differ.is_empty(), "answers differ from tests/golden for {differ:?}");
}
