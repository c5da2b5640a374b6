//! The scenes the oracle checks, and how they are loaded and planned (see
//! the parent module).

use super::*;

// ---------------------------------------------------------------------------
// The test
// ---------------------------------------------------------------------------

/// Generated scenes (tests/data/oracle_scenes/) where the planner is known
/// to fall short of the oracle (a correction more than 1° less stable, a
/// selection the oracle's finer path rule refuses, or no correction), each
/// with the reason; a failure in any other scene fails the test, and one
/// listed here that now passes is noted. The descents (docs/method.md §5)
/// miss these where the grid has no valid posture in the optimum's basin or
/// the path bounds the optimum on a side the watched instants do not reach.
pub(super) const KNOWN_SHORT: &[(&str, &str)] = &[
    ("l_elbow_capsule_oblique", "57.8° against 29.2°: the oracle's basin (abduction 120°) has no valid grid posture"),
    ("l_elbow_cylinder_oblique", "the selection's path breaks at t 0.379 under the oracle's 160-sample rule"),
    ("l_hand_box_oblique", "23.2° against 0.15°: another basin than the grid's valid postures"),
    ("l_hand_cylinder_oblique", "6.3° against 0.45°, and the path breaks at t 0.900 under the oracle's rule"),
    ("r_elbow_capsule_oblique", "20.3° against 3.4°: the oracle's basin (abduction 179°) has no valid grid posture"),
    ("r_elbow_cylinder", "32.1° against 31.0°: the path bounds the descent 1.1° short"),
    (
        "r_hand_cylinder_oblique",
        "21.4° against 0.05°: the descents' optima fail their paths, the bisection ends far back",
    ),
    ("r_hand_three_keys_box", "35.6° against 0.10°: the oracle's basin (abduction 134°) has no valid grid posture"),
];

/// Worker threads for planning the scenes and for the searches (the test
/// machine has two cores).
pub(super) const THREADS: usize = 2;

pub(super) fn scenes_dir() -> String {
    format!("{}/tests/data/oracle_scenes", env!("CARGO_MANIFEST_DIR"))
}

/// One scene, planned: an example or a generated one.
pub(super) struct Case {
    /// `examples/…` or `scenes/…`, without `.json`.
    pub(super) name: String,
    pub(super) generated: bool,
    pub(super) req: Value,
    pub(super) sk: Skeleton,
    pub(super) obs: Vec<Obstacle>,
    pub(super) plan: Value,
    /// Why the planner gave no answer (its panic), if it did not.
    pub(super) failed: Option<String>,
}

/// The planner's answer to a request body, as JSON; a rejection or a panic
/// as text (a panic of the planner fails its scene, not the whole test).
pub(super) fn plan_value(body: &[u8]) -> Result<Value, String> {
    let answer = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| Engine::default().plan_bytes(body)))
        .map_err(|panic| {
            let text = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            format!("the planner panicked: {text}")
        })?;
    let plan = answer.map_err(|e| format!("the request was rejected: {e:?}"))?;
    Ok(serde_json::to_value(plan).expect("serialises"))
}

/// The request's skeleton: a built-in by name (`adult-50th` when absent),
/// or an inline one validated as the service validates it.
pub(super) fn skeleton_of(req: &Value, name: &str) -> Skeleton {
    match &req["skeleton"] {
        Value::Null => builtin("adult-50th").expect("the default skeleton"),
        Value::String(n) => builtin(n).unwrap_or_else(|| panic!("{name}: built-in skeleton {n}")),
        inline => {
            let spec: SkeletonSpec = serde_json::from_value(inline.clone()).expect("an inline skeleton");
            Skeleton::from_spec(spec, &Limits::default()).unwrap_or_else(|e| panic!("{name}: skeleton: {e:?}"))
        }
    }
}

pub(super) fn load(dir: &str, prefix: &str, generated: bool) -> Vec<(String, bool, String)> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{dir}: {e}"))
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".json") && n != "mobility_right_hand.json")
        .collect();
    names.sort();
    names
        .into_iter()
        .map(|n| {
            let body = std::fs::read_to_string(format!("{dir}/{n}")).expect("scene file");
            (format!("{prefix}/{}", n.trim_end_matches(".json")), generated, body)
        })
        .collect()
}

/// `f` of every item on [`THREADS`] threads, answers in the items' order.
pub(super) fn parallel_map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let mut out: Vec<Option<R>> = (0..items.len()).map(|_| None).collect();
    std::thread::scope(|s| {
        let workers: Vec<_> = (0..THREADS)
            .map(|_| {
                s.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= items.len() {
                            break;
                        }
                        mine.push((i, f(&items[i])));
                    }
                    mine
                })
            })
            .collect();
        for w in workers {
            for (i, r) in w.join().expect("a worker panicked") {
                out[i] = Some(r);
            }
        }
    });
    out.into_iter().map(|r| r.expect("every item done")).collect()
}
