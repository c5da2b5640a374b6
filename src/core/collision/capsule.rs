//! Limb capsules (docs/contract.md §2): a limb's segment in world
//! coordinates and its radius, with the queries the planner makes of them.

use crate::core::kinematics::Frames;
use crate::core::skeleton::{Limb, Skeleton};
use nalgebra::{Isometry3, Point3, Vector3};
use parry3d_f64::bounding_volume::Aabb;
use parry3d_f64::query::{self, PointQuery, Ray, RayCast};
use parry3d_f64::shape::{Capsule as ParryCapsule, Segment};

// ---------------------------------------------------------------------------
// Limb capsules
// ---------------------------------------------------------------------------

/// A limb's collision capsule in world coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// Segment start.
    pub a: Point3<f64>,
    /// Segment end.
    pub b: Point3<f64>,
    /// Radius.
    pub r: f64,
}

impl Capsule {
    /// The capsule of `limb` when its carrying joint's world frame is `frame`:
    /// the one place a limb capsule is built.
    pub fn of(limb: &Limb, frame: &Isometry3<f64>) -> Capsule {
        Capsule { a: frame * limb.start, b: frame * limb.end, r: limb.radius }
    }

    /// Signed distance between two capsules: segment distance minus radii.
    pub fn distance(&self, other: &Capsule) -> f64 {
        let s1 = Segment::new(self.a, self.b);
        let s2 = Segment::new(other.a, other.b);
        query::details::distance_segment_segment(&Isometry3::identity(), &s1, &s2) - self.r - other.r
    }

    /// The point of this capsule closest to `p`.
    pub fn closest_point(&self, p: &Point3<f64>) -> Point3<f64> {
        ParryCapsule::new(self.a, self.b, self.r).project_local_point(p, true).point
    }

    /// The point of the capsule's segment closest to `p`.
    pub fn segment_point(&self, p: &Point3<f64>) -> Point3<f64> {
        let ab = self.b - self.a;
        let len2 = ab.norm_squared();
        if len2 <= 0.0 {
            return self.a;
        }
        let t = ((p - self.a).dot(&ab) / len2).clamp(0.0, 1.0);
        self.a + ab * t
    }

    /// First hit of a ray against this capsule.
    pub fn cast_ray(&self, origin: &Point3<f64>, dir: &Vector3<f64>, max: f64) -> Option<f64> {
        ParryCapsule::new(self.a, self.b, self.r).cast_local_ray(&Ray::new(*origin, *dir), max, true)
    }

    /// How far the capsule reaches from `from` along the unit vector `u`.
    pub fn extent(&self, from: &Point3<f64>, u: &Vector3<f64>) -> f64 {
        (self.a - from).dot(u).max((self.b - from).dot(u)) + self.r
    }

    /// Bounding box.
    pub(super) fn aabb(&self) -> Aabb {
        // Component by component: the generic `inf`/`sup` were a tenth of
        // a plan's work, this bound being the most frequent query of all.
        let (a, b, r) = (&self.a, &self.b, self.r);
        Aabb::new(
            Point3::new(a.x.min(b.x) - r, a.y.min(b.y) - r, a.z.min(b.z) - r),
            Point3::new(a.x.max(b.x) + r, a.y.max(b.y) + r, a.z.max(b.z) + r),
        )
    }

    /// A lower bound of [`Capsule::distance`] from bounding boxes.
    pub fn distance_lower_bound(&self, other: &Capsule) -> f64 {
        aabb_gap(&self.aabb(), &other.aabb())
    }

    /// Bounding box corners (mins, maxs).
    pub fn bounds(&self) -> (Point3<f64>, Point3<f64>) {
        let b = self.aabb();
        (b.mins, b.maxs)
    }
}

/// Euclidean gap between two boxes (0 when they overlap).
pub(super) fn aabb_gap(a: &Aabb, b: &Aabb) -> f64 {
    let mut s = 0.0;
    for k in 0..3 {
        let g = (b.mins[k] - a.maxs[k]).max(a.mins[k] - b.maxs[k]).max(0.0);
        s += g * g;
    }
    s.sqrt()
}

/// World capsules of every limb at the given frames, into `out`.
pub fn capsules_into(sk: &Skeleton, frames: &Frames, out: &mut Vec<Capsule>) {
    out.clear();
    out.extend(sk.limbs.iter().map(|l| Capsule::of(l, &frames.joint[l.joint])));
}
