//! The stages of the candidate search (see the parent module): the coarse
//! grid, the compass refinement over the descriptions, the joint-space
//! polish, and the fallback ring for arms without the closed form.

use super::*;

impl Generator<'_, '_, '_> {
    /// The coarse grid, nearest the interpolated posture first: directions
    /// alternating from the extremity's side, the near gap first, swivels
    /// alternating from q*'s.
    pub(super) fn coarse(&mut self, ik: &ArmIk) {
        let swivel_star = match self.setup.point {
            TaskPoint::Hand => ik.hand_swivel(&ik.q_star()),
            TaskPoint::Elbow => ik.elbow_swivel(&ik.q_star()),
        };
        for k in alternating(DIRECTIONS) {
            let phi = TAU * k as f64 / DIRECTIONS as f64;
            // One ray to the surface per direction.
            let surface = self.surface(&Params { phi, gap: 0.0, swivel: 0.0, tilt: 0.0 });
            for &gap in &GAPS {
                for s in alternating(SWIVELS) {
                    if self.stop() {
                        return;
                    }
                    let swivel = swivel_star + self.side * TAU * s as f64 / SWIVELS as f64;
                    let p = Params { phi, gap, swivel, tilt: 0.0 };
                    let (goal, sols) = self.solve_for(ik, self.goal_beyond(surface, &p), &p);
                    for a in sols {
                        self.add(&a, goal, Some(p));
                    }
                }
            }
        }
    }

    /// Compass search from the most stable valid postures whose path clears
    /// — or, where the grid has fewer, from the postures nearest to valid:
    /// each step tries ± on every parameter and moves to the first probe
    /// that is better by [`objective`] (valid, more stable, path clear; or
    /// closer to valid); with no such probe the steps halve.
    pub(super) fn refine(&mut self, ik: &ArmIk) {
        let mut order: Vec<usize> = (0..self.out.len()).filter(|&i| self.params[i].is_some()).collect();
        order.sort_by(|&a, &b| objective(&self.out[a]).total_cmp(&objective(&self.out[b])).then(a.cmp(&b)));
        let mut centres: Vec<usize> = Vec::new();
        for i in order {
            if centres.len() >= REFINE_CENTERS || self.path_checks >= PATH_CHECK_BUDGET {
                break;
            }
            if self.out[i].status == Status::JointLimit {
                break;
            }
            // Distinct sides of the obstacle: not within a coarse step of a centre already taken.
            let pi = self.params[i].expect("filtered on parameters");
            let near = centres.iter().any(|&c| {
                let pc = self.params[c].expect("filtered on parameters");
                angle_gap(pi.phi, pc.phi) < TAU / DIRECTIONS as f64 * 1.01
                    && angle_gap(pi.swivel, pc.swivel) < TAU / SWIVELS as f64 * 1.01
            });
            if near {
                continue;
            }
            // A valid posture is a centre once its path clears; one that is
            // not valid (a repair start) is taken as it is.
            if self.out[i].status != Status::Valid || self.check_path(i) {
                centres.push(i);
            }
        }
        for c in centres {
            let mut best = c;
            let mut steps = REFINE_STEPS;
            for _ in 0..=REFINE_LEVELS {
                while let Some(next) = self.improve(ik, best, &steps) {
                    best = next;
                }
                if self.full() {
                    return;
                }
                steps = steps.map(|s| s * 0.5);
            }
        }
    }

    /// One compass step from candidate `from`: the first probe better than it.
    fn improve(&mut self, ik: &ArmIk, from: usize, steps: &[f64; 4]) -> Option<usize> {
        let p = self.params[from]?;
        let flex = self.out[from].pose[self.setup.arm.dofs[3]];
        let here = objective(&self.out[from]);
        for (k, &step) in steps.iter().enumerate() {
            for sign in [1.0, -1.0] {
                if self.stop() {
                    return None;
                }
                let mut q = p;
                match k {
                    0 => q.phi += sign * step,
                    1 => q.gap = (q.gap + sign * step).clamp(0.0, 1.0),
                    2 => q.swivel += self.side * sign * step,
                    _ => q.tilt = (q.tilt + sign * step).clamp(-MAX_TILT, MAX_TILT),
                }
                let (goal, sols) = self.solve(ik, &q);
                // The elbow branch nearest the centre's: the same family.
                let Some(a) = sols.into_iter().min_by(|x, y| (x[3] - flex).abs().total_cmp(&(y[3] - flex).abs()))
                else {
                    continue;
                };
                let i = self.add(&a, goal, Some(q));
                if objective(&self.out[i]) >= here {
                    continue;
                }
                // Better by itself: a valid one must also clear its path
                // (failing, it is `path_collides` and may still be better).
                if self.out[i].status != Status::Valid || self.check_path(i) || objective(&self.out[i]) < here {
                    return Some(i);
                }
            }
        }
        None
    }

    /// The last, finest stage: a pattern search in the four joint angles
    /// themselves from the [`POLISH_CENTRES`] most stable postures whose path
    /// clears, over every neighbour on the joint grid (so a valley along
    /// several joints at once is walked too), steps halving from
    /// [`POLISH_STEP_DEG`]. The descriptions above reach every side of the
    /// obstacle; this settles the optimum between them to a degree.
    pub(super) fn polish(&mut self) {
        // The polish has a path-check budget of its own.
        self.path_checks = 0;
        let mut order: Vec<usize> = (0..self.out.len())
            .filter(|&i| matches!(self.out[i].path, PathState::Promising | PathState::Clear))
            .collect();
        order.sort_by(|&a, &b| objective(&self.out[a]).total_cmp(&objective(&self.out[b])).then(a.cmp(&b)));
        let arm = self.setup.arm;
        // The elbow task keeps the forearm at q*'s flexion: only the shoulder moves.
        let n = match self.setup.point {
            TaskPoint::Hand => arm.dofs.len().min(4),
            TaskPoint::Elbow => arm.dofs.len().min(4) - 1,
        };
        // Every neighbour of the 3ⁿ − 1 about a posture (axes, then pairs,
        // triples, all four), fewest joints first.
        let mut probe_dirs: Vec<[f64; 4]> = (1..3usize.pow(n as u32))
            .map(|code| {
                let mut d = [0.0; 4];
                let mut c = code;
                for x in d.iter_mut().take(n) {
                    *x = [0.0, 1.0, -1.0][c % 3];
                    c /= 3;
                }
                d
            })
            .collect();
        probe_dirs.sort_by_key(|d| d.iter().filter(|x| **x != 0.0).count());
        for &c in order.iter().take(POLISH_CENTRES) {
            let mut best = c;
            let mut step = POLISH_STEP_DEG;
            while step >= POLISH_MIN_STEP_DEG {
                let mut moved = true;
                while moved {
                    moved = false;
                    let here = objective(&self.out[best]);
                    'probes: for dir in &probe_dirs {
                        if self.stop() {
                            return;
                        }
                        let mut pose = self.out[best].pose.clone();
                        for (k, &d) in arm.dofs.iter().enumerate() {
                            pose[d] += dir[k] * step;
                        }
                        let goal = self.out[best].target;
                        let i = self.add_pose(pose, goal, None);
                        if self.out[i].status == Status::Valid && objective(&self.out[i]) < here && self.check_path(i) {
                            best = i;
                            moved = true;
                            break 'probes;
                        }
                    }
                }
                step *= 0.5;
            }
        }
    }

    /// Without the closed form: the ring of targets reached by damped least
    /// squares, later gaps warm-started from the previous solution.
    pub(super) fn fallback(&mut self) {
        let sk = self.setup.sk;
        let mut frames = self.frames.clone();
        let mut seed = self.setup.q_star.to_vec();
        for k in alternating(DIRECTIONS) {
            let phi = TAU * k as f64 / DIRECTIONS as f64;
            seed.copy_from_slice(self.setup.q_star);
            for &gap in &FALLBACK_RINGS {
                if self.stop() {
                    return;
                }
                let goal = self.goal(&Params { phi, gap, swivel: 0.0, tilt: 0.0 });
                let (pose, _) =
                    solve_ik(sk, self.setup.arm, self.setup.point, &seed, self.setup.q_star, &goal, &mut frames);
                seed.copy_from_slice(&pose);
                self.add_pose(pose, goal, None);
            }
        }
    }
}

/// The smaller angle between two angles, radians in [0, π].
fn angle_gap(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(TAU);
    d.min(TAU - d)
}

/// 0, +1, −1, +2, −2, … modulo `n`: nearest the start first.
fn alternating(n: usize) -> impl Iterator<Item = usize> {
    (0..n).map(move |i| {
        let step = i.div_ceil(2);
        if i % 2 == 1 {
            step % n
        } else {
            (n - step) % n
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alternating_order_starts_at_zero_and_covers_every_index_once() {
        let v: Vec<usize> = alternating(12).collect();
        assert_eq!(v, vec![0, 1, 11, 2, 10, 3, 9, 4, 8, 5, 7, 6]);
        let mut s: Vec<usize> = alternating(6).collect();
        assert_eq!(s, vec![0, 1, 5, 2, 4, 3]);
        s.sort();
        assert_eq!(s, (0..6).collect::<Vec<_>>());
    }

    #[test]
    fn angle_gaps_wrap_round_the_turn() {
        assert!((angle_gap(0.1, TAU - 0.1) - 0.2).abs() < 1e-12);
        assert!((angle_gap(PI, -PI)).abs() < 1e-12);
        assert!((angle_gap(0.0, PI) - PI).abs() < 1e-12);
    }

    #[test]
    fn a_path_verdict_turns_a_valid_candidate_into_path_collides_with_the_reason() {
        let mut c = Candidate {
            pose: vec![],
            status: Status::Valid,
            reason: None,
            distance: 0.02,
            divergence_deg: Some(3.0),
            ellipsoid: None,
            eigenvalues: None,
            target: Point3::origin(),
            deviation: 0.0,
            path: PathState::Unchecked,
            shortfall: 0.0,
        };
        assert!(!mark_path(&mut c, PathVerdict::Collides { reason: "on the path: x".into(), reduces: true, at: None }));
        assert_eq!(c.status, Status::PathCollides);
        assert_eq!(c.path, PathState::Collides { reduces: true });
        assert_eq!(c.reason.as_deref(), Some("on the path: x"));
        assert_eq!(c.divergence_deg, Some(3.0), "the posture's own diagnostics stay");
    }
}
