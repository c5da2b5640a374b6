//! The node tree of a glTF file and its motion: parents checked to make a
//! forest (glTF 2.0 §3.5.2: no node has two parents, no cycles), each
//! node's local transform (its TRS or matrix, §3.5.3), animation channels
//! read into tracks and evaluated at any time with the sampler's own
//! interpolation (STEP, LINEAR with slerp for rotations, CUBICSPLINE,
//! §3.11), and every node's world matrix at rest or at a time.

use super::glb::{bad, Glb};
use crate::api::problem::Problem;
use nalgebra::{Matrix3, Matrix4, Quaternion, Rotation3, Translation3, UnitQuaternion, Vector3};
use std::collections::BTreeMap;

/// Deepest node a file may have: a character's bones are a few dozen deep
/// (a hand's fingertip is about 12 bones below the hips in Mixamo's rig).
pub const MAX_DEPTH: usize = 256;

/// The node forest: parents, an order with parents first, rest transforms.
#[derive(Debug, Clone)]
pub struct Tree {
    /// Each node's parent.
    pub parent: Vec<Option<usize>>,
    /// Every node, each after its parent.
    pub order: Vec<usize>,
    /// Each node's own translation, rotation and scale (or matrix) as the file gives it.
    pub local: Vec<Local>,
}

/// A node's local transform as the file gives it.
#[derive(Debug, Clone, Copy)]
pub enum Local {
    /// `matrix` (such a node cannot be animated).
    Matrix(Matrix4<f64>),
    /// `translation`, `rotation`, `scale`.
    Trs(Vector3<f64>, UnitQuaternion<f64>, Vector3<f64>),
}

/// Which property a channel drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Property {
    /// `translation`.
    Translation,
    /// `rotation`.
    Rotation,
    /// `scale`.
    Scale,
}

/// How a sampler goes between its keyframes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Interpolation {
    /// Held until the next keyframe.
    Step,
    /// Linear (slerp for rotations).
    Linear,
    /// Cubic Hermite with in- and out-tangents stored around each value.
    Cubic,
}

/// One animated property: keyframe times and values.
#[derive(Debug, Clone)]
pub struct Track {
    /// Seconds, strictly increasing.
    pub times: Vec<f64>,
    /// One row per time (three per time for `Cubic`: in-tangent, value, out-tangent).
    pub values: Vec<Vec<f64>>,
    /// How to go between them.
    pub interpolation: Interpolation,
}

/// One animation's tracks by node and property.
#[derive(Debug, Clone, Default)]
pub struct Motion {
    /// The tracks.
    pub tracks: BTreeMap<(usize, Property), Track>,
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// A unit quaternion from `[x, y, z, w]`, normalised when its norm is
/// within 1% of 1 (as the contract normalises quaternions), else `None`.
pub fn unit(q: [f64; 4]) -> Option<UnitQuaternion<f64>> {
    let q = Quaternion::new(q[3], q[0], q[1], q[2]);
    let n = q.norm();
    (n.is_finite() && (n - 1.0).abs() <= 0.01).then(|| UnitQuaternion::from_quaternion(q))
}

impl Tree {
    /// The forest of `glb`'s nodes.
    ///
    /// # Errors
    /// 422 at `nodes[i]…` for a child that does not exist, a node with two
    /// parents, a cycle, or a transform that is not finite (or a rotation
    /// that is not a unit quaternion).
    pub fn of(glb: &Glb<'_>) -> Result<Tree, Problem> {
        let nodes = &glb.gltf.nodes;
        let n = nodes.len();
        let mut parent = vec![None; n];
        for (i, node) in nodes.iter().enumerate() {
            for (k, &c) in node.children.iter().enumerate() {
                let path = format!("nodes[{i}].children[{k}]");
                if c >= n {
                    return Err(bad(path, format!("no node {c}: the file has {n}")));
                }
                if c == i || parent[c].is_some() {
                    return Err(bad(path, format!("node {c} already has a parent: the nodes must make a tree")));
                }
                parent[c] = Some(i);
            }
        }
        // Parents first, from the roots; a node never reached is on a cycle.
        let mut order: Vec<usize> = (0..n).filter(|&i| parent[i].is_none()).collect();
        let mut at = 0;
        while at < order.len() {
            order.extend(nodes[order[at]].children.iter().copied());
            at += 1;
        }
        if order.len() != n {
            let lost = (0..n).find(|i| !order.contains(i)).unwrap_or(0);
            return Err(bad(format!("nodes[{lost}]"), "the node is on a cycle of children"));
        }
        // Depths, parents first: a chain deeper than any rig's is refused,
        // so evaluating a bone's chain at every sample stays cheap.
        let mut depth = vec![0usize; n];
        for &i in &order {
            if let Some(p) = parent[i] {
                depth[i] = depth[p] + 1;
                if depth[i] > MAX_DEPTH {
                    return Err(bad(
                        format!("nodes[{i}]"),
                        format!("more than {MAX_DEPTH} nodes deep; a rig is far shallower"),
                    ));
                }
            }
        }
        let mut local = Vec::with_capacity(n);
        for (i, node) in nodes.iter().enumerate() {
            let path = format!("nodes[{i}]");
            local.push(match node.matrix {
                Some(m) if node.translation.is_none() && node.rotation.is_none() && node.scale.is_none() => {
                    if !finite(&m) {
                        return Err(bad(format!("{path}.matrix"), "must be finite"));
                    }
                    Local::Matrix(Matrix4::from_column_slice(&m))
                }
                Some(_) => return Err(bad(format!("{path}.matrix"), "a node has a matrix or TRS, not both")),
                None => {
                    let t = node.translation.unwrap_or([0.0; 3]);
                    let s = node.scale.unwrap_or([1.0; 3]);
                    if !finite(&t) || !finite(&s) {
                        return Err(bad(&path, "translation and scale must be finite"));
                    }
                    let r = unit(node.rotation.unwrap_or([0.0, 0.0, 0.0, 1.0]))
                        .ok_or_else(|| bad(format!("{path}.rotation"), "must be a unit quaternion [x, y, z, w]"))?;
                    Local::Trs(Vector3::from(t), r, Vector3::from(s))
                }
            });
        }
        Ok(Tree { parent, order, local })
    }

    /// Node `i`'s local matrix at time `t` of `motion` (its rest without one).
    pub fn local_at(&self, i: usize, motion: Option<&Motion>, t: f64) -> Matrix4<f64> {
        match self.local[i] {
            Local::Matrix(m) => m,
            Local::Trs(mut tr, mut r, mut s) => {
                if let Some(m) = motion {
                    if let Some(v) = m.tracks.get(&(i, Property::Translation)).map(|k| k.eval(t, false)) {
                        tr = Vector3::new(v[0], v[1], v[2]);
                    }
                    if let Some(v) = m.tracks.get(&(i, Property::Rotation)).map(|k| k.eval(t, true)) {
                        r = UnitQuaternion::from_quaternion(Quaternion::new(v[3], v[0], v[1], v[2]));
                    }
                    if let Some(v) = m.tracks.get(&(i, Property::Scale)).map(|k| k.eval(t, false)) {
                        s = Vector3::new(v[0], v[1], v[2]);
                    }
                }
                trs(tr, r, s)
            }
        }
    }

    /// Every node's world matrix at time `t` of `motion` (at rest without one).
    pub fn world_at(&self, motion: Option<&Motion>, t: f64) -> Vec<Matrix4<f64>> {
        let mut world = vec![Matrix4::identity(); self.parent.len()];
        for &i in &self.order {
            let local = self.local_at(i, motion, t);
            world[i] = match self.parent[i] {
                Some(p) => world[p] * local,
                None => local,
            };
        }
        world
    }
}

/// `T·R·S` as a matrix.
pub fn trs(t: Vector3<f64>, r: UnitQuaternion<f64>, s: Vector3<f64>) -> Matrix4<f64> {
    Translation3::from(t).to_homogeneous() * r.to_homogeneous() * Matrix4::new_nonuniform_scaling(&s)
}

/// The rotation of an affine matrix: the nearest rotation to its linear
/// part with each column's scale taken out; `None` when a column vanishes
/// or the matrix mirrors.
pub fn rotation_of(m: &Matrix4<f64>) -> Option<UnitQuaternion<f64>> {
    let a: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
    let mut cols = [Vector3::zeros(); 3];
    for (k, c) in cols.iter_mut().enumerate() {
        let v = a.column(k).into_owned();
        let n = v.norm();
        if !(n.is_finite() && n > 1e-12) {
            return None;
        }
        *c = v / n;
    }
    let b = Matrix3::from_columns(&cols);
    if b.determinant() <= 0.0 {
        return None;
    }
    Some(UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_eps(&b, 1e-15, 100, Rotation3::identity())))
}

/// The origin of an affine matrix.
pub fn origin_of(m: &Matrix4<f64>) -> Vector3<f64> {
    Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)])
}

impl Track {
    /// The value at `t`, held before the first keyframe and after the
    /// last; `rotation` slerps LINEAR rotations and normalises the rest.
    pub fn eval(&self, t: f64, rotation: bool) -> Vec<f64> {
        let n = self.times.len();
        let value = |k: usize| -> &[f64] {
            match self.interpolation {
                Interpolation::Cubic => &self.values[3 * k + 1],
                _ => &self.values[k],
            }
        };
        let after = self.times.partition_point(|&x| x <= t);
        if after == 0 {
            return value(0).to_vec();
        }
        if after >= n {
            return value(n - 1).to_vec();
        }
        let (k, t0, t1) = (after - 1, self.times[after - 1], self.times[after]);
        let u = (t - t0) / (t1 - t0);
        let out: Vec<f64> = match self.interpolation {
            Interpolation::Step => value(k).to_vec(),
            Interpolation::Linear if rotation => {
                let q = |v: &[f64]| UnitQuaternion::from_quaternion(Quaternion::new(v[3], v[0], v[1], v[2]));
                let (a, b) = (q(value(k)), q(value(k + 1)));
                // Opposite keyframes: glTF asks for the short way, which
                // `slerp` takes; exactly opposite has none, keep the first.
                let r = a.try_slerp(&b, u, 1e-12).unwrap_or(a);
                return vec![r.i, r.j, r.k, r.w];
            }
            Interpolation::Linear => value(k).iter().zip(value(k + 1)).map(|(a, b)| a + (b - a) * u).collect(),
            Interpolation::Cubic => {
                let dt = t1 - t0;
                let (p0, m0) = (&self.values[3 * k + 1], &self.values[3 * k + 2]);
                let (p1, m1) = (&self.values[3 * k + 4], &self.values[3 * k + 3]);
                let (u2, u3) = (u * u, u * u * u);
                let h = [2.0 * u3 - 3.0 * u2 + 1.0, u3 - 2.0 * u2 + u, -2.0 * u3 + 3.0 * u2, u3 - u2];
                (0..p0.len()).map(|i| h[0] * p0[i] + h[1] * dt * m0[i] + h[2] * p1[i] + h[3] * dt * m1[i]).collect()
            }
        };
        if rotation {
            let q = Quaternion::new(out[3], out[0], out[1], out[2]);
            if q.norm() > 1e-12 {
                let r = UnitQuaternion::from_quaternion(q);
                return vec![r.i, r.j, r.k, r.w];
            }
        }
        out
    }
}

impl Motion {
    /// Animation `index` of `glb` read into tracks: every channel onto a
    /// node's translation, rotation or scale (morph weights are not read),
    /// its times finite and strictly increasing, as many values as times,
    /// rotations unit quaternions.
    ///
    /// # Errors
    /// 422 at `animations[index]…` for a sampler or node that does not
    /// exist, an interpolation glTF does not define, or times or values
    /// that break those rules; and the accessors' own errors.
    pub fn of(glb: &Glb<'_>, index: usize) -> Result<Motion, Problem> {
        let path = format!("animations[{index}]");
        let a = glb.gltf.animations.get(index).ok_or_else(|| bad(&path, "no such animation"))?;
        let mut tracks = BTreeMap::new();
        for (c, ch) in a.channels.iter().enumerate() {
            let cpath = format!("{path}.channels[{c}]");
            let property = match ch.target.path.as_str() {
                "translation" => Property::Translation,
                "rotation" => Property::Rotation,
                "scale" => Property::Scale,
                _ => continue,
            };
            let Some(node) = ch.target.node else { continue };
            if node >= glb.gltf.nodes.len() {
                return Err(bad(format!("{cpath}.target.node"), format!("no node {node}")));
            }
            let s = a
                .samplers
                .get(ch.sampler)
                .ok_or_else(|| bad(format!("{cpath}.sampler"), format!("no sampler {}", ch.sampler)))?;
            let interpolation = match s.interpolation.as_deref().unwrap_or("LINEAR") {
                "LINEAR" => Interpolation::Linear,
                "STEP" => Interpolation::Step,
                "CUBICSPLINE" => Interpolation::Cubic,
                other => {
                    return Err(bad(
                        format!("{path}.samplers[{}].interpolation", ch.sampler),
                        format!("'{other}' is not a glTF interpolation"),
                    ))
                }
            };
            let times: Vec<f64> = glb.rows(s.input, &["SCALAR"])?.into_iter().map(|r| r[0]).collect();
            let spath = format!("{path}.samplers[{}]", ch.sampler);
            if !times.iter().all(|t| t.is_finite()) || times.windows(2).any(|w| w[1] <= w[0]) {
                return Err(bad(format!("{spath}.input"), "keyframe times must be finite and strictly increase"));
            }
            let kind: &[&str] = if property == Property::Rotation { &["VEC4"] } else { &["VEC3"] };
            let values = glb.rows(s.output, kind)?;
            let per = if interpolation == Interpolation::Cubic { 3 } else { 1 };
            if values.len() != times.len() * per {
                return Err(bad(
                    format!("{spath}.output"),
                    format!("{} values for {} keyframe times ({per} each)", values.len(), times.len()),
                ));
            }
            if !values.iter().all(|v| finite(v)) {
                return Err(bad(format!("{spath}.output"), "values must be finite"));
            }
            if property == Property::Rotation
                && values.iter().skip(per / 2).step_by(per).any(|v| unit([v[0], v[1], v[2], v[3]]).is_none())
            {
                return Err(bad(format!("{spath}.output"), "rotations must be unit quaternions [x, y, z, w]"));
            }
            tracks.insert((node, property), Track { times, values, interpolation });
        }
        Ok(Motion { tracks })
    }

    /// Every keyframe time of the tracks of `nodes`, in order, once each.
    pub fn times_of(&self, nodes: &[usize]) -> Vec<f64> {
        let mut t: Vec<f64> = self
            .tracks
            .iter()
            .filter(|((n, _), _)| nodes.contains(n))
            .flat_map(|(_, track)| track.times.iter().copied())
            .collect();
        t.sort_by(f64::total_cmp);
        t.dedup();
        t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cubic_tracks_pass_through_their_values_and_linear_rotations_slerp() {
        let track = Track {
            times: vec![0.0, 1.0],
            values: vec![vec![0.0], vec![1.0], vec![0.0], vec![0.0], vec![3.0], vec![0.0]],
            interpolation: Interpolation::Cubic,
        };
        assert_eq!(track.eval(0.0, false), vec![1.0]);
        assert_eq!(track.eval(1.0, false), vec![3.0]);
        assert!((track.eval(0.5, false)[0] - 2.0).abs() < 1e-12);
        let half = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 1.0);
        let track = Track {
            times: vec![0.0, 2.0],
            values: vec![vec![0.0, 0.0, 0.0, 1.0], vec![half.i, half.j, half.k, half.w]],
            interpolation: Interpolation::Linear,
        };
        let v = track.eval(1.0, true);
        let got = UnitQuaternion::from_quaternion(Quaternion::new(v[3], v[0], v[1], v[2]));
        assert!((got.angle() - 0.5).abs() < 1e-12);
    }

    #[test]
    fn rotations_come_out_of_scaled_matrices() {
        let r = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1);
        let m = trs(Vector3::new(1.0, 2.0, 3.0), r, Vector3::new(0.01, 0.01, 0.01));
        assert!(rotation_of(&m).unwrap().angle_to(&r) < 1e-12);
        assert!(rotation_of(&trs(Vector3::zeros(), r, Vector3::new(1.0, -1.0, 1.0))).is_none());
    }
}
