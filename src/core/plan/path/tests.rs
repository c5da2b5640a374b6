//! Tests of the path check's closed forms (see the parent module).

use super::*;
use crate::core::collision::ObstacleId;
use crate::core::skeleton::JointId;

#[test]
fn overshoot_is_the_cubic_s_interior_extreme_past_the_limit() {
    // Keyframes 0, 90, 80 at t = 0, 1, 2, zero end velocities: the C2
    // spline's velocity at t = 1 is 3(80 − 0)/4 = 60°/s, so the second
    // piece is the Hermite cubic from 90 (slope 60) to 80 (slope 0), whose
    // velocity 240u² − 300u + 60 vanishes at u = 1/4, where it reaches
    // 0.84375·90 + 0.140625·60 + 0.15625·80 = 96.875°.
    let values: [&[f64]; 3] = [&[0.0], &[90.0], &[80.0]];
    let spline = Spline::interpolate(&[0.0, 1.0, 2.0], &values);
    let (over, between) = overshoot(&spline, 0, -10.0, 90.0);
    assert!((over - 6.875).abs() < 1e-9, "{over}");
    assert_eq!(between, [1.0, 2.0]);
    // Within limits it is 0.
    assert_eq!(overshoot(&spline, 0, -10.0, 100.0).0, 0.0);
    // Below the lower limit alike (the mirrored motion).
    let values: [&[f64]; 3] = [&[0.0], &[-90.0], &[-80.0]];
    let spline = Spline::interpolate(&[0.0, 1.0, 2.0], &values);
    assert!((overshoot(&spline, 0, -90.0, 10.0).0 - 6.875).abs() < 1e-9);
}

#[test]
fn a_certificate_covers_an_interval_only_where_every_instant_in_it_was_checked() {
    let (a, b) = (
        Pair { limb: LimbId(7), other: Other::Obstacle(ObstacleId(0)) },
        Pair { limb: LimbId(8), other: Other::Limb(LimbId(0)) },
    );
    let c = Certificate {
        times: vec![0.0, 0.25, 0.5, 0.75, 1.0],
        pairs: vec![a, b],
        // b was not held to the clearance at 0.75 (it collided there before).
        checked: vec![vec![true, true], vec![true, true], vec![true, true], vec![true, false], vec![true, true]],
    };
    let samples = [0.0, 0.5, 1.0];
    assert_eq!(c.covers(a, &samples), [true, true]);
    assert_eq!(c.covers(b, &samples), [true, false], "an unchecked instant inside the second");
    assert_eq!(c.covers(b, &[0.0, 0.75, 1.0]), [false, false], "an unchecked end");
    assert_eq!(c.covers(a, &[0.1, 0.5, 1.0]), [false, true], "an end that is not a checked instant");
    assert_eq!(c.covers(a, &[0.0, 1.0]), [true]);
    assert_eq!(
        c.covers(Pair { limb: LimbId(9), other: Other::Obstacle(ObstacleId(0)) }, &samples),
        [false, false],
        "a pair not checked"
    );
}

/// The right arm of a Cy-like motion past `obstacles` (the examples'
/// keyframes), with what a path check of it needs.
struct Fixture {
    scene: crate::core::scene::Scene,
    chains: Vec<Vec<JointId>>,
    levers: Vec<Vec<f64>>,
    root_levers: Vec<f64>,
    spline: Spline,
    samples: Vec<f64>,
}

impl Fixture {
    fn new(obstacles: &[crate::core::collision::ObstacleSpec]) -> Self {
        Self::moving([20.0, 20.0, 0.0, 30.0], [60.0, -20.0, 40.0, 60.0], obstacles)
    }

    /// The right arm from `from` to `to` (its model DOFs) past `obstacles`.
    fn moving(from: [f64; 4], to: [f64; 4], obstacles: &[crate::core::collision::ObstacleSpec]) -> Self {
        use crate::core::kinematics::chain;
        use crate::core::plan::verify::{lever_arms, root_lever_arms};
        let scene = crate::core::testing::arm_scene(from, to, obstacles);
        let sk = &*scene.skeleton;
        let chains: Vec<Vec<JointId>> = sk.limbs.iter().map(|l| chain(sk, l.joint)).collect();
        let (levers, root_levers) = (lever_arms(sk, &chains), root_lever_arms(sk, &chains));
        let poses: Vec<&[f64]> = scene.keyframes.iter().map(|k| k.pose.as_slice()).collect();
        let spline = Spline::interpolate(&[0.0, 1.0], &poses);
        let samples = crate::core::plan::detect::sample_times(0.0, 1.0, 20);
        Self { scene, chains, levers, root_levers, spline, samples }
    }

    /// The Cy-like scene's pole (the example's cylinder) in the arm's way.
    fn pole() -> Self {
        Self::new(&Self::pole_spec())
    }

    fn pole_spec() -> Vec<crate::core::collision::ObstacleSpec> {
        use crate::core::collision::{ObstacleSpec, ShapeSpec};
        vec![ObstacleSpec {
            id: "pole".into(),
            shape: ShapeSpec::Cylinder { radius: 0.04, half_height: 0.5 },
            position: [-0.2, 0.987, 0.4015],
            rotation: None,
        }]
    }

    /// Every pair the right arm is in, the body's included.
    fn arm_pairs(&self) -> Vec<Pair> {
        crate::core::collision::pairs(&self.scene.skeleton, self.scene.obstacles.len(), true)
            .into_iter()
            .filter(|p| crate::core::plan::correct::involves(self.arm(), p))
            .collect()
    }

    fn arm(&self) -> &Arm {
        self.scene.skeleton.arms.iter().find(|a| a.name == "right").expect("built-in right arm")
    }

    /// The check of a via point at 0.45 s against the first obstacle,
    /// over `pairs`.
    fn check(&self, pairs: &[Pair]) -> PathCheck<'_> {
        self.check_with(pairs, None)
    }

    /// [`Fixture::check`] given the placements at the samples (and which
    /// joints move), as detection hands them over.
    fn check_with<'s>(&'s self, pairs: &[Pair], sampled: Option<Sampled<'s>>) -> PathCheck<'s> {
        let motion = Motion {
            placement: &self.scene.placement,
            levers: &self.levers,
            root_levers: &self.root_levers,
            chains: &self.chains,
        };
        let (sk, obstacles) = (&*self.scene.skeleton, &self.scene.obstacles);
        PathCheck::new(
            sk,
            self.arm(),
            obstacles,
            pairs,
            Other::Obstacle(ObstacleId(0)),
            0.005,
            &self.spline,
            &self.samples,
            0.45,
            1e-3,
            motion,
            sampled,
        )
    }

    /// The figure at each sample, placed whole, as detection places it.
    fn placements(&self) -> Vec<(Frames, Vec<Capsule>)> {
        let sk = &*self.scene.skeleton;
        self.samples
            .iter()
            .map(|&t| {
                let f = crate::core::kinematics::forward(sk, &self.spline.eval(t));
                let mut c = Vec::new();
                capsules_into(sk, &f, &mut c);
                (f, c)
            })
            .collect()
    }

    /// A via posture at 0.45 s with the arm's model DOFs drawn across their range.
    fn random_pose(&self, rng: &mut crate::core::testing::Rng) -> Vec<f64> {
        let sk = &*self.scene.skeleton;
        let mut pose = self.spline.eval(0.45);
        for &d in &self.arm().dofs {
            let (j, k) = sk.dof_owner(d);
            let dof = &sk.joints[j].dofs[k];
            pose[d] = dof.min_deg + (dof.max_deg - dof.min_deg) * rng.next();
        }
        pose
    }
}

#[test]
fn the_arm_s_speed_bounds_hold_along_trials_that_swing_it_widely() {
    // Via postures drawn across the arm's whole range make the
    // re-interpolated arm swing fast; each arm limb's capsule ends, placed
    // densely along the trial, move no faster than the bound of their
    // interval, and the bound from where the limbs are is below the one
    // from the chain's reach somewhere (else this test would not try it).
    let fx = Fixture::new(&[]);
    let (sk, arm, spline) = (&*fx.scene.skeleton, fx.arm(), &fx.spline);
    let mut check = fx.check(&[]);
    let mut rng = crate::core::testing::Rng(7);
    let mut tighter = 0;
    for _ in 0..8 {
        let pose = fx.random_pose(&mut rng);
        let trial = check.trial(&pose);
        let mut reach = Vec::new();
        for i in 0..check.times.len() {
            let t = check.times[i].0;
            check.place(&trial, i, t);
            check.reach_into(&mut reach);
        }
        let speeds = check.speeds(&trial, &reach);
        let loose = check.speeds(&trial, &vec![f64::INFINITY; reach.len()]);
        for i in 0..check.times.len() - 1 {
            let (ta, tb) = (check.times[i].0, check.times[i + 1].0);
            let steps = 40;
            let h = (tb - ta) / steps as f64;
            let mut prev: Option<Vec<Capsule>> = None;
            for s in 0..=steps {
                let t = ta + h * s as f64;
                for &l in &arm.limbs {
                    check.place_pair_at(&trial, t, Pair { limb: l, other: Other::Obstacle(ObstacleId(0)) });
                }
                let caps: Vec<Capsule> = arm.limbs.iter().map(|&l| check.work_caps[l]).collect();
                // Each limb's reach from each model DOF's joint, from the
                // whole figure's forward kinematics at t.
                let mut q = spline.eval(t);
                let arm_q = trial.eval(t);
                for (k, &d) in arm.dofs.iter().enumerate() {
                    q[d] = arm_q[k];
                }
                let frames = crate::core::kinematics::forward(sk, &q);
                let arm_speed: Vec<f64> =
                    (0..arm.dofs.len()).map(|k| max_speed(&trial, k, ta, tb).to_radians()).collect();
                let stride = arm.limbs.len() * arm.dofs.len();
                for (n, &l) in arm.limbs.iter().enumerate() {
                    for k in 0..arm.dofs.len() {
                        let o = frames.joint[sk.dof_owner(arm.dofs[k]).0].translation.vector;
                        let c = &caps[n];
                        let r = (c.a.coords - o).norm().max((c.b.coords - o).norm()) + c.r;
                        let at = |i: usize| reach[i * stride + n * arm.dofs.len() + k];
                        let bound = check.reach_bound(l, k, &arm_speed, (at(i), at(i + 1)), tb - ta, i);
                        assert!(r <= bound + 1e-12, "limb {l:?}, DOF {k} at {t}: reach {r} > {bound}");
                    }
                }
                if let Some(prev) = prev {
                    for (n, &l) in arm.limbs.iter().enumerate() {
                        let v = (caps[n].a - prev[n].a).norm().max((caps[n].b - prev[n].b).norm()) / h;
                        assert!(v <= speeds[i][l] * (1.0 + 1e-9) + 1e-12, "limb {l:?} at {t}: {v} > {}", speeds[i][l]);
                    }
                }
                prev = Some(caps);
            }
            tighter += arm.limbs.iter().filter(|&&l| speeds[i][l] < 0.9 * loose[i][l]).count();
        }
    }
    assert!(tighter > 100, "the bound from where the limbs are was tighter in only {tighter} intervals");
}

#[test]
fn a_path_screened_out_at_a_new_collision_is_one_the_full_check_calls_colliding_and_not_partial() {
    // Random via postures for a Cy-like contact, with the body checked:
    // where a full check found a new collision, any other posture the
    // screen rejects there must be rejected by the full check too, as no
    // partial correction; and the screen must have rejected some.
    let fx = Fixture::pole();
    let arm_pairs = fx.arm_pairs();
    let mut check = fx.check(&arm_pairs);
    let mut rng = crate::core::testing::Rng(11);
    let mut places: Vec<Watch> = Vec::new();
    let mut screened = 0;
    for _ in 0..300 {
        let pose = fx.random_pose(&mut rng);
        let screen = check.screen(&pose, &places);
        let full = check.check(&pose);
        if let Some(verdict) = screen {
            screened += 1;
            assert!(matches!(verdict, PathVerdict::Collides { reduces: false, .. }));
            assert!(matches!(full, PathVerdict::Collides { reduces: false, .. }), "screened out but {full:?}");
        }
        if let Some(w) = check.new_collision_at(&full) {
            if !places.contains(&w) {
                places.push(w);
            }
        }
    }
    assert!(screened >= 20, "the screen rejected only {screened} paths");
}

#[test]
fn watched_differences_from_the_linearised_motion_are_those_of_full_placements() {
    // At random via postures of a Cy-like motion, the differences of every
    // watched place for a small step of each model DOF (as a descent's
    // Jacobian takes them) agree with those of watching the stepped pose
    // itself, placed in full — at checked instants and between them, for
    // the obstacle, the body's limbs and a DOF's limit.
    let fx = Fixture::pole();
    let arm = fx.arm();
    let arm_pairs = fx.arm_pairs();
    let mut check = fx.check(&arm_pairs);
    let instants: Vec<f64> = check.times.iter().map(|x| x.0).filter(|&t| t > 0.2 && t < 0.7).step_by(3).collect();
    let mut watches: Vec<Watch> = Vec::new();
    for &pair in &arm_pairs {
        for &t in instants.iter().chain(&[0.3333, 0.5555]) {
            watches.push(Watch::Pair { pair, t });
        }
    }
    watches.extend((0..arm.dofs.len()).map(|k| Watch::Limit { k }));
    let steps = [1e-3, -1e-3, 1e-3, 1e-3];
    let mut rng = crate::core::testing::Rng(5);
    let (mut moved, mut worst, mut skipped) = (0, 0.0_f64, 0);
    for _ in 0..20 {
        let pose = fx.random_pose(&mut rng);
        let mut base = Vec::new();
        check.watch(&pose, &watches, f64::NEG_INFINITY, &mut base);
        let mut diffs = Vec::new();
        check.watch_differences(&pose, &watches, &steps, f64::NEG_INFINITY, &mut diffs);
        // Left out below a floor only where the step cannot lift the
        // shortfall to it: the rows a hinge at the floor makes are the same.
        let floor = -0.02;
        let mut floored = Vec::new();
        check.watch_differences(&pose, &watches, &steps, floor, &mut floored);
        for (m, (&(x, dx), &(fx, fdx))) in diffs.iter().zip(&floored).enumerate() {
            assert_eq!(x, fx, "watch {m}: the shortfall itself");
            if fdx != dx {
                assert_eq!(fdx, [0.0; 4], "watch {m}: left out, or the same");
                assert!(dx.iter().all(|d| x + d < floor) && x < floor, "watch {m} left out at {x} + {dx:?}");
                skipped += 1;
            }
        }
        let mut stepped: Vec<Vec<f64>> = Vec::new();
        for (k, &h) in steps.iter().enumerate() {
            let mut p = pose.clone();
            p[arm.dofs[k]] += h;
            let mut out = Vec::new();
            check.watch(&p, &watches, f64::NEG_INFINITY, &mut out);
            stepped.push(out);
        }
        for (m, &(x, dx)) in diffs.iter().enumerate() {
            assert_eq!(x, base[m], "watch {m}: the shortfall itself");
            for k in 0..steps.len() {
                let full = stepped[k][m] - base[m];
                worst = worst.max((dx[k] - full).abs());
                assert!((dx[k] - full).abs() <= 1e-9, "watch {:?}, DOF {k}: {} against {full}", watches[m], dx[k]);
                moved += usize::from(full.abs() > 1e-7);
            }
        }
    }
    assert!(moved > 500, "only {moved} differences were not negligible (worst error {worst:e})");
    // After a watch at one pose, a watch a step away with a floor leaves
    // out only places whose bound stays below it, each bound above the
    // exact shortfall; the differences there are then those of the exact
    // placements wherever the floor does not make them flat.
    let (floor, mut bounded) = (-0.01, 0);
    for _ in 0..20 {
        let pose = fx.random_pose(&mut rng);
        let mut near = pose.clone();
        for &d in &arm.dofs {
            near[d] += 4.0 * (rng.next() - 0.5);
        }
        let mut exact = Vec::new();
        check.watch(&near, &watches, f64::NEG_INFINITY, &mut exact);
        let mut exact_diffs = Vec::new();
        check.watch_differences(&near, &watches, &steps, f64::NEG_INFINITY, &mut exact_diffs);
        check.watch(&pose, &watches, f64::NEG_INFINITY, &mut Vec::new());
        let mut out = Vec::new();
        check.watch(&near, &watches, floor, &mut out);
        let mut diffs = Vec::new();
        check.watch_differences(&near, &watches, &steps, floor, &mut diffs);
        for m in 0..watches.len() {
            if out[m] != exact[m] {
                assert!(exact[m] <= out[m] && out[m] < floor, "watch {m}: {} bounds {}?", out[m], exact[m]);
                bounded += 1;
            }
            let (x, dx) = exact_diffs[m];
            if diffs[m].1 != dx {
                assert_eq!(diffs[m].1, [0.0; 4], "watch {m}: left out, or the same");
                assert!(dx.iter().all(|d| x + d < floor) && x < floor, "watch {m} left out at {x} + {dx:?}");
            }
        }
    }
    assert!(bounded > 50, "only {bounded} watched places were bounded rather than placed");
    assert!(skipped > 50, "only {skipped} watched places were left out below the floor");
}

#[test]
fn a_check_from_detection_s_placements_judges_as_one_that_places_everything() {
    // The arm is still before the correction (a correction of an arm that
    // rests against the pole): every trial moves limbs the animation left
    // still. From detection's placements, with only the moving joints
    // recomputed between the samples and the still ones reused, the
    // verdicts are those of a check that places the whole figure itself.
    use crate::core::plan::detect::moving_joints;
    let fx = Fixture::moving([40.0, 30.0, 0.0, 60.0], [40.0, 30.0, 0.0, 60.0], &Fixture::pole_spec());
    for fx in [fx, Fixture::pole()] {
        let pairs = fx.arm_pairs();
        let placements = fx.placements();
        let moving = moving_joints(&fx.scene.skeleton, &fx.spline);
        let mut own = fx.check(&pairs);
        let mut given = fx.check_with(&pairs, Some(Sampled { placements: &placements, moving: Some(&moving) }));
        let mut rng = crate::core::testing::Rng(11);
        let mut clear = 0;
        for _ in 0..40 {
            let pose = fx.random_pose(&mut rng);
            let verdict = own.check(&pose);
            clear += usize::from(verdict == PathVerdict::Clear);
            assert_eq!(given.check(&pose), verdict);
            assert_eq!(given.quick(&pose), own.quick(&pose));
            // Between the checked instants too: every pair's limbs where
            // the certificate's midpoints place them.
            let trial = own.trial(&pose);
            let t = rng.next();
            for &pair in &pairs {
                own.place_pair_at(&trial, t, pair);
                given.place_pair_at(&trial, t, pair);
                for l in place::pair_limbs(pair) {
                    assert_eq!(given.work_caps[l], own.work_caps[l], "limb {l:?} at {t}");
                }
            }
        }
        assert!(clear > 0 && clear < 40, "{clear} of 40 clear: the trials test both verdicts");
    }
}
