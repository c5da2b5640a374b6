//! The oracle's search over the arm's four model DOFs (see the parent module).

use super::*;

impl<'a> Problem<'a> {
    /// The most stable valid posture: a full grid over the DOF limits, then
    /// refinement around the best cells; the path check runs on statically
    /// valid postures in increasing θ until one passes.
    pub(super) fn search(&self) -> Search {
        let mut stats = Stats::default();
        let mut cache = PathCache::default();
        let started = Instant::now();
        let mut pool = self.grid(&mut stats);
        stats.grid_s = started.elapsed().as_secs_f64();
        self.rank(&mut pool);
        let mut grid_best = self.first_passing(&pool, &mut cache, &mut stats).map(|i| pool[i].clone());
        // Refinement seeds: the most stable grid cells whatever their path,
        // then the most stable ones whose path is clear, each kind at most
        // one per neighbourhood of the task point. Valid postures come in
        // pockets a few degrees wide, cut out by the path rule between
        // postures that touch O and postures whose path sweeps through it:
        // seeds from one pocket only miss the others. The neighbourhood is
        // the task point's, not the angles', since many postures share a
        // task point (and, for the elbow, often θ): the swivel of the hand
        // task, the shoulder rotation and elbow of the elbow task.
        let point = |q4: &[f64; 4]| -> V3 {
            let f = self.frames(&self.pose(q4));
            match self.task {
                TaskPoint::Elbow => v3(&f.origin(self.arm.elbow)),
                TaskPoint::Hand => {
                    let l = &self.sk.limbs[self.arm.hand_point_limb];
                    v3(&f.point(l.joint, &l.end))
                }
            }
        };
        let mut seeds: Vec<[f64; 4]> = Vec::new();
        let mut taken: Vec<V3> = Vec::new();
        for c in &pool {
            if seeds.len() >= REFINE_SEEDS {
                break;
            }
            let x = point(&c.q4);
            if taken.iter().all(|y| norm(&sub(&x, y)) > SEED_SEPARATION_M) {
                seeds.push(c.q4);
                taken.push(x);
            }
        }
        let mut taken: Vec<V3> = Vec::new();
        let mut tried = 0;
        for c in &pool {
            if taken.len() >= CLEAR_SEEDS || tried >= CLEAR_SEED_CHECKS {
                break;
            }
            let x = point(&c.q4);
            if taken.iter().any(|y| norm(&sub(&x, y)) <= SEED_SEPARATION_M) {
                continue;
            }
            tried += 1;
            if self.first_passing(std::slice::from_ref(c), &mut cache, &mut stats).is_some() {
                taken.push(x);
                if !seeds.contains(&c.q4) {
                    seeds.push(c.q4);
                }
            }
        }
        let started = Instant::now();
        let mut seeded: Vec<V3> = seeds.iter().map(&point).collect();
        for seed in seeds {
            self.refine(seed, &mut pool, &mut cache, &mut stats);
        }
        // A second round from what the first found: the most stable
        // postures more stable than its best, valid but for their path, away
        // from every seed so far — the edges of pockets the first round's
        // lattices came near.
        self.rank(&mut pool);
        if let Some(b) = self.first_passing(&pool, &mut cache, &mut stats).map(|i| pool[i].theta) {
            let mut more = Vec::new();
            for c in pool.iter().take(SECOND_ROUND_SCAN) {
                if c.theta >= b - SECOND_ROUND_GAIN_DEG || more.len() >= SECOND_ROUND_SEEDS {
                    break;
                }
                let x = point(&c.q4);
                if seeded.iter().all(|y| norm(&sub(&x, y)) > SEED_SEPARATION_M) {
                    more.push(c.q4);
                    seeded.push(x);
                }
            }
            for seed in more {
                self.refine(seed, &mut pool, &mut cache, &mut stats);
            }
        }
        stats.refine_s = started.elapsed().as_secs_f64();
        self.rank(&mut pool);
        let mut best = self.first_passing(&pool, &mut cache, &mut stats).map(|i| pool[i].clone());
        // What is reported is the library's θ.
        for b in best.iter_mut().chain(grid_best.iter_mut()) {
            let library = self.theta(&self.frames(&self.pose(&b.q4)));
            stats.note_fast_theta(b.theta, library);
            b.theta = library;
        }
        Search { best, grid_best, stats }
    }

    /// Grid values of each DOF: its limits split evenly into steps of at
    /// most [`GRID_STEP_DEG`], both limits included.
    pub(super) fn grid_values(&self) -> [Vec<f64>; 4] {
        self.limits.map(|(lo, hi)| {
            let n = ((hi - lo) / GRID_STEP_DEG).ceil().max(1.0) as usize;
            (0..=n).map(|i| if i == n { hi } else { lo + (hi - lo) * i as f64 / n as f64 }).collect()
        })
    }

    /// The full grid: every combination of the four DOFs' grid values, as
    /// four plain nested loops. The limits hold by construction; the rest
    /// is rejected cheapest first.
    pub(super) fn grid(&self, stats: &mut Stats) -> Vec<Found> {
        let [flexion, abduction, rotation, elbow] = self.grid_values();
        let mut pool = Vec::new();
        let mut q = self.q_star.clone();
        let mut f = self.frames_star.clone();
        // How far any point of the hand-point limb can be from the elbow: the
        // elbow flexion turns it about an axis through the elbow, so this
        // does not depend on the flexion.
        let reach = {
            let c = &self.caps_star[self.arm.hand_point_limb];
            let e = v3(&self.frames_star.origin(self.arm.elbow));
            norm(&sub(&c.a, &e)).max(norm(&sub(&c.b, &e))) + c.r
        };
        let o = &self.obstacles[self.o];
        for &shoulder_flexion in &flexion {
            for &shoulder_abduction in &abduction {
                for &shoulder_rotation in &rotation {
                    // The shoulder's three DOFs place the upper arm and the elbow.
                    q[self.dofs[0]] = shoulder_flexion;
                    q[self.dofs[1]] = shoulder_abduction;
                    q[self.dofs[2]] = shoulder_rotation;
                    q[self.dofs[3]] = elbow[0];
                    forward_subtree(self.sk, &q, &mut f, &self.arm.joints);
                    stats.shoulder_cells += 1;
                    let caps = self.arm_caps(&f, &self.caps_star);
                    // Rejections that hold for every elbow flexion: the upper
                    // arm hits an obstacle or the body off the arm,
                    if !self.limb_clear(&caps, self.arm.upper, true) {
                        continue;
                    }
                    // or the task limb cannot come within proximity of O.
                    match self.task {
                        TaskPoint::Elbow => {
                            if !self.proximity_ok(&caps) {
                                continue;
                            }
                        }
                        TaskPoint::Hand => {
                            let e = v3(&f.origin(self.arm.elbow));
                            if norm(&sub(&v3(&o.closest_point(&e)), &e)) - reach > self.proximity {
                                continue;
                            }
                        }
                    }
                    // The elbow flexion turns the hand-point limb about the
                    // flexion's world axis through the elbow: where it goes,
                    // without kinematics, to skip flexions that leave it out
                    // of reach of O (by the obstacle's hull: a lower bound).
                    let hinge = v3(&f.origin(self.arm.elbow));
                    let axis = {
                        let a = f.dof_axis[self.dofs[3]];
                        [a.x, a.y, a.z]
                    };
                    let hand = caps[self.arm.hand_point_limb];
                    for &elbow_flexion in &elbow {
                        if self.task == TaskPoint::Hand {
                            let turn = (elbow_flexion - elbow[0]).to_radians();
                            let moved = Limb {
                                a: rotate_about(&hand.a, &hinge, &axis, turn),
                                b: rotate_about(&hand.b, &hinge, &axis, turn),
                                r: hand.r,
                                h: hand.h,
                            };
                            if o.distance_bounds(&moved).0 > self.proximity + 1e-9 {
                                stats.skipped_by_hinge += 1;
                                continue;
                            }
                        }
                        q[self.dofs[3]] = elbow_flexion;
                        forward_subtree(self.sk, &q, &mut f, &self.below_elbow);
                        stats.evaluated += 1;
                        if let Some(theta) = self.statically_valid(&f, true, stats) {
                            pool.push(Found {
                                q4: [shoulder_flexion, shoulder_abduction, shoulder_rotation, elbow_flexion],
                                theta,
                            });
                        }
                    }
                }
            }
        }
        stats.grid_valid = pool.len();
        pool
    }

    /// Refinement from a grid cell, step halving down to at most
    /// [`FINEST_STEP_DEG`]: first a 9×9×9×9 lattice at a quarter of the
    /// grid step (reaching the neighbouring cells), then 3×3×3×3 lattices at each
    /// halved step around the current centre. The centre moves to the
    /// lattice's most stable posture that passes the path check (while none
    /// has, to its most stable static one).
    pub(super) fn refine(&self, seed: [f64; 4], pool: &mut Vec<Found>, cache: &mut PathCache, stats: &mut Stats) {
        let g = self.grid_values();
        let mut step = [0, 1, 2, 3].map(|k| g[k][1] - g[k][0]);
        let mut centre = seed;
        let mut chain_best = f64::INFINITY;
        let mut first = true;
        while step.iter().any(|&s| s > FINEST_STEP_DEG) {
            let offsets: Vec<f64> = if first {
                step = step.map(|s| (s / FIRST_LATTICE_DIVISIONS as f64).max(FINEST_STEP_DEG));
                let r = FIRST_LATTICE_REACH as i32;
                (-r..=r).map(f64::from).collect()
            } else {
                step = step.map(|s| (s / 2.0).max(FINEST_STEP_DEG));
                vec![-1.0, 0.0, 1.0]
            };
            first = false;
            let mut level = Vec::new();
            for &a in &offsets {
                for &b in &offsets {
                    for &c in &offsets {
                        for &d in &offsets {
                            let q4 = [
                                centre[0] + a * step[0],
                                centre[1] + b * step[1],
                                centre[2] + c * step[2],
                                centre[3] + d * step[3],
                            ];
                            if !self.within_limits(&q4) {
                                continue;
                            }
                            stats.evaluated += 1;
                            if let Some(theta) = self.statically_valid(&self.frames(&self.pose(&q4)), false, stats) {
                                level.push(Found { q4, theta });
                            }
                        }
                    }
                }
            }
            self.rank(&mut level);
            // Only postures more stable than the chain's best can move it.
            let better: Vec<Found> = level.iter().filter(|c| c.theta < chain_best).cloned().collect();
            match self.first_passing(&better, cache, stats) {
                Some(i) => {
                    chain_best = better[i].theta;
                    centre = better[i].q4;
                }
                None if chain_best.is_infinite() => {
                    if let Some(c) = level.first() {
                        centre = c.q4;
                    }
                }
                None => {}
            }
            pool.extend(level);
        }
    }

    /// Sorts by θ; equal θ (to 1e-9°: the elbow task's θ, for one, does not
    /// depend on the shoulder rotation or the elbow) by the distance from q*.
    pub(super) fn rank(&self, postures: &mut [Found]) {
        let star = self.model_dofs(&self.q_star);
        let key = |c: &Found| {
            let deviation: f64 = (0..4).map(|k| (c.q4[k] - star[k]).powi(2)).sum();
            ((c.theta * 1e9).round() as i64, deviation)
        };
        postures.sort_by(|a, b| {
            let (ka, kb) = (key(a), key(b));
            ka.0.cmp(&kb.0).then(ka.1.total_cmp(&kb.1))
        });
    }

    /// Index of the first posture of `sorted` whose path is clear.
    pub(super) fn first_passing(&self, sorted: &[Found], cache: &mut PathCache, stats: &mut Stats) -> Option<usize> {
        sorted.iter().position(|c| {
            let key = c.q4.map(f64::to_bits);
            if let Some(&ok) = cache.verdicts.get(&key) {
                return ok;
            }
            stats.path_checks += 1;
            let failure = self.path_failure(&self.pose(&c.q4), &cache.hot, false);
            if let Some((s, _)) = failure.as_ref().filter(|(s, _)| *s != usize::MAX) {
                let s = *s;
                cache.hot.retain(|&h| h != s);
                cache.hot.insert(0, s);
                cache.hot.truncate(HOT_SAMPLES);
            }
            cache.verdicts.insert(key, failure.is_none());
            failure.is_none()
        })
    }
}

/// Path-check results by posture (the bits of its four angles), and the
/// samples where the latest failures were found.
#[derive(Default)]
pub(super) struct PathCache {
    pub(super) verdicts: HashMap<[u64; 4], bool>,
    pub(super) hot: Vec<usize>,
}

/// How many recent failing samples the path check tries first.
pub(super) const HOT_SAMPLES: usize = 4;

#[derive(Clone, Debug)]
pub(super) struct Found {
    pub(super) q4: [f64; 4],
    pub(super) theta: f64,
}

#[derive(Default, Debug)]
pub(super) struct Stats {
    pub(super) shoulder_cells: usize,
    pub(super) skipped_by_hinge: usize,
    pub(super) gimbal_locked: usize,
    pub(super) evaluated: usize,
    pub(super) grid_valid: usize,
    pub(super) valid_seen: usize,
    pub(super) path_checks: usize,
    pub(super) grid_s: f64,
    pub(super) refine_s: f64,
    /// Fast θ against the library's: how many compared, the largest
    /// difference, and the postures where they differ beyond rounding.
    pub(super) fast_checked: usize,
    pub(super) fast_worst: f64,
    pub(super) fast_mismatches: Vec<(f64, f64)>,
}

impl Stats {
    pub(super) fn note_fast_theta(&mut self, fast: f64, library: f64) {
        self.fast_checked += 1;
        let d = (fast - library).abs();
        self.fast_worst = self.fast_worst.max(d);
        if d > FAST_THETA_TOLERANCE_DEG {
            self.fast_mismatches.push((fast, library));
        }
    }
}

pub(super) struct Search {
    pub(super) best: Option<Found>,
    pub(super) grid_best: Option<Found>,
    pub(super) stats: Stats,
}

pub(super) fn posture(q4: &[f64; 4]) -> String {
    format!("[{:7.2} {:7.2} {:7.2} {:7.2}]", q4[0], q4[1], q4[2], q4[3])
}
