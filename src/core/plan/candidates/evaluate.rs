//! Weighing one posture (see the parent module): its verdict by itself —
//! DOF limits, collisions, proximity, then mobility and divergence — its
//! record among the candidates, and its path checks.

use super::*;

impl Generator<'_, '_, '_> {
    /// Evaluates a posture and records it; with a divergence limit, checks
    /// the path of one that is acceptable and stops at the first that clears.
    pub(super) fn add(&mut self, angles: &ArmAngles, goal: Point3<f64>, params: Option<Params>) -> usize {
        let mut pose = self.setup.q_star.to_vec();
        for (k, &d) in self.setup.arm.dofs.iter().enumerate() {
            pose[d] = angles[k];
        }
        self.add_pose(pose, goal, params)
    }

    pub(super) fn add_pose(&mut self, pose: Vec<f64>, goal: Point3<f64>, params: Option<Params>) -> usize {
        // The same posture reached twice (two descriptions, two elbow
        // branches) is weighed once.
        let key: [i64; 4] = std::array::from_fn(|k| {
            self.setup.arm.dofs.get(k).map_or(0, |&d| (pose[d] / SAME_POSTURE_DEG).round() as i64)
        });
        if let Some(&i) = self.seen.get(&key) {
            return i;
        }
        let cand = self.evaluate(pose, goal);
        self.out.push(cand);
        self.params.push(params);
        let i = self.out.len() - 1;
        self.seen.insert(key, i);
        if let Some(limit) = self.setup.divergence_limit_deg {
            if self.out[i].status == Status::Valid
                && self.out[i].divergence_deg.is_some_and(|t| t <= limit)
                && self.check_path(i)
            {
                // Certified here, not at selection: a path that fails the
                // full check leaves the search going. The search still walks
                // through it as it would without a limit (it only passed
                // the quick check, as every posture the search walks
                // through); the verdict is recorded when the search ends.
                match self.path.check(&self.out[i].pose) {
                    PathVerdict::Clear => {
                        self.out[i].path = PathState::Clear;
                        self.accepted = Some(i);
                    }
                    verdict => {
                        if let PathVerdict::Collides { at: Some(at), .. } = &verdict {
                            self.failed_at.insert(i, *at);
                        }
                        self.uncertified.push((i, verdict))
                    }
                }
            }
        }
        i
    }

    /// Runs the path check of candidate `i` (once); whether it clears.
    pub(super) fn check_path(&mut self, i: usize) -> bool {
        match self.out[i].path {
            PathState::Clear | PathState::Promising => return true,
            PathState::Collides { .. } => return false,
            PathState::Unchecked => {}
        }
        if self.path_checks >= PATH_CHECK_BUDGET {
            return false;
        }
        self.path_checks += 1;
        match self.path.quick(&self.out[i].pose) {
            PathVerdict::Clear => {
                self.out[i].path = PathState::Promising;
                true
            }
            verdict => self.mark_failed(i, verdict),
        }
    }

    /// Records a failing path verdict on candidate `i`, and where it failed
    /// for the descents; `false`.
    pub(super) fn mark_failed(&mut self, i: usize, verdict: PathVerdict) -> bool {
        if let PathVerdict::Collides { at: Some(at), .. } = &verdict {
            self.failed_at.insert(i, *at);
        }
        mark_path(&mut self.out[i], verdict)
    }

    /// The posture's verdict by itself: limits, collisions, proximity, then
    /// mobility and divergence.
    pub(super) fn evaluate(&mut self, pose: Vec<f64>, goal: Point3<f64>) -> Candidate {
        let setup = self.setup;
        let sk = setup.sk;
        let arm = setup.arm;
        self.counters.candidates += 1;
        let deviation = arm.dofs.iter().map(|&d| (pose[d] - setup.q_star[d]).to_radians().powi(2)).sum::<f64>().sqrt();
        let mut cand = Candidate {
            pose,
            status: Status::Valid,
            reason: None,
            distance: f64::NAN,
            divergence_deg: None,
            ellipsoid: None,
            eigenvalues: None,
            target: goal,
            deviation,
            path: PathState::Unchecked,
            shortfall: 0.0,
        };
        for &d in &arm.dofs {
            let (j, k) = sk.dof_owner(d);
            let dof = &sk.joints[j].dofs[k];
            let v = cand.pose[d];
            if v < dof.min_deg - LIMIT_SLACK_DEG || v > dof.max_deg + LIMIT_SLACK_DEG {
                cand.status = Status::JointLimit;
                cand.reason = Some(format!(
                    "{}.{} = {:.1}° outside [{}, {}]",
                    sk.joints[j].name, dof.name, v, dof.min_deg, dof.max_deg
                ));
                break;
            }
        }
        forward_subtree(sk, &cand.pose, &mut self.frames, &arm.joints);
        // Only the arm's capsules move (here and in the descents' probes):
        // the rest are q*'s, as `Generator::new` made them.
        for &l in &arm.limbs {
            let limb = &sk.limbs[l];
            self.caps[l] = Capsule::of(limb, &self.frames.joint[limb.joint]);
        }
        let target = setup.target(&self.caps);
        self.counters.queries += 1;
        cand.distance = target.separation(&self.caps[setup.limb]);
        if cand.status != Status::Valid {
            return cand;
        }
        for pair in setup.pairs {
            if pair_distance_lower_bound(pair, &self.caps, setup.obstacles) >= setup.clearance {
                continue;
            }
            self.counters.queries += 1;
            let d = pair_separation(pair, &self.caps, setup.obstacles);
            if d < setup.clearance {
                cand.status = Status::Collides;
                cand.shortfall = setup.clearance - d;
                let other = match pair.other {
                    Other::Obstacle(o) => setup.obstacles[o].id.as_str(),
                    Other::Limb(b) => sk.limbs[b].name.as_str(),
                };
                cand.reason = Some(format!(
                    "{} within {:.4} m of {} (clearance {} m)",
                    sk.limbs[pair.limb].name, d, other, setup.clearance
                ));
                return cand;
            }
        }
        if cand.distance > setup.proximity {
            cand.status = Status::TooFar;
            cand.shortfall = cand.distance - setup.proximity;
            cand.reason = Some(format!(
                "{} passes {:.4} m from the obstacle (proximity {} m)",
                sk.limbs[setup.limb].name, cand.distance, setup.proximity
            ));
            return cand;
        }
        let m = preference(sk, arm, &self.frames, setup.point);
        let closest = target.closest_point(&m.point);
        cand.divergence_deg = Some(divergence_of(m.ellipsoid, &m.eigenvectors, &(closest - m.point)));
        cand.ellipsoid = Some(m.ellipsoid);
        cand.eigenvalues = Some(m.eigenvalues);
        cand
    }
}
