//! Collision geometry: obstacles, limb capsules and the distance queries
//! between them (docs/contract.md §3 step 2). Distances to cylinders, balls
//! and capsules are closed-form (`closed_form`); every other query comes
//! from parry3d. This is the only module that touches parry, so an upgrade
//! of it (0.26+ moved from nalgebra to glam) stays local.
//!
//! Distances are *signed*: positive is the gap between surfaces, negative
//! the penetration depth. A limb is a capsule: its segment in world
//! coordinates and its radius.
//!
//! - `obstacle` — obstacles as clients send them, validated into parry shapes;
//! - `closed_form` — segment distances to cylinders, balls and capsules;
//! - `capsule` — limb capsules and their queries;
//! - this file — the checked pairs and what a limb can hit.

mod capsule;
mod closed_form;
mod obstacle;

pub use capsule::{capsules_into, Capsule};
pub use obstacle::{unit_quaternion, Obstacle, ObstacleSpec, ShapeSpec};

use crate::core::skeleton::{typed_index, LimbId, Skeleton};
use nalgebra::{Point3, Vector3};

// ---------------------------------------------------------------------------
// What a limb can hit
// ---------------------------------------------------------------------------

typed_index!(
    /// An obstacle of a scene: its position in the request's obstacles
    /// ([`Scene::obstacles`](crate::core::scene::Scene::obstacles)), a typed
    /// index as the skeleton's are ([`LimbId`]).
    ObstacleId
);

/// The other side of a contact: a scene obstacle or a body limb.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Other {
    /// One of the request's obstacles.
    Obstacle(ObstacleId),
    /// One of the skeleton's limbs (self-collision).
    Limb(LimbId),
}

/// One checked pair: an arm limb and what it must keep clear of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub struct Pair {
    /// The arm limb.
    pub limb: LimbId,
    /// The obstacle or body limb.
    pub other: Other,
}

/// Every pair the planner checks (docs/contract.md §3 step 2): each arm limb
/// against each obstacle and, with self-collision, the non-adjacent limbs.
pub fn pairs(sk: &Skeleton, obstacle_count: usize, self_collision: bool) -> Vec<Pair> {
    let mut v = Vec::new();
    for arm in &sk.arms {
        for &l in &arm.limbs {
            for o in 0..obstacle_count {
                v.push(Pair { limb: l, other: Other::Obstacle(ObstacleId(o)) });
            }
        }
    }
    if self_collision {
        v.extend(sk.self_pairs.iter().map(|&(a, b)| Pair { limb: a, other: Other::Limb(b) }));
    }
    v
}

/// Signed distance of a pair at the given capsules.
pub fn pair_distance(pair: &Pair, caps: &[Capsule], obstacles: &[Obstacle]) -> f64 {
    match pair.other {
        Other::Obstacle(o) => obstacles[o].distance(&caps[pair.limb]),
        Other::Limb(b) => caps[pair.limb].distance(&caps[b]),
    }
}

/// [`pair_distance`] without penetration depth (see [`Obstacle::separation`]).
pub fn pair_separation(pair: &Pair, caps: &[Capsule], obstacles: &[Obstacle]) -> f64 {
    match pair.other {
        Other::Obstacle(o) => obstacles[o].separation(&caps[pair.limb]),
        Other::Limb(b) => caps[pair.limb].distance(&caps[b]),
    }
}

/// A cheap lower bound of [`pair_distance`].
pub fn pair_distance_lower_bound(pair: &Pair, caps: &[Capsule], obstacles: &[Obstacle]) -> f64 {
    match pair.other {
        Other::Obstacle(o) => obstacles[o].distance_lower_bound(&caps[pair.limb]),
        Other::Limb(b) => caps[pair.limb].distance_lower_bound(&caps[b]),
    }
}

/// A target the candidate generator works around: an obstacle or a body limb.
#[derive(Debug, Clone, Copy)]
pub enum Target<'a> {
    /// A scene obstacle.
    Obstacle(&'a Obstacle),
    /// A body limb's capsule.
    Limb(Capsule),
}

impl Target<'_> {
    /// The point of the target closest to `p`.
    pub fn closest_point(&self, p: &Point3<f64>) -> Point3<f64> {
        match self {
            Target::Obstacle(o) => o.closest_point(p),
            Target::Limb(c) => c.closest_point(p),
        }
    }

    /// The point of the target's core (see [`Obstacle::core_point`]) closest to `p`.
    pub fn core_point(&self, p: &Point3<f64>) -> Point3<f64> {
        match self {
            Target::Obstacle(o) => o.core_point(p),
            Target::Limb(c) => c.segment_point(p),
        }
    }

    /// First hit of a ray against the target.
    pub fn cast_ray(&self, origin: &Point3<f64>, dir: &Vector3<f64>, max: f64) -> Option<f64> {
        match self {
            Target::Obstacle(o) => o.cast_ray(origin, dir, max),
            Target::Limb(c) => c.cast_ray(origin, dir, max),
        }
    }

    /// How far the target reaches from `from` along the unit vector `u`.
    pub fn extent(&self, from: &Point3<f64>, u: &Vector3<f64>) -> f64 {
        match self {
            Target::Obstacle(o) => o.extent(from, u),
            Target::Limb(c) => c.extent(from, u),
        }
    }

    /// Signed distance from a limb capsule, without penetration depth
    /// (see [`Obstacle::separation`]).
    pub fn separation(&self, cap: &Capsule) -> f64 {
        match self {
            Target::Obstacle(o) => o.separation(cap),
            Target::Limb(c) => c.distance(cap),
        }
    }

    /// Bounding box corners.
    pub fn bounds(&self) -> (Point3<f64>, Point3<f64>) {
        match self {
            Target::Obstacle(o) => o.bounds(),
            Target::Limb(c) => c.bounds(),
        }
    }
}
