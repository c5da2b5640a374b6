//! One correction's search problem (see the parent module): poses and
//! keyframes from the JSON, a posture's validity and its path check.

use super::*;

// ---------------------------------------------------------------------------
// Poses and keyframes from the JSON
// ---------------------------------------------------------------------------

/// Writes a pose object `{joint: [deg, ..]}` into a pose vector.
pub(super) fn write_pose(sk: &Skeleton, pose: &Value, q: &mut [f64]) {
    for (name, angles) in pose.as_object().expect("pose object") {
        let j = &sk.joints[sk.joint_index(name).unwrap_or_else(|| panic!("unknown joint {name}"))];
        for (i, a) in angles.as_array().expect("angles").iter().enumerate() {
            q[j.dof(i)] = a.as_f64().expect("angle");
        }
    }
}

pub(super) fn keyframe(sk: &Skeleton, k: &Value) -> (f64, Vec<f64>) {
    let mut q = vec![0.0; sk.dof_count];
    write_pose(sk, &k["pose"], &mut q);
    (k["time"].as_f64().expect("time"), q)
}

pub(super) fn spline(keys: &[(f64, Vec<f64>)]) -> Spline {
    let times: Vec<f64> = keys.iter().map(|k| k.0).collect();
    let poses: Vec<&[f64]> = keys.iter().map(|k| k.1.as_slice()).collect();
    Spline::interpolate(&times, &poses)
}

// ---------------------------------------------------------------------------
// One correction's search problem
// ---------------------------------------------------------------------------

pub(super) struct Problem<'a> {
    pub(super) sk: &'a Skeleton,
    pub(super) arm: &'a Arm,
    pub(super) obstacles: &'a [Obstacle],
    /// Index of the correction's obstacle O.
    pub(super) o: usize,
    pub(super) task: TaskPoint,
    /// The limb whose distance to O `proximity` bounds.
    pub(super) task_limb: LimbId,
    pub(super) clearance: f64,
    pub(super) proximity: f64,
    /// Self-collision pairs that involve a limb of the arm (none when
    /// self-collision is off).
    pub(super) self_pairs: Vec<(LimbId, LimbId)>,
    /// Pose-vector indices of the arm's four model DOFs, and their limits.
    pub(super) dofs: [DofId; 4],
    pub(super) limits: [(f64, f64); 4],
    /// The arm's joints that the elbow flexion moves, parents first.
    pub(super) below_elbow: Vec<JointId>,
    /// T, and the keyframes in force when the correction was made.
    pub(super) t: f64,
    pub(super) keys: Vec<(f64, Vec<f64>)>,
    pub(super) q_star: Vec<f64>,
    pub(super) frames_star: Frames,
    /// Every limb's capsule at q*: off the arm, those of any posture tried.
    pub(super) caps_star: Vec<Limb>,
    pub(super) fast: FastModel,
    pub(super) path: PathCheck,
    /// The path keeps this fraction of `clearance` to spare from O away
    /// from T: 0 for the oracle (the contract's rule), the planner's 10%
    /// for [`oracle_chain`], whose via postures must pass its verification.
    pub(super) path_margin: f64,
    /// `caps_star` with the arm's limbs of the posture being weighed.
    pub(super) scratch: std::cell::RefCell<Vec<Limb>>,
}

/// The fixed part of the path check: where it samples, and the motion
/// without the new posture there.
pub(super) struct PathCheck {
    /// Index of the keyframe already standing at T, if any.
    pub(super) replace: Option<usize>,
    pub(super) samples: Vec<f64>,
    /// Sample indices in checking order: every 16th, then every 8th, …
    pub(super) order: Vec<usize>,
    /// Per sample: the pose, frames and limb capsules without the new
    /// posture, and which watched pairs (see [`Problem::watched`]) are then
    /// below clearance.
    pub(super) poses: Vec<Vec<f64>>,
    pub(super) frames: Vec<Frames>,
    pub(super) caps: Vec<Vec<Limb>>,
    pub(super) before: Vec<Vec<bool>>,
    /// T's neighbouring keyframe times, and how far each model DOF of the
    /// motion without the new posture leaves its limits between them.
    pub(super) span: (f64, f64),
    pub(super) overshoot_before: [f64; 4],
}

/// A pair watched for new collisions along the path: an arm limb and an
/// obstacle other than O, or a self-collision pair.
#[derive(Clone, Copy)]
pub(super) enum Watched {
    Obstacle(LimbId, usize),
    Limbs(LimbId, LimbId),
}

impl<'a> Problem<'a> {
    #[allow(clippy::too_many_arguments)]
    pub(super) fn new(
        sk: &'a Skeleton,
        arm: &'a Arm,
        obstacles: &'a [Obstacle],
        o: usize,
        task: TaskPoint,
        clearance: f64,
        proximity: f64,
        self_collision: bool,
        keys: Vec<(f64, Vec<f64>)>,
        t: f64,
    ) -> Self {
        let task_limb = match task {
            TaskPoint::Elbow => arm.upper,
            TaskPoint::Hand => arm.hand_point_limb,
        };
        // A pair of two arms' limbs is listed once, from the lower-indexed
        // limb: every pair involving this arm counts, on either side.
        let self_pairs = if self_collision {
            sk.self_pairs.iter().copied().filter(|(a, b)| arm.limbs.contains(a) || arm.limbs.contains(b)).collect()
        } else {
            Vec::new()
        };
        let dofs: [DofId; 4] = arm.dofs.clone().try_into().expect("four model DOFs");
        let limits = dofs.map(|d| {
            let (j, k) = sk.dof_owner(d);
            (sk.joints[j].dofs[k].min_deg, sk.joints[j].dofs[k].max_deg)
        });
        let below_elbow = arm.joints.iter().copied().filter(|&j| sk.is_ancestor_or_self(arm.elbow, j)).collect();
        let q_star = spline(&keys).eval(t);
        let frames_star = forward(sk, &q_star);
        let caps_star = sk.limb_ids().map(|l| limb(sk, &frames_star, l)).collect();
        let mut p = Problem {
            sk,
            arm,
            obstacles,
            o,
            task,
            task_limb,
            clearance,
            proximity,
            self_pairs,
            dofs,
            limits,
            below_elbow,
            t,
            keys,
            q_star,
            frames_star,
            caps_star,
            fast: FastModel::new(sk, arm, &dofs, task),
            path: PathCheck {
                replace: None,
                samples: Vec::new(),
                order: Vec::new(),
                poses: Vec::new(),
                frames: Vec::new(),
                caps: Vec::new(),
                before: Vec::new(),
                span: (0.0, 0.0),
                overshoot_before: [0.0; 4],
            },
            path_margin: 0.0,
            scratch: std::cell::RefCell::new(Vec::new()),
        };
        p.scratch = std::cell::RefCell::new(p.caps_star.clone());
        p.path = p.path_setup();
        p
    }

    /// q* with the four model DOFs set.
    pub(super) fn pose(&self, q4: &[f64; 4]) -> Vec<f64> {
        let mut q = self.q_star.clone();
        for k in 0..4 {
            q[self.dofs[k]] = q4[k];
        }
        q
    }

    pub(super) fn model_dofs(&self, q: &[f64]) -> [f64; 4] {
        self.dofs.map(|d| q[d])
    }

    /// Frames of a pose that differs from q* only on the arm: those of q*
    /// with the arm's joints recomputed.
    pub(super) fn frames(&self, q: &[f64]) -> Frames {
        let mut f = self.frames_star.clone();
        forward_subtree(self.sk, q, &mut f, &self.arm.joints);
        f
    }

    /// `base` with the arm's limbs taken from `f`.
    pub(super) fn arm_caps(&self, f: &Frames, base: &[Limb]) -> Vec<Limb> {
        let mut caps = base.to_vec();
        for &l in &self.arm.limbs {
            caps[l] = limb(self.sk, f, l);
        }
        caps
    }

    pub(super) fn all_caps(&self, f: &Frames) -> Vec<Limb> {
        self.sk.limb_ids().map(|l| limb(self.sk, f, l)).collect()
    }

    pub(super) fn proximity_ok(&self, caps: &[Limb]) -> bool {
        self.obstacles[self.o].within(&caps[self.task_limb], self.proximity)
    }

    /// Limb `l` clear of every obstacle and of the body limbs it is paired
    /// with; with `outside_arm_only`, only the pairs whose other limb is off
    /// the arm (those do not depend on the elbow).
    pub(super) fn limb_clear(&self, caps: &[Limb], l: LimbId, outside_arm_only: bool) -> bool {
        if !self.obstacles.iter().all(|o| o.clear(&caps[l], self.clearance)) {
            return false;
        }
        for &(a, b) in &self.self_pairs {
            let other = if a == l {
                b
            } else if b == l {
                a
            } else {
                continue;
            };
            if outside_arm_only && self.arm.limbs.contains(&other) {
                continue;
            }
            if !limbs_clear(&caps[l], &caps[other], self.clearance) {
                return false;
            }
        }
        true
    }

    pub(super) fn static_clear(&self, caps: &[Limb]) -> bool {
        self.arm.limbs.iter().all(|&l| self.limb_clear(caps, l, false))
    }

    /// θ at these frames: the divergence of the mobility at the task point
    /// from the direction to the point of O closest to it.
    pub(super) fn theta(&self, f: &Frames) -> f64 {
        let m = mobility(self.sk, self.arm, f, self.task);
        let closest = self.obstacles[self.o].closest_point(&v3(&m.point));
        divergence(&m, &(closest - m.point))
    }

    /// θ (fast) of a posture that passes every rule but the path, else
    /// `None`; cheapest rejection first (the limits hold by construction).
    /// With `shoulder_checked`, the upper arm's own checks against the
    /// obstacles and the body off the arm are known to pass.
    pub(super) fn statically_valid(&self, f: &Frames, shoulder_checked: bool, stats: &mut Stats) -> Option<f64> {
        if self.gimbal_locked(f) {
            stats.gimbal_locked += 1;
            return None;
        }
        let mut scratch = self.scratch.borrow_mut();
        for &l in &self.arm.limbs {
            scratch[l] = limb(self.sk, f, l);
        }
        let caps: &[Limb] = &scratch;
        // The elbow task's proximity is the upper arm's: checked with it.
        let proximity_checked = shoulder_checked && self.task == TaskPoint::Elbow;
        if !proximity_checked && !self.proximity_ok(caps) {
            return None;
        }
        let clear = self
            .arm
            .limbs
            .iter()
            .all(|&l| (shoulder_checked && l == self.arm.upper) || self.limb_clear(caps, l, false));
        if !clear {
            return None;
        }
        let theta = fast_theta(self, f);
        stats.valid_seen += 1;
        if stats.valid_seen.is_multiple_of(FAST_THETA_CHECK) {
            stats.note_fast_theta(theta, self.theta(f));
        }
        Some(theta)
    }

    /// Whether two of one joint's DOF axes line up (a gimbal lock of its
    /// Euler angles: for the shoulder, abduction at exactly 90°). There the
    /// inertia loses a direction, the pseudo-inverse drops it, and W loses
    /// rank at that exact angle only: θ jumps (e.g. from 39° to 0°) to a
    /// value that is not the limit of θ around it. The search leaves these
    /// measure-zero postures out; no grid or refinement value of today's
    /// limits lands on one anyway.
    pub(super) fn gimbal_locked(&self, f: &Frames) -> bool {
        for i in 0..4 {
            for j in i + 1..4 {
                if self.fast.owners[i] == self.fast.owners[j] {
                    let (a, b) = (f.dof_axis[self.dofs[i]], f.dof_axis[self.dofs[j]]);
                    if a.cross(&b).norm() < 1e-9 {
                        return true;
                    }
                }
            }
        }
        false
    }

    pub(super) fn within_limits(&self, q4: &[f64; 4]) -> bool {
        q4.iter().zip(&self.limits).all(|(&a, &(lo, hi))| a >= lo - LIMIT_SLACK_DEG && a <= hi + LIMIT_SLACK_DEG)
    }

    // --- the path check ----------------------------------------------------

    /// The keyframes with q placed at T, and its index among them.
    pub(super) fn trial_keys(&self, q: &[f64], replace: Option<usize>) -> (Vec<(f64, Vec<f64>)>, usize) {
        let mut keys = self.keys.clone();
        match replace {
            Some(k) => {
                for &j in &self.arm.joints {
                    let joint = &self.sk.joints[j];
                    let r = joint.pose_span();
                    keys[k].1[r.clone()].copy_from_slice(&q[r]);
                }
                (keys, k)
            }
            None => {
                let at = keys.partition_point(|k| k.0 < self.t);
                keys.insert(at, (self.t, q.to_vec()));
                (keys, at)
            }
        }
    }

    pub(super) fn watched(&self) -> Vec<Watched> {
        let mut w = Vec::new();
        for &l in &self.arm.limbs {
            for o in (0..self.obstacles.len()).filter(|&o| o != self.o) {
                w.push(Watched::Obstacle(l, o));
            }
        }
        w.extend(self.self_pairs.iter().map(|&(a, b)| Watched::Limbs(a, b)));
        w
    }

    pub(super) fn collided(&self, caps: &[Limb], w: Watched) -> bool {
        match w {
            Watched::Obstacle(l, o) => !self.obstacles[o].clear(&caps[l], self.clearance),
            Watched::Limbs(a, b) => !limbs_clear(&caps[a], &caps[b], self.clearance),
        }
    }

    pub(super) fn path_setup(&self) -> PathCheck {
        let span = self.keys[self.keys.len() - 1].0 - self.keys[0].0;
        let replace = self.keys.iter().position(|k| (k.0 - self.t).abs() <= SAME_TIME_FRACTION * span);
        // T's neighbouring keyframes once q stands at T.
        let (keys, at) = self.trial_keys(&self.q_star, replace);
        let lo = keys[at.saturating_sub(1)].0;
        let hi = keys[(at + 1).min(keys.len() - 1)].0;
        let n = PATH_SAMPLES_PER_SIDE;
        let mut samples: Vec<f64> = (0..=n).map(|i| lo + (self.t - lo) * i as f64 / n as f64).collect();
        samples.extend((1..=n).map(|i| if i == n { hi } else { self.t + (hi - self.t) * i as f64 / n as f64 }));
        let without = spline(&self.keys);
        let watched = self.watched();
        let mut order: Vec<usize> = Vec::new();
        for stride in [64, 32, 16, 8, 4, 2, 1] {
            let more: Vec<usize> = (0..samples.len()).filter(|i| i % stride == 0 && !order.contains(i)).collect();
            order.extend(more);
        }
        let mut path = PathCheck {
            replace,
            order,
            samples: samples.clone(),
            poses: Vec::new(),
            frames: Vec::new(),
            caps: Vec::new(),
            before: Vec::new(),
            span: (lo, hi),
            overshoot_before: [0, 1, 2, 3].map(|k| self.overshoot(&without, k, lo, hi)),
        };
        for &s in &samples {
            let pose = without.eval(s);
            let f = forward(self.sk, &pose);
            let caps = self.all_caps(&f);
            path.before.push(watched.iter().map(|&w| self.collided(&caps, w)).collect());
            path.poses.push(pose);
            path.frames.push(f);
            path.caps.push(caps);
        }
        path
    }

    /// How far model DOF `k` of `spline` leaves its limits over the keyframe
    /// intervals within `[lo, hi]`, degrees (0 inside): at the spline's
    /// interior extremes (at keyframes the angles are within the limits).
    pub(super) fn overshoot(&self, spline: &Spline, k: usize, lo: f64, hi: f64) -> f64 {
        let (min, max) = self.limits[k];
        let times = spline.times();
        let mut worst: f64 = 0.0;
        for seg in 0..spline.segments() {
            if times[seg + 1] <= lo || times[seg] >= hi {
                continue;
            }
            for (_, v) in spline.interior_extremes(seg, self.dofs[k].index()) {
                worst = worst.max(v - max).max(min - v);
            }
        }
        worst
    }

    /// The first broken rule of the path (inserting q at T must keep the
    /// arm clear of O between T's neighbouring keyframes, within its limits,
    /// and bring no new collision there), described.
    pub(super) fn path_violation(&self, q: &[f64]) -> Option<String> {
        self.path_failure(q, &[], true).map(|(_, why)| why)
    }

    /// The first sample where the path breaks a rule, and the rule (when
    /// `describe`). The samples in `hot` come first (where the last
    /// postures tried failed: neighbours fail at much the same time), then
    /// the rest coarsest first (most failing postures fail on a wide
    /// stretch, so few samples settle them).
    pub(super) fn path_failure(&self, q: &[f64], hot: &[usize], describe: bool) -> Option<(usize, String)> {
        let (keys, _) = self.trial_keys(q, self.path.replace);
        let trial = spline(&keys);
        let (lo, hi) = self.path.span;
        for k in 0..4 {
            let over = self.overshoot(&trial, k, lo, hi);
            // A re-interpolated model DOF may leave its limits by the
            // contract's slack more than the motion before the correction did.
            if over > self.path.overshoot_before[k] + LIMIT_SLACK_DEG {
                let why = if describe {
                    let (j, i) = self.sk.dof_owner(self.dofs[k]);
                    format!(
                        "{}.{} leaves its limits by {over:.2}° between t = {lo:.4} and {hi:.4}",
                        self.sk.joints[j].name, self.sk.joints[j].dofs[i].name
                    )
                } else {
                    String::new()
                };
                return Some((usize::MAX, why));
            }
        }
        let watched = self.watched();
        let o = &self.obstacles[self.o];
        let on_arm: Vec<bool> =
            (0..self.sk.dof_count).map(|d| self.arm.joints.contains(&self.sk.dof_owner(DofId(d)).0)).collect();
        for &s in hot.iter().chain(self.path.order.iter().filter(|s| !hot.contains(s))) {
            let t = self.path.samples[s];
            let pose = trial.eval(t);
            // Off the arm the motion is the one without q (q keeps q* there,
            // and the interpolant through points of a spline is that spline):
            // reuse its frames unless rounding says otherwise.
            let same_elsewhere =
                (0..pose.len()).all(|d| on_arm[d] || (pose[d] - self.path.poses[s][d]).abs() <= UNCHANGED_SLACK_DEG);
            let caps = if same_elsewhere {
                let mut f = self.path.frames[s].clone();
                forward_subtree(self.sk, &pose, &mut f, &self.arm.joints);
                self.arm_caps(&f, &self.path.caps[s])
            } else {
                self.all_caps(&forward(self.sk, &pose))
            };
            let clearance = if t == self.t { self.clearance } else { self.clearance * (1.0 + self.path_margin) };
            if let Some(&l) = self.arm.limbs.iter().find(|&&l| !o.clear(&caps[l], clearance)) {
                let why = if describe {
                    format!("{} within clearance of {} at t = {t:.4}", self.sk.limbs[l].name, o.id)
                } else {
                    String::new()
                };
                return Some((s, why));
            }
            for (i, &w) in watched.iter().enumerate() {
                if !self.path.before[s][i] && self.collided(&caps, w) {
                    let (a, b) = match w {
                        Watched::Obstacle(l, o) => (self.sk.limbs[l].name.as_str(), self.obstacles[o].id.as_str()),
                        Watched::Limbs(a, b) => (self.sk.limbs[a].name.as_str(), self.sk.limbs[b].name.as_str()),
                    };
                    return Some((
                        s,
                        if describe { format!("new collision {a} – {b} at t = {t:.4}") } else { String::new() },
                    ));
                }
            }
        }
        None
    }

    /// Every rule, for a full pose: the first one broken.
    pub(super) fn check(&self, q: &[f64]) -> Result<(), String> {
        for d in (0..q.len()).map(DofId) {
            let (j, _) = self.sk.dof_owner(d);
            if !self.dofs.contains(&d) && (q[d] - self.q_star[d]).abs() > UNCHANGED_SLACK_DEG {
                return Err(format!(
                    "changes {} DOF {} from q* {} to {}",
                    self.sk.joints[j].name,
                    d.index(),
                    self.q_star[d],
                    q[d]
                ));
            }
        }
        if !self.within_limits(&self.model_dofs(q)) {
            return Err("outside the DOF limits".into());
        }
        let caps = self.all_caps(&forward(self.sk, q));
        if !self.proximity_ok(&caps) {
            return Err("the task limb is farther than proximity from the obstacle".into());
        }
        if !self.static_clear(&caps) {
            return Err("collides at T".into());
        }
        if let Some(why) = self.path_violation(q) {
            return Err(format!("the path around T breaks: {why}"));
        }
        Ok(())
    }
}
