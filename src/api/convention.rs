//! The client's coordinate convention (docs/contract.md §1, §2.7): the axes
//! and unit of every world-space number of a plan request and its answer,
//! converted here, at the edge, so the core only ever sees glTF axes and
//! metres.
//!
//! | `convention` | handedness | up | forward (the figure faces) | the figure's left | unit |
//! |---|---|---|---|---|---|
//! | `gltf` (default) | right | +Y | +Z | +X | metre |
//! | `unity` | left | +Y | +Z | −X | metre |
//! | `unreal` | left | +Z | +X | −Y | centimetre |
//!
//! Each is a signed permutation of the glTF axes (`unity` mirrors X, as the
//! Khronos UnityGLTF and glTFast importers do; `unreal` takes the figure's
//! forward as +X, an actor's forward) and a scale. Converted: obstacle
//! positions, rotations and shapes, keyframe roots, `clearance` and
//! `proximity` on the way in; roots, frame rotations and candidate distances
//! on the way out. Points convert as `p' = A p / s`; rotations as
//! `R' = A R Aᵀ`, i.e. the quaternion `(det A · A v, w)`; sizes by the
//! scale; a mesh's triangles swap two corners when `A` mirrors, so they keep
//! facing outwards. Primitive shapes keep their meaning: a cylinder or
//! capsule runs along its local *up* axis (Y, or Z for `unreal`), a box's
//! half extents are along the convention's local axes.
//!
//! Not converted: joint angles (each is about its DOF's own axis), times,
//! and an inline skeleton, which is the figure's own definition and is
//! always written in glTF axes and metres (as `GET /v1/skeletons` returns
//! it).
//!
//! This module converts values — points, rotations, lengths, shapes, texts
//! — and knows neither the request nor the answer: each walks its own
//! world-space numbers through it (`PlanRequest::convert_to_gltf`,
//! [`Plan::convert_to`](crate::api::response::Plan::convert_to)).

use crate::core::collision::{ObstacleSpec, ShapeSpec};
use serde::{Deserialize, Serialize};

/// The axes and unit of a request's world-space numbers.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Convention {
    /// Right-handed, +Y up, the figure faces +Z, metres: the core's own.
    #[default]
    Gltf,
    /// Left-handed, +Y up, the figure faces +Z (its left is −X), metres.
    Unity,
    /// Left-handed, +Z up, the figure faces +X (its left is −Y), centimetres.
    Unreal,
}

/// How glTF axes are read off a convention's: glTF component `i` is
/// `SIGN[i] · client[PERM[i]]`.
struct Axes {
    perm: [usize; 3],
    sign: [f64; 3],
}

impl Convention {
    /// Every convention's JSON name, for messages.
    pub const NAMES: [&'static str; 3] = ["gltf", "unity", "unreal"];

    /// Its JSON name.
    pub fn name(self) -> &'static str {
        match self {
            Convention::Gltf => "gltf",
            Convention::Unity => "unity",
            Convention::Unreal => "unreal",
        }
    }

    /// The length unit's name, for messages.
    pub fn unit(self) -> &'static str {
        match self {
            Convention::Unreal => "centimetres",
            _ => "metres",
        }
    }

    /// Client length units per metre.
    pub fn units_per_metre(self) -> f64 {
        match self {
            Convention::Unreal => 100.0,
            _ => 1.0,
        }
    }

    fn axes(self) -> Axes {
        match self {
            Convention::Gltf => Axes { perm: [0, 1, 2], sign: [1.0, 1.0, 1.0] },
            // glTF (x, y, z) = (−x, y, z).
            Convention::Unity => Axes { perm: [0, 1, 2], sign: [-1.0, 1.0, 1.0] },
            // glTF x (the figure's left) = −right = −y; up = z; forward = x.
            Convention::Unreal => Axes { perm: [1, 2, 0], sign: [-1.0, 1.0, 1.0] },
        }
    }

    /// Whether the axes are mirrored relative to glTF's (left-handed).
    fn mirrors(self) -> bool {
        self != Convention::Gltf
    }

    /// A length in client units, in metres. Division by 100 (not
    /// multiplication by 0.01) is correctly rounded: a bound in centimetres
    /// lands exactly on the same bound in metres.
    pub fn length_in(self, x: f64) -> f64 {
        match self {
            Convention::Unreal => x / 100.0,
            _ => x,
        }
    }

    /// A length in metres, in client units.
    pub fn length_out(self, x: f64) -> f64 {
        match self {
            Convention::Unreal => x * 100.0,
            _ => x,
        }
    }

    /// A client point or vector, in glTF axes and metres.
    pub fn point_in(self, p: [f64; 3]) -> [f64; 3] {
        let a = self.axes();
        [0, 1, 2].map(|i| self.length_in(a.sign[i] * p[a.perm[i]]))
    }

    /// A glTF point or vector (metres), in client axes and units.
    pub fn point_out(self, p: [f64; 3]) -> [f64; 3] {
        let a = self.axes();
        let mut out = [0.0; 3];
        for i in 0..3 {
            out[a.perm[i]] = self.length_out(a.sign[i] * p[i]);
        }
        out
    }

    /// A glTF direction (a unit vector, or any vector without a length
    /// unit), in client axes: turned, not scaled.
    pub fn direction_out(self, v: [f64; 3]) -> [f64; 3] {
        let a = self.axes();
        let mut out = [0.0; 3];
        for i in 0..3 {
            out[a.perm[i]] = a.sign[i] * v[i];
        }
        out
    }

    /// Half extents along the client's local axes, along glTF's (metres).
    fn extents_in(self, h: [f64; 3]) -> [f64; 3] {
        let a = self.axes();
        [0, 1, 2].map(|i| self.length_in(h[a.perm[i]]))
    }

    /// A client rotation quaternion `[x, y, z, w]`, in glTF axes: the
    /// vector part turns like an axis of rotation (a pseudo-vector).
    pub fn quaternion_in(self, q: [f64; 4]) -> [f64; 4] {
        let a = self.axes();
        let det = if self.mirrors() { -1.0 } else { 1.0 };
        let v = [0, 1, 2].map(|i| det * a.sign[i] * q[a.perm[i]]);
        [v[0], v[1], v[2], q[3]]
    }

    /// A glTF rotation quaternion, in client axes.
    pub fn quaternion_out(self, q: [f64; 4]) -> [f64; 4] {
        let a = self.axes();
        let det = if self.mirrors() { -1.0 } else { 1.0 };
        let mut out = [0.0, 0.0, 0.0, q[3]];
        for i in 0..3 {
            out[a.perm[i]] = det * a.sign[i] * q[i];
        }
        out
    }

    /// An obstacle in glTF axes and metres.
    pub(crate) fn obstacle_in(self, o: &ObstacleSpec) -> ObstacleSpec {
        let l = |x: f64| self.length_in(x);
        let shape = match &o.shape {
            ShapeSpec::Cylinder { radius, half_height } => {
                ShapeSpec::Cylinder { radius: l(*radius), half_height: l(*half_height) }
            }
            ShapeSpec::Capsule { radius, half_height } => {
                ShapeSpec::Capsule { radius: l(*radius), half_height: l(*half_height) }
            }
            ShapeSpec::Sphere { radius } => ShapeSpec::Sphere { radius: l(*radius) },
            ShapeSpec::Box { half_extents } => ShapeSpec::Box { half_extents: self.extents_in(*half_extents) },
            ShapeSpec::Convex { points } => {
                ShapeSpec::Convex { points: points.iter().map(|&p| self.point_in(p)).collect() }
            }
            ShapeSpec::Mesh { vertices, indices } => ShapeSpec::Mesh {
                vertices: vertices.iter().map(|&p| self.point_in(p)).collect(),
                // A mirror turns a triangle's winding over: swap two corners back.
                indices: indices.iter().map(|&[a, b, c]| if self.mirrors() { [a, c, b] } else { [a, b, c] }).collect(),
            },
        };
        ObstacleSpec {
            id: o.id.clone(),
            shape,
            position: self.point_in(o.position),
            rotation: o.rotation.map(|q| self.quaternion_in(q)),
        }
    }

    /// `text` — a candidate's reason or a warning's message, which the
    /// planner writes in metres, every length as a number followed by
    /// ` m` — with each such length in this convention's unit, to as many
    /// significant digits. Metric conventions give it back as it is.
    pub fn text_out(self, text: &str) -> String {
        let per_metre = self.units_per_metre();
        if per_metre == 1.0 {
            return text.to_string();
        }
        let symbol = "cm";
        // Decimal places a length loses in the unit: 2 for centimetres.
        let shift = per_metre.log10().round() as usize;
        let mut out = String::with_capacity(text.len() + 8);
        let mut rest = text;
        while !rest.is_empty() {
            let Some((len, decimals)) = length_at(rest) else {
                let c = rest.chars().next().expect("non-empty");
                out.push(c);
                rest = &rest[c.len_utf8()..];
                continue;
            };
            let (number, after) = rest.split_at(len);
            let unit_follows = after.strip_prefix(" m").is_some_and(|a| !a.starts_with(char::is_alphanumeric));
            let starts_word = out.chars().next_back().is_none_or(|c| c == ' ' || c == '(');
            match number.parse::<f64>() {
                Ok(x) if unit_follows && starts_word => {
                    out.push_str(&format!("{:.*} {symbol}", decimals.saturating_sub(shift), x * per_metre));
                    rest = &after[2..];
                }
                _ => {
                    out.push_str(number);
                    rest = after;
                }
            }
        }
        out
    }
}

/// The length in bytes of the decimal number `s` starts with (an optional
/// minus, digits, optionally a point and digits) and its decimal places.
fn length_at(s: &str) -> Option<(usize, usize)> {
    let b = s.as_bytes();
    let mut i = usize::from(b.first() == Some(&b'-'));
    let int = b[i..].iter().take_while(|c| c.is_ascii_digit()).count();
    if int == 0 {
        return None;
    }
    i += int;
    let mut decimals = 0;
    if b.get(i) == Some(&b'.') {
        decimals = b[i + 1..].iter().take_while(|c| c.is_ascii_digit()).count();
        if decimals > 0 {
            i += 1 + decimals;
        }
    }
    Some((i, decimals))
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};

    /// The client → glTF axis matrix of each convention, written out by
    /// hand from the table in the module documentation.
    fn matrix(c: Convention) -> Matrix3<f64> {
        match c {
            Convention::Gltf => Matrix3::identity(),
            Convention::Unity => Matrix3::new(-1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
            // glTF x = −unreal y, glTF y = unreal z, glTF z = unreal x.
            Convention::Unreal => Matrix3::new(0.0, -1.0, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0),
        }
    }

    const ALL: [Convention; 3] = [Convention::Gltf, Convention::Unity, Convention::Unreal];

    #[test]
    fn lengths_in_texts_are_given_in_the_convention_s_unit() {
        let u = Convention::Unreal;
        assert_eq!(
            u.text_out("r_hand within -0.0300 m of Cy (clearance 0.005 m)"),
            "r_hand within -3.00 cm of Cy (clearance 0.5 cm)"
        );
        assert_eq!(
            u.text_out("on the path: r_hand within 0.0053 m of Cy at t 0.579 s"),
            "on the path: r_hand within 0.53 cm of Cy at t 0.579 s"
        );
        assert_eq!(
            u.text_out("r_hand passes 0.0712 m from the obstacle (proximity 0.05 m)"),
            "r_hand passes 7.12 cm from the obstacle (proximity 5 cm)"
        );
        assert_eq!(
            u.text_out("on the path: r_forearm not certified clear of box2 near t 0.316 s (0.0061 m there)"),
            "on the path: r_forearm not certified clear of box2 near t 0.316 s (0.61 cm there)"
        );
        // Not lengths: seconds, degrees, digits inside names, a metre word.
        for text in ["at t 0.5 s", "leaves [-60, 180] by 0.2°", "of pole2 m", "of o1 mesh", "in metres", "1e-3 m"] {
            let got = u.text_out(text);
            assert!(!got.contains("cm"), "{text} became {got}");
        }
        assert_eq!(u.text_out("r_hand within 0 m of Cy"), "r_hand within 0 cm of Cy");
        for c in [Convention::Gltf, Convention::Unity] {
            assert_eq!(c.text_out("within -0.0300 m of Cy"), "within -0.0300 m of Cy");
        }
    }

    #[test]
    fn points_convert_by_the_axis_matrix_and_the_unit() {
        let p = [0.3, -1.25, 7.5];
        for c in ALL {
            let m = matrix(c);
            let expect = m * Vector3::from(p) / c.units_per_metre();
            let got = Vector3::from(c.point_in(p));
            assert!((got - expect).norm() < 1e-15, "{c:?}: {got:?} vs {expect:?}");
            let back = c.point_out(c.point_in(p));
            assert!((Vector3::from(back) - Vector3::from(p)).norm() < 1e-13, "{c:?} round trip");
            assert!(matrix(c).determinant() * if c == Convention::Gltf { 1.0 } else { -1.0 } > 0.0);
        }
        // The figure's facts in every convention: glTF +Z (forward), +Y (up),
        // +X (its left).
        let un = Convention::Unreal;
        assert_eq!(un.point_out([0.0, 0.0, 1.0]), [100.0, 0.0, 0.0], "forward is +X");
        assert_eq!(un.point_out([0.0, 1.0, 0.0]), [0.0, 0.0, 100.0], "up is +Z");
        assert_eq!(un.point_out([1.0, 0.0, 0.0]), [0.0, -100.0, 0.0], "left is −Y");
        assert_eq!(Convention::Unity.point_out([1.0, 0.0, 0.0]), [-1.0, 0.0, 0.0], "left is −X");
    }

    #[test]
    fn rotations_convert_as_the_conjugated_matrix() {
        // R' = A R Aᵀ, checked on the rotation matrices, for several rotations.
        for c in ALL {
            let a = matrix(c);
            for (axis, angle) in [([1.0, 2.0, 3.0], 0.7), ([0.0, 1.0, 0.0], -2.0), ([-1.0, 0.5, 0.2], 3.0)] {
                let q = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(Vector3::from(axis)), angle);
                let c4 = [q.i, q.j, q.k, q.w];
                let got = c.quaternion_in(c4);
                let got = UnitQuaternion::from_quaternion(Quaternion::new(got[3], got[0], got[1], got[2]));
                let expect = a * q.to_rotation_matrix().matrix() * a.transpose();
                assert!((got.to_rotation_matrix().matrix() - expect).norm() < 1e-12, "{c:?} {axis:?}");
                assert_eq!(c.quaternion_out(c.quaternion_in(c4)), c4, "{c:?} round trip is exact");
            }
        }
    }

    #[test]
    fn shapes_keep_their_meaning() {
        // An Unreal box 40 wide (X), 20 deep (Y), 300 high (Z) cm is
        // 0.2 m (glTF X, from Y) × 3 m (glTF Y, up) × 0.4 m (glTF Z, forward).
        assert_eq!(Convention::Unreal.extents_in([20.0, 10.0, 150.0]), [0.1, 1.5, 0.2]);
        let mesh = ObstacleSpec {
            id: "m".into(),
            shape: ShapeSpec::Mesh { vertices: vec![[0.0; 3]; 3], indices: vec![[0, 1, 2]] },
            position: [0.0; 3],
            rotation: None,
        };
        let ShapeSpec::Mesh { indices, .. } = Convention::Unity.obstacle_in(&mesh).shape else { unreachable!() };
        assert_eq!(indices, vec![[0, 2, 1]], "a mirror swaps the winding back");
    }
}
