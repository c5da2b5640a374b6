//! Oracle for the choice of via posture (paper section 4.2; docs/contract.md
//! §3 steps 5–7): for every correction the planner makes against an
//! obstacle — on the example scenes (`examples/*.json`) and on the
//! generated scenes of `tests/data/oracle_scenes/` (both arms, hand and
//! elbow tasks, every obstacle shape, rotated obstacles, two obstacles,
//! three keyframes, divergence limits, other `frames`, clearance and
//! proximity, and an inline second skeleton; `generate.py` there writes
//! them and says what each covers) — a brute-force search over the
//! corrected arm's four model DOFs finds the most stable valid posture —
//! the smallest divergence θ between the mobility ellipsoid's preferred
//! axis (or plane) at the task point and the direction from it to the
//! obstacle — and the planner's choice must come within 1° of it. With
//! `options.divergence_limit_deg` L the planner may stop at any valid
//! posture at or under L (contract §3 step 7), so there it must come within
//! 1° of the larger of L and the oracle's best.
//!
//! Every generated scene collides at first (it has a correction against an
//! obstacle) and must end `collision_free` within 1° of the oracle, except
//! those listed in [`KNOWN_SHORT`] with their reason. The examples run with
//! every test run; the generated scenes take two minutes and run with
//! `--ignored`. That the scenes are solvable is the
//! oracle's to show, not the planner's: [`oracle_chain`] corrects each with
//! the oracle's own via postures — the planner's detection and continuous
//! verification find the collision (nothing inserted by the planner), the
//! oracle's search the posture, with the planner's 10% path margin so the
//! verification can certify it — and one via keyframe per collision must
//! leave the scene collision-free.
//!
//! The oracle is deliberately independent of the planner's candidate
//! generator (`core::candidates`): it uses only the model — the skeleton,
//! forward kinematics, the spline and the mobility functions — and
//! measures distances with parry shapes built here from the request.
//!
//! Validity of a posture q for correction k at time T on arm A against
//! obstacle O with task point P (the contract the planner follows):
//! - q is q*, the spline of the keyframes in force when the correction was
//!   made (the input keyframes and those inserted by corrections before k)
//!   evaluated at T, with only A's four model DOFs changed;
//! - (limits) each model DOF within its limits;
//! - (static clearance) every limb of A at least `clearance` from every
//!   obstacle and, with `self_collision`, from the other limb of every
//!   self-collision pair it is in (a pair of two arms' limbs is listed once,
//!   from the lower-indexed limb, so both sides count);
//! - (proximity) the task limb (upper arm for the elbow task, hand-point
//!   limb for the hand task) within `proximity` of O;
//! - (path) with q inserted at T (or, where a keyframe already stands
//!   within 1e-3 of the span of T, replacing its arm-A DOFs), the
//!   re-interpolated motion, sampled at 160 even steps on each side of T up
//!   to its neighbouring keyframes, keeps every limb of A clear of O and
//!   brings no new collision (arm-A limb and another obstacle, or a
//!   self-collision pair) that the motion without q did not have at the
//!   same time; and between those keyframes no model DOF of A leaves its
//!   limits by more than it did without q (docs/method.md §5, "Validity",
//!   a rule of the planner's rewrite).
//!
//! θ(q) is the divergence between the mobility at P and the direction from
//! P to the point of O closest to it.
//!
//! The search: a full grid of every DOF's limits at steps of at most 10°,
//! statically valid postures ranked by θ; refinement from 24 of the most
//! stable grid cells whatever their path and 8 of the most stable whose
//! path is clear (each set with task points 2 cm apart), then from up to 12
//! more stable than the best found so far: a 9⁴ lattice at a quarter of the
//! grid step reaching the neighbouring cells, then 3⁴ lattices halving down
//! to 0.5°. Everything weighed is ranked by θ and path-checked in that
//! order until one passes. Valid postures can lie in pockets 2–3° wide
//! between postures that touch O and postures whose path sweeps through it
//! (on l_elbow_cylinder_oblique the optimum, 21.6°, is in one, next to
//! 64° outside): the quarter-step lattice and the seeds spread by task
//! point are there for them (a half-step lattice and the six best cells as
//! seeds missed it, and optima by up to 5° elsewhere). Against a reference
//! run on the same planner build (a 6° grid, 48 + 16 + 24 seeds, steps down
//! to 0.25°: 3.7 times as long), the 47 corrections' answers differ by at
//! most 0.43° and the oracle's own corrections of the 37 generated scenes
//! (below) by at most 0.38°; the reference itself is up to 0.5° worse in
//! places. (Before the second round, two later corrections after a via
//! point whose path crossed the obstacle were 2.3° and 2.7° above it.)
//! Every posture the oracle reports passes the full check, so a miss of
//! the search can only make it lenient, never fail a planner that is right.
//!
//! Cost, inside a few minutes of a debug build: the corrections are
//! searched on two threads; cheap rejections first (a whole shoulder cell
//! at once where the upper arm collides or the task limb cannot reach O;
//! hull bounds before exact parry distances; a path check starts at the
//! samples where the last ones failed); and a plain-arithmetic transcription
//! of the mobility equations for ranking (see [`fast_theta`]), spot-checked
//! against the library's; every θ reported or compared is the library's.
//!
//! Asserted, per correction: the planner's selection is valid by the rules
//! above; its reported divergence is within 1° of the oracle's best (or of
//! the divergence limit, as above); and,
//! as self-checks, the oracle's θ of the planner's selection equals the
//! reported one to 1e-9 (the oracle rebuilt the same q*), the oracle's best
//! passes the same full check, and a valid selection of the planner is not
//! more than 1° better than the oracle's best (the search missed nothing).

// Matrix arithmetic reads best with index loops.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use parry3d_f64::query;
use parry3d_f64::shape::{Ball, Capsule, ConvexPolyhedron, Cuboid, Cylinder, Shape, TriMesh};
use serde_json::Value;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;
use viapoint::api::Engine;
use viapoint::core::kinematics::{forward, forward_subtree, Frames};
use viapoint::core::limits::Limits;
use viapoint::core::mobility::{classify, divergence, mobility, Ellipsoid, TaskPoint, PINV_RELATIVE_CUTOFF};
use viapoint::core::scene::{DEFAULT_CLEARANCE, DEFAULT_PROXIMITY};
use viapoint::core::skeleton::{builtin, Arm, ArmId, DofId, JointId, LimbId, Skeleton, SkeletonSpec, LIMIT_SLACK_DEG};
use viapoint::core::spline::Spline;

/// The planner's selection may be this much less stable than the oracle's.
const TOLERANCE_DEG: f64 = 1.0;

/// The oracle's own accuracy: a valid posture of the planner more stable
/// than the oracle's best by more than this means the search missed it.
const ORACLE_ACCURACY_DEG: f64 = 1.0;
/// Coarse grid: at most this many degrees between neighbouring values.
const GRID_STEP_DEG: f64 = 10.0;
/// Refinement halves the step from the grid's down to at most this.
const FINEST_STEP_DEG: f64 = 0.5;
/// Refinement's first lattice reaches a grid step either side of its seed
/// at this fraction of it: valid pockets two or three degrees wide between
/// grid points are found there (a half-step lattice missed one of 2.5°).
const FIRST_LATTICE_DIVISIONS: usize = 4;
const FIRST_LATTICE_REACH: usize = 4;
/// Refinement starts from this many of the most stable grid cells, at most
/// one per neighbourhood,
const REFINE_SEEDS: usize = 24;
/// and from this many of the most stable whose path is clear, found among
/// at most this many path-checked cells.
const CLEAR_SEEDS: usize = 8;
const CLEAR_SEED_CHECKS: usize = 4000;
/// Seeds of each kind have their task points at least this far apart.
const SEED_SEPARATION_M: f64 = 0.02;
/// The second round of refinement: at most this many seeds, among the
/// postures at least this much more stable than the first round's best,
/// looked for among this many of the most stable.
const SECOND_ROUND_SEEDS: usize = 12;
const SECOND_ROUND_GAIN_DEG: f64 = 0.25;
const SECOND_ROUND_SCAN: usize = 20_000;
/// Even samples of the path check on each side of T. Between two samples
/// a limb passing an obstacle comes closer than at either by about
/// (v·h)²/(8R) (speed v, sample step h, R the radius of the limb and the
/// obstacle's curve): with 40 samples that was up to a millimetre in the
/// generated scenes, with 160 it is under 0.1 mm.
const PATH_SAMPLES_PER_SIDE: usize = 160;
/// The planner's own margin on the path away from T (docs/method.md §5,
/// "Validity"), for [`oracle_chain`] only.
const PLANNER_PATH_MARGIN: f64 = 0.1;
/// A keyframe this close to T (as a fraction of the animation's span) is
/// the same instant: the correction replaces its arm DOFs.
const SAME_TIME_FRACTION: f64 = 1e-3;
/// Every this many statically valid postures, the fast θ is compared with
/// the library's.
const FAST_THETA_CHECK: usize = 50;
/// The two θ must agree to this, degrees. Near θ = 0 each is the arc
/// cosine of a cosine within an ulp or two of 1, which alone moves it by
/// √(2·2⁻⁵²) rad ≈ 1e-6° (seen: 0 against 1.5e-6°); elsewhere they agree
/// to 1e-8°.
const FAST_THETA_TOLERANCE_DEG: f64 = 1e-5;
/// Slack on "unchanged" DOFs, degrees (rounding only). DOF limits have the
/// contract's own slack, `LIMIT_SLACK_DEG`, as everywhere.
const UNCHANGED_SLACK_DEG: f64 = 1e-9;

fn examples_dir() -> String {
    format!("{}/examples", env!("CARGO_MANIFEST_DIR"))
}

mod cases;
mod correction;
mod fast;
mod geometry;
mod problem;
mod search;

use cases::*;
use correction::*;
use fast::*;
use geometry::*;
use problem::*;
use search::*;

#[test]
fn on_the_examples_the_planner_picks_the_most_stable_valid_via_posture_within_one_degree() {
    run(false);
}

/// About two minutes of a test build on two cores, so not in the default
/// run: `cargo test --test it oracle:: -- --ignored --nocapture`.
#[test]
#[ignore = "two minutes; run with --ignored (docs/method.md §5)"]
fn on_generated_scenes_the_planner_comes_within_one_degree_of_brute_force_or_is_known_short() {
    run(true);
}

fn run(with_scenes: bool) {
    let started = Instant::now();
    let mut files = load(&examples_dir(), "examples", false);
    if with_scenes {
        files.extend(load(&scenes_dir(), "scenes", true));
    }
    let cases: Vec<Case> = parallel_map(&files, |(name, generated, body)| {
        let req: Value = serde_json::from_str(body).unwrap_or_else(|e| panic!("{name}: {e}"));
        let sk = skeleton_of(&req, name);
        let (plan, failed) = match plan_value(body.as_bytes()) {
            Ok(plan) => (plan, None),
            Err(why) => (
                serde_json::json!({ "status": "no answer", "keyframes": [], "corrections": [], "unresolved": [] }),
                Some(why),
            ),
        };
        let obs = obstacles(&req);
        Case { name: name.clone(), generated: *generated, req, sk, obs, plan, failed }
    });
    let planned_s = started.elapsed().as_secs_f64();
    let generated = cases.iter().filter(|c| c.generated).count();
    eprintln!("planned {} scenes ({generated} generated) in {planned_s:.1} s", cases.len());
    let mut failures: Vec<String> = Vec::new();
    for c in &cases {
        if let Some(why) = &c.failed {
            failures.push(format!("{}: {why}", c.name));
        }
    }

    // Every correction against an obstacle (a self-collision is not this
    // test's subject), elbow tasks first: they take longest.
    let mut jobs: Vec<(usize, usize)> = Vec::new();
    for (i, case) in cases.iter().enumerate() {
        for (k, c) in case.plan["corrections"].as_array().expect("corrections").iter().enumerate() {
            if case.obs.iter().any(|o| o.id == c["obstacle"]) {
                jobs.push((i, k));
            }
        }
    }
    let elbow = |&(i, k): &(usize, usize)| cases[i].plan["corrections"][k]["task"] == "elbow";
    let mut order: Vec<usize> = (0..jobs.len()).collect();
    order.sort_by_key(|&j| !elbow(&jobs[j]));
    let done = parallel_map(&order, |&j| check_correction(&cases[jobs[j].0], jobs[j].1));
    let mut checked: Vec<Option<Checked>> = (0..jobs.len()).map(|_| None).collect();
    for (j, c) in order.into_iter().zip(done) {
        checked[j] = Some(c);
    }
    let checked: Vec<Checked> = checked.into_iter().map(|c| c.expect("checked")).collect();

    let mut excesses: Vec<f64> = Vec::new();
    let mut table = String::new();
    let _ = writeln!(
        table,
        "{:<34} {:>2} {:<5} {:>9} {:>9} {:>7}  {:<35}  {:<35}  planner selection",
        "scene",
        "k",
        "task",
        "planner θ",
        "oracle θ",
        "excess",
        "oracle posture (flex abd rot elbow)",
        "planner posture",
    );
    for c in &checked {
        let _ = writeln!(table, "{}", c.row);
        failures.extend(c.failures.iter().cloned());
        excesses.extend(c.excess);
    }

    // The generated scenes: each collides at first, and ends collision-free
    // unless listed as known to fail; and the oracle alone corrects it with
    // one via keyframe per collision.
    let generated_cases: Vec<&Case> = cases.iter().filter(|c| c.generated).collect();
    let chains = parallel_map(&generated_cases, |c| {
        let collisions = first_collisions(c);
        (collisions, oracle_chain(c))
    });
    let mut scenes = String::new();
    let _ = writeln!(
        scenes,
        "{:<34} {:<15} {:>5}  {:<44}  the oracle's own correction (its via postures, planner's detection)",
        "scene", "planner status", "corr.", "unresolved by the planner"
    );
    for (case, (collisions, (chain, vias, chain_log))) in generated_cases.iter().zip(&chains) {
        let status = case.plan["status"].as_str().unwrap_or("?");
        let corrections = case.plan["corrections"].as_array().expect("corrections");
        let against_obstacles = corrections.iter().filter(|c| case.obs.iter().any(|o| o.id == c["obstacle"])).count();
        let unresolved: Vec<String> = case.plan["unresolved"]
            .as_array()
            .expect("unresolved")
            .iter()
            .map(|u| format!("{} – {}: {}", u["limb"], u["obstacle"], u["reason"]).replace('"', ""))
            .collect();
        let _ = writeln!(
            scenes,
            "{:<34} {status:<15} {:>5}  {:<44}  {}: {vias} via(s) for {collisions} collision(s): {chain_log}",
            case.name,
            corrections.len(),
            unresolved.join(", "),
            match chain {
                Ok(()) => "collision_free".to_string(),
                Err(why) => format!("FAILS ({why})"),
            },
        );
        if *collisions == 0 {
            failures.push(format!("{}: collision-free as given: the scene tests nothing", case.name));
        }
        match chain {
            Err(why) => failures.push(format!("{}: the oracle cannot correct the scene: {why}", case.name)),
            Ok(()) if vias > collisions => failures
                .push(format!("{}: the oracle needed {vias} via keyframes for {collisions} collision(s)", case.name)),
            Ok(()) => {}
        }
        if against_obstacles == 0 {
            failures.push(format!("{}: the planner made no correction against an obstacle", case.name));
        }
        if status != "collision_free" {
            failures.push(format!("{}: ends {status}, not collision_free ({})", case.name, unresolved.join(", ")));
        }
    }
    // Known shortfalls are notes, not failures; one that no longer fails is noted too.
    let mut notes: Vec<String> = Vec::new();
    if with_scenes {
        for (n, why) in KNOWN_SHORT {
            let name = format!("scenes/{n}");
            assert!(cases.iter().any(|c| c.name == name), "KNOWN_SHORT names no scene {n}");
            let prefix = |f: &String| f.starts_with(&format!("{name} ")) || f.starts_with(&format!("{name}:"));
            let (known, rest): (Vec<String>, Vec<String>) = failures.drain(..).partition(prefix);
            failures = rest;
            if known.is_empty() {
                notes.push(format!("{n} is listed as known to fall short ({why}) but now passes"));
            }
            notes.extend(known.into_iter().map(|f| format!("known ({why}): {f}")));
        }
    }
    if !notes.is_empty() {
        eprintln!("\n{} note(s):\n{}", notes.len(), notes.join("\n"));
    }

    excesses.sort_by(f64::total_cmp);
    let median = if excesses.is_empty() { f64::NAN } else { excesses[excesses.len() / 2] };
    let within = excesses.iter().filter(|&&e| e <= TOLERANCE_DEG).count();
    // Failures first, the tables after them and the summary last: the end
    // of the output is what a reader sees.
    if !failures.is_empty() {
        eprintln!("\n{} failure(s):\n{}", failures.len(), failures.join("\n"));
    }
    eprintln!("\n{scenes}");
    eprintln!("{table}");
    eprintln!(
        "{} corrections against obstacles in {} scenes ({generated} generated); excess, planner θ − oracle θ (with \
         a divergence limit L, − max(oracle θ, L)): median {median:.3}°, max {:.3}°, {within} within \
         {TOLERANCE_DEG}°; planning {planned_s:.1} s, in all {:.1} s",
        checked.len(),
        cases.len(),
        excesses.last().copied().unwrap_or(f64::NAN),
        started.elapsed().as_secs_f64()
    );
    assert!(!with_scenes || generated >= 30, "only {generated} generated scenes");
    assert!(!checked.is_empty(), "no correction against an obstacle");
    assert!(failures.is_empty(), "{} failure(s), listed above the tables", failures.len());
}
