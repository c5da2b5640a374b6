//! Helpers shared by the core's unit tests.

use crate::core::ik::{ArmAngles, FLEXION};

/// Deterministic pseudo-random numbers for test poses (xorshift64), in [0, 1).
pub struct Rng(pub u64);

impl Rng {
    /// The next number.
    pub fn next(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// Two random poses of the built-in figure a second apart (every DOF
/// within its limits), the figure walking 0.95 m and turning 0.9 rad about
/// a tilted axis meanwhile; no obstacle, default options.
pub fn walking_scene(seed: u64) -> crate::core::scene::Scene {
    use crate::core::placement::Placement;
    use crate::core::scene::{Keyframe, Options, Scene};
    use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};
    let sk = crate::core::skeleton::builtin("adult-50th").expect("built in");
    let mut rng = Rng(seed);
    let mut pose = || -> Vec<f64> {
        let mut q = vec![0.0; sk.dof_count];
        for j in &sk.joints {
            for (k, d) in j.dofs.iter().enumerate() {
                q[j.dof(k)] = d.min_deg + (d.max_deg - d.min_deg) * rng.next();
            }
        }
        q
    };
    let keyframes =
        vec![Keyframe { time: 0.0, pose: pose(), given: vec![] }, Keyframe { time: 1.0, pose: pose(), given: vec![] }];
    let turn = |a: f64| UnitQuaternion::from_axis_angle(&Unit::new_normalize(Vector3::new(0.3, 1.0, 0.2)), a);
    let placement = Placement::keyed(
        vec![0.0, 1.0],
        vec![
            Isometry3::from_parts(Translation3::new(0.0, 0.0, 0.0), turn(0.0)),
            Isometry3::from_parts(Translation3::new(0.8, 0.1, -0.5), turn(0.9)),
        ],
    );
    Scene { skeleton: std::sync::Arc::new(sk), keyframes, obstacles: vec![], placement, options: Options::default() }
}

/// The built-in figure moving its right arm from `from` to `to` over one
/// second (`r_shoulder`'s three DOFs in declared order, then `r_elbow`'s
/// first, degrees; every other DOF at 0) past `obstacles`, default options: the
/// examples' scenes, built without the request layer.
pub fn arm_scene(
    from: ArmAngles,
    to: ArmAngles,
    obstacles: &[crate::core::collision::ObstacleSpec],
) -> crate::core::scene::Scene {
    use crate::core::collision::Obstacle;
    use crate::core::placement::Placement;
    use crate::core::scene::{Keyframe, Options, Scene};
    let sk = crate::core::skeleton::builtin("adult-50th").expect("built in");
    let pose = |a: ArmAngles| -> Vec<f64> {
        let mut q = vec![0.0; sk.dof_count];
        let shoulder = &sk.joints[sk.joint_index("r_shoulder").expect("built in")];
        let elbow = &sk.joints[sk.joint_index("r_elbow").expect("built in")];
        q[shoulder.pose_span()].copy_from_slice(&a[..FLEXION]);
        q[elbow.first_dof] = a[FLEXION];
        q
    };
    let keyframes = vec![
        Keyframe { time: 0.0, pose: pose(from), given: vec![] },
        Keyframe { time: 1.0, pose: pose(to), given: vec![] },
    ];
    let obstacles =
        Obstacle::from_specs(obstacles, &crate::core::limits::Limits::default()).expect("valid test obstacles");
    Scene {
        skeleton: std::sync::Arc::new(sk),
        keyframes,
        obstacles,
        placement: Placement::default(),
        options: Options::default(),
    }
}
