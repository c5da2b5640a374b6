//! The figure's placement in the world (docs/contract.md §2.4, §3 step 1):
//! a root transform per input keyframe — where the figure's own frame (the
//! parent frame of its root joint) stands and how it is turned — and how it
//! moves between keyframes. Obstacles stay where the client put them, in
//! world coordinates; the figure is placed among them, so every distance the
//! planner measures is a world distance at one instant.
//!
//! Between two input keyframes the position moves linearly and the rotation
//! by slerp (the shortest arc at constant angular speed). Linear and not the
//! joints' spline, on purpose: the root's path is the client's (a game's
//! locomotion drives it), and the planner must not bend it. A keyframe the
//! planner inserts carries the root interpolated at its time; a linear or
//! slerp segment split at one of its own points is the same motion, so an
//! insertion leaves the root's motion exactly as it was. Speeds are constant
//! per segment, which gives verification (step 9) exact speed bounds.

use crate::core::kinematics::chain;
use crate::core::skeleton::Skeleton;
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// Below this |cos| distance from 1 (half-angle about 1.4e-6 rad) two
/// rotations are interpolated by normalised linear interpolation: slerp's
/// `sin θ` denominator would lose every digit there, and the two paths
/// differ by far less than a rounding error.
const SLERP_LINEAR_BELOW: f64 = 1e-12;

/// The figure's root transform over time (see the module documentation).
#[derive(Debug, Clone, PartialEq)]
pub struct Placement {
    /// Key times, seconds, strictly increasing; one entry for a placement
    /// that never changes.
    times: Vec<f64>,
    /// The root transform at each key time: figure frame → world.
    keys: Vec<Isometry3<f64>>,
}

impl Default for Placement {
    fn default() -> Self {
        Self::origin()
    }
}

impl Placement {
    /// The figure at the world origin, unturned: the placement of a request
    /// that gives no root transform.
    pub fn origin() -> Self {
        Self::fixed(Isometry3::identity())
    }

    /// The figure standing still at `iso`.
    pub fn fixed(iso: Isometry3<f64>) -> Self {
        Self { times: vec![0.0], keys: vec![iso] }
    }

    /// A root transform `keys[k]` at `times[k]` (strictly increasing; the
    /// validated request guarantees it), interpolated between them.
    ///
    /// # Panics
    /// When the two lengths differ or there are no keys (a bug of the caller).
    pub fn keyed(times: Vec<f64>, keys: Vec<Isometry3<f64>>) -> Self {
        assert!(!keys.is_empty() && times.len() == keys.len(), "one time per key, at least one");
        Self { times, keys }
    }

    /// The same motion seen from `frame` (a world pose): every key
    /// premultiplied by its inverse, a key equal to `frame` becoming the
    /// identity exactly. Position and slerp interpolation commute with it,
    /// so `relative_to(f).at(t) = f⁻¹ · at(t)` at every `t`.
    pub fn relative_to(&self, frame: &Isometry3<f64>) -> Self {
        let inverse = frame.inverse();
        let keys = self.keys.iter().map(|k| if k == frame { Isometry3::identity() } else { inverse * k }).collect();
        Self { times: self.times.clone(), keys }
    }

    /// The key times, seconds.
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// The root transforms at the key times.
    pub fn keys(&self) -> &[Isometry3<f64>] {
        &self.keys
    }

    /// Whether this is [`Placement::origin`]: every computation then runs as
    /// for a figure that was never placed, bit for bit.
    pub fn is_origin(&self) -> bool {
        self.keys.iter().all(|k| *k == Isometry3::identity())
    }

    /// Whether the root transform changes over time.
    pub fn is_moving(&self) -> bool {
        self.keys.windows(2).any(|w| w[0] != w[1])
    }

    /// The root transform at `t` (clamped to the key times): position
    /// linear, rotation slerp between the keys around `t`; exactly a key at
    /// its own time.
    pub fn at(&self, t: f64) -> Isometry3<f64> {
        let n = self.keys.len();
        if n == 1 || t <= self.times[0] {
            return self.keys[0];
        }
        if t >= self.times[n - 1] {
            return self.keys[n - 1];
        }
        let i = self.times.partition_point(|&x| x <= t) - 1;
        let s = (t - self.times[i]) / (self.times[i + 1] - self.times[i]);
        interpolate(&self.keys[i], &self.keys[i + 1], s)
    }

    /// `at(t) · rel`: a frame given relative to the figure, in the world.
    /// `rel` itself, bit for bit, at the origin.
    pub fn place(&self, t: f64, rel: &Isometry3<f64>) -> Isometry3<f64> {
        if self.is_origin() {
            *rel
        } else {
            self.at(t) * rel
        }
    }

    /// Largest linear speed (m/s) of the root's origin and largest angular
    /// speed (rad/s) of its rotation over `[ta, tb]`: each is constant on a
    /// key segment, so this is the largest over the segments `[ta, tb]`
    /// overlaps (zero for a root that does not move there).
    pub fn speeds(&self, ta: f64, tb: f64) -> (f64, f64) {
        let (mut lin, mut ang) = (0.0_f64, 0.0_f64);
        for i in 0..self.keys.len().saturating_sub(1) {
            let (t0, t1) = (self.times[i], self.times[i + 1]);
            if t1 <= ta || t0 >= tb {
                continue;
            }
            let h = t1 - t0;
            let (a, b) = (&self.keys[i], &self.keys[i + 1]);
            lin = lin.max((b.translation.vector - a.translation.vector).norm() / h);
            ang = ang.max(rotation_angle(&a.rotation, &b.rotation) / h);
        }
        (lin, ang)
    }
}

/// Position linear, rotation slerp, at fraction `s` of the way from `a` to `b`.
pub fn interpolate(a: &Isometry3<f64>, b: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
    if s <= 0.0 {
        return *a;
    }
    if s >= 1.0 {
        return *b;
    }
    let p = a.translation.vector + (b.translation.vector - a.translation.vector) * s;
    Isometry3::from_parts(Translation3::from(p), slerp(&a.rotation, &b.rotation, s))
}

/// Spherical linear interpolation along the shorter arc, at fraction `s`
/// (exactly `a` at 0 and `b` at 1): constant angular speed, the rotation
/// glTF's `LINEAR` interpolation prescribes.
pub fn slerp(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>, s: f64) -> UnitQuaternion<f64> {
    if s <= 0.0 {
        return *a;
    }
    if s >= 1.0 {
        return *b;
    }
    let qa = a.into_inner().coords;
    let mut qb = b.into_inner().coords;
    let mut cos = qa.dot(&qb);
    // q and −q are one rotation: take the nearer, so the arc is the shorter.
    if cos < 0.0 {
        qb = -qb;
        cos = -cos;
    }
    let q = if cos > 1.0 - SLERP_LINEAR_BELOW {
        qa + (qb - qa) * s
    } else {
        let half = cos.min(1.0).acos();
        let sin = half.sin();
        qa * (((1.0 - s) * half).sin() / sin) + qb * ((s * half).sin() / sin)
    };
    UnitQuaternion::new_normalize(Quaternion::from(q))
}

/// The angle (radians, 0 to π) of the rotation taking `a` to `b`: what a
/// slerp between them turns. From the half-angle's sine and cosine both
/// (`atan2`), which keeps full relative precision for small angles, where an
/// arccosine of the cosine alone would lose half the digits — and a speed
/// bound must not round a small turn down to none.
pub fn rotation_angle(a: &UnitQuaternion<f64>, b: &UnitQuaternion<f64>) -> f64 {
    let d = a.inverse() * b;
    2.0 * d.imag().norm().atan2(d.scalar().abs())
}

// ---------------------------------------------------------------------------
// Reach: what the figure's arms can touch at all
// ---------------------------------------------------------------------------

/// The figure's root joint: its origin, in the figure frame, and how far
/// from it any point of an arm limb can be, over every posture.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reach {
    /// The root joint's origin in the figure frame (its offset), metres.
    pub centre: Vector3<f64>,
    /// Radius about it that holds every arm limb in every posture, metres:
    /// the offsets down each arm limb's chain plus the limb's own reach.
    pub radius: f64,
}

impl Reach {
    /// The reach of `sk`'s arms.
    pub fn of(sk: &Skeleton) -> Self {
        let root = sk.root();
        let radius = sk
            .arms
            .iter()
            .flat_map(|a| a.limbs.iter())
            .map(|&l| {
                let limb = &sk.limbs[l];
                let c = chain(sk, limb.joint);
                let offsets: f64 = c.iter().skip(1).map(|&j| sk.joints[j].offset.norm()).sum();
                offsets + limb.start.coords.norm().max(limb.end.coords.norm()) + limb.radius
            })
            .fold(0.0, f64::max);
        Self { centre: sk.joints[root].offset, radius }
    }

    /// The smallest gap (metres, 0 when they meet) between the reach ball,
    /// carried along `placement` with every world position multiplied by
    /// `scale`, and the box `[mins, maxs]` multiplied by `scale`: how far
    /// out of the arms' reach the box lies if the client's world units
    /// were `scale` metres each. Sampled at the keys and evenly between
    /// them (the centre moves on a curve when the root turns), so a gap is
    /// approximate to a sample's spacing — for a warning, not a certificate.
    pub fn gap(&self, placement: &Placement, (mins, maxs): (Point3<f64>, Point3<f64>), scale: f64) -> f64 {
        const PER_SEGMENT: usize = 16;
        let (lo, hi) = (mins.coords * scale, maxs.coords * scale);
        let box_gap = |p: Vector3<f64>| {
            let d = Vector3::from_fn(|i, _| (lo[i] - p[i]).max(p[i] - hi[i]).max(0.0));
            d.norm()
        };
        let centre = |iso: &Isometry3<f64>| iso.translation.vector * scale + iso.rotation * self.centre;
        let keys = placement.keys();
        let mut best = box_gap(centre(&keys[0]));
        for w in keys.windows(2) {
            for k in 1..=PER_SEGMENT {
                let iso = interpolate(&w[0], &w[1], k as f64 / PER_SEGMENT as f64);
                best = best.min(box_gap(centre(&iso)));
            }
        }
        (best - self.radius).max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::skeleton::builtin;
    use std::f64::consts::PI;

    fn iso(p: [f64; 3], axis: Vector3<f64>, angle: f64) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(Vector3::from(p)),
            UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle),
        )
    }

    #[test]
    fn keys_are_exact_and_the_root_moves_linearly_between_them() {
        let a = iso([0.0, 0.0, 0.0], Vector3::y(), 0.0);
        let b = iso([2.0, 0.0, -1.0], Vector3::y(), PI / 2.0);
        let p = Placement::keyed(vec![1.0, 3.0], vec![a, b]);
        assert_eq!(p.at(1.0), a);
        assert_eq!(p.at(3.0), b);
        assert_eq!(p.at(-5.0), a, "clamped before");
        assert_eq!(p.at(9.0), b, "clamped after");
        let m = p.at(1.5);
        assert!((m.translation.vector - Vector3::new(0.5, 0.0, -0.25)).norm() < 1e-15);
        // A quarter of the way through a 90° turn about +Y: 22.5°.
        let expect = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), PI / 8.0);
        assert!(m.rotation.angle_to(&expect) < 1e-12, "{}", m.rotation.angle_to(&expect));
        let (lin, ang) = p.speeds(1.0, 3.0);
        assert!((lin - 5f64.sqrt() / 2.0).abs() < 1e-15);
        assert!((ang - PI / 4.0).abs() < 1e-12, "{ang}");
        assert_eq!(p.speeds(3.0, 4.0), (0.0, 0.0), "no segment there");
    }

    #[test]
    fn slerp_keeps_a_constant_angular_speed_on_the_shorter_arc() {
        let a = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.3);
        let b = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 2.0);
        let total = rotation_angle(&a, &b);
        for k in 1..10 {
            let s = k as f64 / 10.0;
            let q = slerp(&a, &b, s);
            assert!((rotation_angle(&a, &q) - s * total).abs() < 1e-12, "s = {s}");
            assert!((rotation_angle(&q, &b) - (1.0 - s) * total).abs() < 1e-12, "s = {s}");
        }
        // −b is the same rotation: the same path.
        let nb = UnitQuaternion::new_unchecked(-b.into_inner());
        assert!(slerp(&a, &nb, 0.4).angle_to(&slerp(&a, &b, 0.4)) < 1e-12);
        assert_eq!(slerp(&a, &b, 0.0), a);
        assert_eq!(slerp(&a, &b, 1.0), b);
        // Nearly equal rotations: no division by a vanishing sine.
        let c = a * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 1e-9);
        let q = slerp(&a, &c, 0.5);
        assert!((rotation_angle(&a, &q) - 0.5e-9).abs() < 1e-15);
    }

    #[test]
    fn splitting_a_segment_at_its_own_point_leaves_the_motion_unchanged() {
        let a = iso([0.0, 0.0, 0.0], Vector3::new(1.0, 2.0, 0.5), 0.2);
        let b = iso([1.0, -2.0, 3.0], Vector3::new(-1.0, 0.0, 1.0), 2.5);
        let whole = Placement::keyed(vec![0.0, 1.0], vec![a, b]);
        let mid = whole.at(0.3);
        let split = Placement::keyed(vec![0.0, 0.3, 1.0], vec![a, mid, b]);
        for k in 0..=50 {
            let t = k as f64 / 50.0;
            let (x, y) = (whole.at(t), split.at(t));
            assert!((x.translation.vector - y.translation.vector).norm() < 1e-14, "t = {t}");
            assert!(x.rotation.angle_to(&y.rotation) < 1e-7, "t = {t}: {}", x.rotation.angle_to(&y.rotation));
        }
    }

    #[test]
    fn the_origin_places_nothing() {
        let p = Placement::origin();
        assert!(p.is_origin() && !p.is_moving());
        let rel = iso([0.1, 0.2, 0.3], Vector3::z(), 0.7);
        assert_eq!(p.place(0.5, &rel), rel);
        assert!(!Placement::fixed(iso([1.0, 0.0, 0.0], Vector3::y(), 0.0)).is_origin());
    }

    #[test]
    fn the_reach_holds_the_arms_of_the_built_in_figure() {
        let sk = builtin("adult-50th").unwrap();
        let r = Reach::of(&sk);
        // By hand from docs/skeleton.md: pelvis → thorax 0.15, → shoulder
        // |(0.2, 0.325, 0)|, upper arm 0.365, forearm 0.285, the hand's
        // reach plus its radius.
        let hand = sk.limbs.iter().find(|l| l.name == "r_hand").unwrap();
        let by_hand = sk.joints.iter().find(|j| j.name == "thorax").unwrap().offset.norm()
            + (0.2f64.powi(2) + 0.325f64.powi(2)).sqrt()
            + 0.365
            + 0.285
            + hand.end.coords.norm().max(hand.start.coords.norm())
            + hand.radius;
        assert!((r.radius - by_hand).abs() < 1e-12, "{} vs {by_hand}", r.radius);
        // A box 0.5 m beyond the reach, straight up from the root joint.
        let top = r.centre.y + r.radius + 0.5;
        let b = (Point3::new(-0.1, top, -0.1), Point3::new(0.1, top + 0.2, 0.1));
        assert!((r.gap(&Placement::origin(), b, 1.0) - 0.5).abs() < 1e-12);
        // Read in centimetres, the same numbers are a box near the floor.
        assert_eq!(r.gap(&Placement::origin(), b, 0.01), 0.0);
    }
}
