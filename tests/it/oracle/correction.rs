//! One correction checked against the oracle, and the oracle's own
//! corrections of a scene (see the parent module).

use super::*;

/// What one correction's check found.
pub(super) struct Checked {
    pub(super) row: String,
    pub(super) failures: Vec<String>,
    /// Planner θ less what it had to reach (the oracle's best, or with a
    /// divergence limit the larger of it and the limit).
    pub(super) excess: Option<f64>,
}

/// The oracle's check of correction `k` of a planned scene (against an
/// obstacle).
pub(super) fn check_correction(case: &Case, k: usize) -> Checked {
    let (sk, req, plan) = (&case.sk, &case.req, &case.plan);
    let c = &plan["corrections"][k];
    let mut failures = Vec::new();
    let tag = format!("{} correction {k}", case.name);
    let opts = &req["options"];
    let clearance = opts["clearance"].as_f64().unwrap_or(DEFAULT_CLEARANCE);
    let proximity = opts["proximity"].as_f64().unwrap_or(DEFAULT_PROXIMITY);
    let self_collision = opts["self_collision"].as_bool().unwrap_or(true);
    let limit = opts["divergence_limit_deg"].as_f64();
    let o = case.obs.iter().position(|x| x.id == c["obstacle"]).expect("an obstacle correction");
    let arm = &sk.arms[sk.arm_index(c["arm"].as_str().expect("arm")).expect("known arm")];
    let task = match c["task"].as_str().expect("task") {
        "hand" => TaskPoint::Hand,
        "elbow" => TaskPoint::Elbow,
        other => panic!("{tag}: unknown task {other}"),
    };
    // The keyframes in force when correction k was made.
    let mut keys: Vec<(f64, Vec<f64>)> =
        req["keyframes"].as_array().expect("keyframes").iter().map(|kf| keyframe(sk, kf)).collect();
    for kf in plan["keyframes"].as_array().expect("keyframes") {
        if kf["inserted"] == true && kf["correction"].as_u64().is_some_and(|i| (i as usize) < k) {
            keys.push(keyframe(sk, kf));
        }
    }
    keys.sort_by(|a, b| a.0.total_cmp(&b.0));
    let t = c["time"].as_f64().expect("time");
    let p = Problem::new(sk, arm, &case.obs, o, task, clearance, proximity, self_collision, keys, t);

    // The planner's selection: q* with its candidate's arm joints.
    let sel = &c["candidates"][c["selected"].as_u64().expect("selected") as usize];
    let mut q_planner = p.q_star.clone();
    write_pose(sk, &sel["pose"], &mut q_planner);
    let planner_theta = c["divergence_deg"].as_f64().expect("divergence");
    let own_theta = p.theta(&forward(sk, &q_planner));
    if (own_theta - planner_theta).abs() > 1e-9 {
        failures.push(format!(
            "{tag}: the oracle's θ of the planner's selection is {own_theta}, the planner reports {planner_theta} \
             (the oracle's q* or geometry differs from the planner's)"
        ));
    }
    let verdict = p.check(&q_planner);
    if let Err(why) = &verdict {
        failures.push(format!("{tag}: the planner's selection is not valid: {why}"));
    }

    let search_started = Instant::now();
    let mut s = p.search();
    let elapsed = search_started.elapsed().as_secs_f64();
    s.stats.note_fast_theta(fast_theta(&p, &forward(sk, &q_planner)), own_theta);
    eprintln!(
        "{tag}: {} shoulder cells, {} postures evaluated ({} skipped by the elbow hinge, {} at a gimbal lock), {} \
         statically valid on the grid, {} path checks, grid best {:.3}°; fast θ checked {} times, worst difference \
         {:.1e}°; grid {:.2} s, refinement {:.2} s, in all {elapsed:.2} s",
        s.stats.shoulder_cells,
        s.stats.evaluated,
        s.stats.skipped_by_hinge,
        s.stats.gimbal_locked,
        s.stats.grid_valid,
        s.stats.path_checks,
        s.grid_best.as_ref().map_or(f64::NAN, |b| b.theta),
        s.stats.fast_checked,
        s.stats.fast_worst,
        s.stats.grid_s,
        s.stats.refine_s,
    );
    if !s.stats.fast_mismatches.is_empty() {
        failures.push(format!(
            "{tag}: the search's fast θ and the library's differ (fast, library): {:?}",
            s.stats.fast_mismatches
        ));
    }
    let planner_q4 = p.model_dofs(&q_planner);
    let (oracle_theta, oracle_posture) = match &s.best {
        Some(b) => (b.theta, posture(&b.q4)),
        None => (f64::NAN, "none valid".to_string()),
    };
    let mut excess = None;
    match &s.best {
        None => failures.push(format!("{tag}: the oracle found no valid posture")),
        Some(b) => {
            // The oracle's answer passes the same full check as the
            // planner's (with the kinematics of the whole body).
            if let Err(why) = p.check(&p.pose(&b.q4)) {
                failures.push(format!("{tag}: the oracle's own best posture fails the rules: {why}"));
            }
            // With a limit the planner may stop at any valid posture at or
            // under it (docs/contract.md §3 step 7): it must reach the
            // limit, or the optimum where the optimum lies above it.
            let target = limit.map_or(b.theta, |l| b.theta.max(l));
            excess = Some(planner_theta - target);
            if planner_theta > target + TOLERANCE_DEG {
                failures.push(format!(
                    "{tag} ({}): planner θ {planner_theta:.3}° > {} {target:.3}° + {TOLERANCE_DEG}° (oracle \
                     posture {}, θ {:.3}°; planner posture {})",
                    c["task"].as_str().unwrap_or("?"),
                    if target > b.theta { "the divergence limit" } else { "the oracle's best" },
                    posture(&b.q4),
                    b.theta,
                    posture(&planner_q4)
                ));
            }
            if verdict.is_ok() && planner_theta < b.theta - ORACLE_ACCURACY_DEG {
                failures.push(format!(
                    "{tag}: the planner's valid selection (θ {planner_theta:.3}°) beats the oracle's best ({:.3}°) \
                     by more than {ORACLE_ACCURACY_DEG}°: the search missed it",
                    b.theta
                ));
            }
        }
    }
    let row = format!(
        "{:<34} {:>2} {:<5} {:>9.3} {:>9.3} {:>7.3}  {:<35}  {:<35}  {}{}",
        case.name,
        k,
        c["task"].as_str().unwrap_or("?"),
        planner_theta,
        oracle_theta,
        excess.unwrap_or(f64::NAN),
        oracle_posture,
        posture(&planner_q4),
        match (&verdict, sel["status"].as_str().unwrap_or("?")) {
            (Ok(()), "valid") => "valid".to_string(),
            (Ok(()), own) => format!("valid (the planner calls it {own})"),
            (Err(w), "valid") => format!("INVALID (the planner calls it valid): {w}"),
            (Err(w), own) => format!("INVALID (the planner calls it {own} too): {w}"),
        },
        limit.map_or(String::new(), |l| format!(" (limit {l}°)")),
    );
    Checked { row, failures, excess }
}

/// What the planner's detection (steps 1–3 and 9, with no keyframe
/// inserted) finds on these keyframes: `None` when the motion is
/// collision-free, else the longest interval of an arm limb against an
/// obstacle (arm, limb, obstacle index, start, end), or `Err` with what
/// else stands in the way.
#[allow(clippy::type_complexity)]
pub(super) fn first_collision(
    case: &Case,
    keys: &[(f64, Vec<f64>)],
) -> Result<Option<(ArmId, LimbId, usize, f64, f64)>, String> {
    let sk = &case.sk;
    let keyframes: Vec<Value> = keys
        .iter()
        .map(|(t, q)| {
            let pose: serde_json::Map<String, Value> = sk
                .joints
                .iter()
                .filter(|j| !j.dofs.is_empty())
                .map(|j| (j.name.clone(), q[j.pose_span()].to_vec().into()))
                .collect();
            serde_json::json!({ "time": t, "pose": pose })
        })
        .collect();
    let mut req = case.req.clone();
    req["keyframes"] = Value::Array(keyframes);
    if req["options"].is_null() {
        req["options"] = serde_json::json!({});
    }
    // Only detection and verification: the planner inserts nothing.
    req["options"]["max_keyframes_inserted"] = 0.into();
    req["options"]["include_candidates"] = false.into();
    // A spline through more keyframes may carry a DOF the oracle does not
    // set (another arm, the trunk) a hair past a limit at a via point.
    req["options"]["clamp_to_limits"] = true.into();
    let plan = plan_value(req.to_string().as_bytes())?;
    if plan["status"] == "collision_free" {
        return Ok(None);
    }
    let mut longest: Option<(ArmId, LimbId, usize, f64, f64)> = None;
    let mut other = Vec::new();
    for u in plan["unresolved"].as_array().expect("unresolved") {
        let (start, end) = (u["interval"][0].as_f64().expect("start"), u["interval"][1].as_f64().expect("end"));
        let limb = sk.limb_index(u["limb"].as_str().expect("limb")).expect("a limb");
        match (case.obs.iter().position(|o| o.id == u["obstacle"]), sk.arm_of_limb(limb)) {
            (Some(o), Some(arm)) => {
                if longest.is_none_or(|l| end - start > l.4 - l.3 + 1e-12) {
                    longest = Some((arm, limb, o, start, end));
                }
            }
            _ => other.push(format!("{} – {}", u["limb"], u["obstacle"]).replace('"', "")),
        }
    }
    match longest {
        Some(l) => Ok(Some(l)),
        None => Err(format!("not against an obstacle: {}", other.join(", "))),
    }
}

/// The task at T (docs/contract.md §3 step 4): of the arm's limbs touching
/// obstacle `o`, the one whose distal extremity — the elbow for the upper
/// arm, the hand point for the forearm and the hand — is closest to it;
/// `colliding` (the detected limb) when none touches at T itself.
pub(super) fn task_at(
    sk: &Skeleton,
    arm: &Arm,
    o: &Obstacle,
    f: &Frames,
    clearance: f64,
    colliding: LimbId,
) -> TaskPoint {
    let hand = {
        let l = &sk.limbs[arm.hand_point_limb];
        v3(&f.point(l.joint, &l.end))
    };
    let elbow = v3(&f.origin(arm.elbow));
    let gap = |p: &V3| norm(&sub(&v3(&o.closest_point(p)), p));
    let touching: Vec<LimbId> = arm.limbs.iter().copied().filter(|&l| !o.clear(&limb(sk, f, l), clearance)).collect();
    let candidates = if touching.is_empty() { vec![colliding] } else { touching };
    let best = candidates
        .iter()
        .map(|&l| (l, if l == arm.upper { gap(&elbow) } else { gap(&hand) }))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .expect("a limb");
    if best.0 == arm.upper {
        TaskPoint::Elbow
    } else {
        TaskPoint::Hand
    }
}

/// The scene corrected by the oracle alone: the planner's detection finds
/// the longest collision, the oracle's search its best via posture, which
/// is inserted as a keyframe at the interval's centre; repeated until the
/// planner's continuous verification finds the motion collision-free (or
/// four times). The oracle's own evidence that the scene is solvable with
/// one via keyframe per collision, independent of the planner's candidate
/// search. Answers the outcome and the number of via keyframes.
pub(super) fn oracle_chain(case: &Case) -> (Result<(), String>, usize, String) {
    let sk = &case.sk;
    let opts = &case.req["options"];
    let clearance = opts["clearance"].as_f64().unwrap_or(DEFAULT_CLEARANCE);
    let proximity = opts["proximity"].as_f64().unwrap_or(DEFAULT_PROXIMITY);
    let self_collision = opts["self_collision"].as_bool().unwrap_or(true);
    let mut keys: Vec<(f64, Vec<f64>)> =
        case.req["keyframes"].as_array().expect("keyframes").iter().map(|kf| keyframe(sk, kf)).collect();
    let mut vias = Vec::new();
    for _ in 0..4 {
        let (arm, limb, o, start, end) = match first_collision(case, &keys) {
            Ok(None) => return (Ok(()), vias.len(), vias.join(", ")),
            Ok(Some(c)) => c,
            Err(why) => return (Err(why), vias.len(), vias.join(", ")),
        };
        let arm = &sk.arms[arm];
        let t = 0.5 * (start + end);
        let task = task_at(sk, arm, &case.obs[o], &forward(sk, &spline(&keys).eval(t)), clearance, limb);
        let mut p = Problem::new(sk, arm, &case.obs, o, task, clearance, proximity, self_collision, keys.clone(), t);
        p.path_margin = PLANNER_PATH_MARGIN;
        let Some(best) = p.search().best else {
            return (
                Err(format!("no valid posture for {} – {} at t {t:.3}", sk.limbs[limb].name, case.obs[o].id)),
                vias.len(),
                vias.join(", "),
            );
        };
        let theta = p.theta(&p.frames(&p.pose(&best.q4)));
        vias.push(format!(
            "{} at {t:.3} ({}, θ {theta:.2}°)",
            case.obs[o].id,
            if task == TaskPoint::Hand { "hand" } else { "elbow" }
        ));
        let (new_keys, _) = p.trial_keys(&p.pose(&best.q4), p.path.replace);
        keys = new_keys;
    }
    (Err("still colliding after four via keyframes".into()), vias.len(), vias.join(", "))
}

/// How many (limb, obstacle) pairs of the input motion collide, by the
/// planner's detection with nothing inserted (one obstacle met by two
/// limbs of an arm counts once per arm).
pub(super) fn first_collisions(case: &Case) -> usize {
    let mut req = case.req.clone();
    if req["options"].is_null() {
        req["options"] = serde_json::json!({});
    }
    req["options"]["max_keyframes_inserted"] = 0.into();
    req["options"]["include_candidates"] = false.into();
    let Ok(plan) = plan_value(req.to_string().as_bytes()) else {
        return 0;
    };
    let mut seen: Vec<(String, String)> = Vec::new();
    for u in plan["unresolved"].as_array().expect("unresolved") {
        if case.obs.iter().any(|o| o.id == u["obstacle"]) {
            let key = (u["arm"].to_string(), u["obstacle"].to_string());
            if !seen.contains(&key) {
                seen.push(key);
            }
        }
    }
    seen.len()
}
