//! Keyframes from a motion-capture clip: a BVH file read ([`parse`]),
//! its bones mapped onto a viapoint skeleton by a [`BoneMap`] (built-in
//! maps for CMU and Mixamo bone names onto `adult-50th`, or a custom one in
//! JSON), and the mapped joints' rotations turned into DOF angles at the
//! times the client names (docs/engines.md, "Importing a clip").
//!
//! ## How a pose is carried over
//! A BVH skeleton's rest pose (every channel 0) has no rotation anywhere:
//! every bone's world rotation then is the identity. At time t, bone s has
//! world rotation `W_s(t)`; relative to the clip's root bone (the hips),
//! whose own motion is dropped because viapoint's figure stands at a fixed
//! root, that is `D_s = H(t)⁻¹·W_s(t)`: how far the bone has turned from
//! its rest orientation, in the figure's frame. The target joint j mapped
//! to s is given the same turn from *its* rest — but from the target posed
//! as the clip's rest pose (the **T-pose offset**: `adult-50th` stands with
//! its arms down, CMU and Mixamo skeletons rest in a T-pose, so the map's
//! `rest_pose` abducts both shoulders 90°): the desired world rotation is
//! `G_j = D_s·W_j(rest_pose)`. Joints are solved parents first: the local
//! rotation `W_parent⁻¹·G_j`, with the parent as actually fitted, is split
//! into the joint's DOF angles (`angles`: the nearest within its limits;
//! angles that must be clamped are reported). Unmapped joints stay at 0.
//!
//! Rotations between two frames are interpolated per bone (slerp of the
//! local rotations), positions linearly.
//!
//! ## The root, when asked for
//! The figure's root joint is put where the clip's root bone is: with
//! `H(t) = (p, R)` the root bone's world frame (its `OFFSET` plus its
//! position channels, its rotation channels, up its chain), `S` the map's
//! `source_rotation` and `s` the clip's length unit in metres (`scale`),
//! the keyframe's `root` — the world pose of the figure's own frame, the
//! root joint's parent (docs/contract.md §2.4) — turns by `S·R·S⁻¹` and
//! stands at `S·(s·p) − S·R·S⁻¹·offset`, `offset` being the root joint's
//! (the pelvis 0.95 m above the figure's floor point for `adult-50th`), so
//! the root joint's world position is the hips' and the figure turns with
//! them. Joints are fitted relative to the hips as without the root, so
//! the whole figure then stands and turns as the clip's does. Without the
//! root (the default) the hips' motion is dropped: the figure stands at
//! the origin.
//!
//! ## Over HTTP
//! `POST /v1/import/bvh` ([`Engine::import_bvh_bytes`]) takes the clip as
//! text in a JSON body with the map and the times ([`ImportRequest`]) and
//! answers [`ImportAnswer`]: the keyframes and a `clamped_to_limits`
//! warning per angle clamped, the plan's own warning kind.

mod angles;
mod fit;
mod maps;
pub mod parse;

use crate::api::problem::Problem;
use crate::api::response::{quaternion, RootOut, WarningOut};
use crate::api::{Engine, DEFAULT_SKELETON};
use crate::core::error::did_you_mean;
use crate::core::kinematics::forward;
use crate::core::skeleton::{JointId, Skeleton};
pub use angles::split;
pub use fit::fit_pose;
pub use maps::{builtin_map, BoneMap, MapRef, BUILTIN_MAPS};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use parse::BvhClip;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The body of `POST /v1/import/bvh`: the clip as text, the bone map and
/// the times, as the CLI's `import-bvh` takes them.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, expecting = "a BVH import object")]
pub struct ImportRequest {
    /// The BVH file's text.
    pub bvh: String,
    /// `cmu`, `mixamo` or a custom map.
    pub map: MapRef,
    /// Seconds from the clip's first frame, strictly increasing, within the
    /// clip; one keyframe each (at most `--max-keyframes`).
    pub times: Vec<f64>,
    /// Fill each keyframe's `root` from the clip's root bone; default false.
    #[serde(default)]
    pub root: Option<bool>,
    /// The clip's length unit in metres, for the root's position; default 1.
    #[serde(default)]
    pub scale: Option<f64>,
}

/// The answer of `POST /v1/import/bvh`.
#[derive(Debug, Clone, Serialize)]
pub struct ImportAnswer {
    /// One keyframe per time, ready to stand in a plan request's `keyframes`.
    pub keyframes: Vec<ImportedKeyframe>,
    /// A `clamped_to_limits` warning per angle clamped into its limits.
    pub warnings: Vec<WarningOut>,
}

/// Bytes a parsed clip may take per byte of its text: a frame's value is
/// at least two characters (a digit and a space) and takes eight bytes as
/// a number; with the text itself, five times the body bounds the parse.
pub const PARSE_BYTES_PER_BODY_BYTE: usize = 5;

impl Engine {
    /// Answers `POST /v1/import/bvh`: keyframes of the built-in figure from
    /// the clip of the body at its times through its map (the CLI's
    /// `import-bvh`, the same numbers).
    ///
    /// # Errors
    /// 400/422 for the body as for plans (`times` counted against
    /// `--max-keyframes`); 422 at `bvh` with the line of the first thing
    /// that is not BVH (or past [`parse::MAX_BVH_FRAMES`] frames), at `map`
    /// for an unknown map name, at `map.…`, `times[k]` and `scale` as
    /// [`import_with`], [`root_scale`] and [`check_roots`] say.
    pub fn import_bvh_bytes(&self, body: &[u8]) -> Result<ImportAnswer, Problem> {
        // `times` is counted against --max-keyframes while the body is read.
        let req: ImportRequest = self.parse(body)?;
        let scale = root_scale(req.root.unwrap_or(false), req.scale, "scale")?;
        let map = match req.map {
            MapRef::Custom(m) => m,
            MapRef::Name(name) => builtin_map(&name).ok_or_else(|| {
                Problem::field(
                    "map",
                    format!(
                        "unknown map '{name}'; built-in: {} (or send a map object){}",
                        BUILTIN_MAPS.join(", "),
                        did_you_mean(&name, BUILTIN_MAPS)
                    ),
                )
            })?,
        };
        // Keyframe times a plan request would refuse are refused here.
        let max = self.limits.max_abs_coordinate;
        if let Some((k, t)) = req.times.iter().enumerate().find(|(_, t)| t.abs() > max) {
            return Err(Problem::field(
                format!("times[{k}]"),
                format!("{t} s is past the ±{max} s a plan accepts for keyframe times; split the clip"),
            ));
        }
        let clip = parse::parse_bvh_within(&req.bvh, parse::MAX_BVH_FRAMES).map_err(|mut p| {
            p.errors = vec![crate::core::error::FieldError::new("bvh", p.detail.clone())];
            p
        })?;
        let sk = &self.builtins[DEFAULT_SKELETON];
        let imported = import_with(sk, &clip, &map, &req.times, scale)?;
        check_roots(&imported, self.limits.max_abs_coordinate, "scale")?;
        let warnings = imported.clamped.iter().map(Clamp::warning).collect();
        Ok(ImportAnswer { keyframes: imported.keyframes, warnings })
    }
}

/// One imported keyframe, in the request's shape (docs/contract.md §2.4).
#[derive(Debug, Clone, Serialize)]
pub struct ImportedKeyframe {
    /// Seconds, as asked.
    pub time: f64,
    /// Degrees, the mapped joints in skeleton order.
    pub pose: crate::api::response::PoseOut,
    /// Where the figure stands (glTF axes, metres), when the root was asked for.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub root: Option<RootOut>,
}

/// An angle clamped into its DOF's limits.
#[derive(Debug, Clone, PartialEq)]
pub struct Clamp {
    /// Index of the keyframe (of the time asked).
    pub keyframe: usize,
    /// Its time, seconds.
    pub time: f64,
    /// The joint.
    pub joint: String,
    /// Its DOF.
    pub dof: String,
    /// The angle the clip asked for, degrees.
    pub asked: f64,
    /// The angle kept, degrees: the limit.
    pub kept: f64,
    /// The DOF's limits, degrees.
    pub limits: (f64, f64),
}

impl Clamp {
    /// As the plan's `clamped_to_limits` warning (docs/contract.md §4).
    pub fn warning(&self) -> WarningOut {
        WarningOut {
            kind: crate::core::plan::WarningKind::ClampedToLimits,
            message: format!(
                "times[{}] ({} s): the clip asks {:.3}° of {}.{}, outside its limits [{}, {}]; kept {}°",
                self.keyframe, self.time, self.asked, self.joint, self.dof, self.limits.0, self.limits.1, self.kept
            ),
            keyframe: Some(self.keyframe),
            joint: Some(self.joint.clone()),
            dof: Some(self.dof.clone()),
            angle: Some(self.asked),
            limit: Some(self.kept),
            ..WarningOut::default()
        }
    }
}

/// Keyframes from a clip, and what had to be changed to make them valid.
#[derive(Debug, Clone)]
pub struct Imported {
    /// One per time asked.
    pub keyframes: Vec<ImportedKeyframe>,
    /// Angles clamped into their DOF's limits, in keyframe and skeleton order.
    pub clamped: Vec<Clamp>,
}

/// Largest `scale` (metres per unit of the clip): clips come in metres (1),
/// centimetres (0.01), millimetres, inches or CMU's unit (0.056444), never
/// in units larger than a metre, so a larger value is a slip.
pub const MAX_SCALE: f64 = 100.0;

/// The root's scale when the root is asked for: `scale` (default 1, the
/// clip in metres) checked, `None` without the root; `path` names the
/// scale's field for errors.
///
/// # Errors
/// 422 at `path` for a scale that is not above 0 and at most
/// [`MAX_SCALE`], or given without the root.
pub fn root_scale(root: bool, scale: Option<f64>, path: &str) -> Result<Option<f64>, Problem> {
    match (root, scale) {
        (false, None) => Ok(None),
        (false, Some(_)) => Err(Problem::field(
            path,
            "the scale converts the clip's root positions to metres: it needs the root asked for too",
        )),
        (true, None) => Ok(Some(1.0)),
        (true, Some(s)) if s.is_finite() && s > 0.0 && s <= MAX_SCALE => Ok(Some(s)),
        (true, Some(s)) => Err(Problem::field(
            path,
            format!(
                "must be the clip's length unit in metres, above 0 and at most {MAX_SCALE} (1 for metres, 0.01 for \
                 centimetres), got {s}"
            ),
        )),
    }
}

/// Keyframes of `sk` from `clip` at `times` (seconds from the clip's first
/// frame) through `map`, the figure at the origin (the clip's root motion
/// dropped).
///
/// # Errors
/// 422 at `map.…` for joints or bones that do not exist, DOF counts that do
/// not match, non-finite or non-unit numbers; at `times[k]` for times that
/// are not finite, not increasing or outside the clip.
pub fn import(sk: &Skeleton, clip: &BvhClip, map: &BoneMap, times: &[f64]) -> Result<Imported, Problem> {
    import_with(sk, clip, map, times, None)
}

/// [`import`], and with `root_scale` (the clip's length unit in metres)
/// each keyframe's `root` from the clip's root bone (see the module
/// documentation).
///
/// # Errors
/// See [`import`].
pub fn import_with(
    sk: &Skeleton,
    clip: &BvhClip,
    map: &BoneMap,
    times: &[f64],
    root_scale: Option<f64>,
) -> Result<Imported, Problem> {
    let resolved = resolve(sk, clip, map)?;
    check_times(clip, times)?;
    let rest_frames = forward(sk, &resolved.rest_pose);
    let mut keyframes = Vec::with_capacity(times.len());
    let mut clamped = Vec::new();
    for (index, &t) in times.iter().enumerate() {
        let source = source_rotations(clip, t);
        let root_inv = source[resolved.root].inverse();
        let s = resolved.source_rotation;
        let turns: BTreeMap<JointId, UnitQuaternion<f64>> =
            resolved.bones.iter().map(|(&j, &b)| (j, s * (root_inv * source[b]) * s.inverse())).collect();
        let q = fit::fit_pose(sk, &rest_frames, &turns, (index, t), &mut clamped);
        let mut mapped: Vec<JointId> = resolved.bones.keys().copied().collect();
        mapped.sort_unstable();
        let root = root_scale.map(|scale| figure_root(sk, clip, &resolved, t, scale));
        keyframes.push(ImportedKeyframe { time: t, pose: crate::api::response::PoseOut::of(sk, &q, &mapped), root });
    }
    Ok(Imported { keyframes, clamped })
}

/// Checks that every root of `imported` is a position a plan request
/// accepts: finite and within ±`max_abs` metres on each axis
/// (`--max-abs-coordinate`); `path` names the scale's field.
///
/// # Errors
/// 422 at `path` for the first root past it (most often a clip in
/// centimetres read as metres).
pub fn check_roots(imported: &Imported, max_abs: f64, path: &str) -> Result<(), Problem> {
    for k in &imported.keyframes {
        let Some(root) = &k.root else { continue };
        if let Some(x) = root.position.iter().find(|x| !(x.is_finite() && x.abs() <= max_abs)) {
            return Err(Problem::field(
                path,
                format!(
                    "at {} s the clip's root bone is {x} m along an axis, past the ±{max_abs} m a plan request \
                     accepts: is the scale the clip's length unit in metres?",
                    k.time
                ),
            ));
        }
    }
    Ok(())
}

/// The figure's root at `t`: its root joint at the clip's root bone, turned
/// as it is (see the module documentation).
fn figure_root(sk: &Skeleton, clip: &BvhClip, resolved: &Resolved, t: f64, scale: f64) -> RootOut {
    let hips = bone_frame(clip, resolved.root, t);
    let s = resolved.source_rotation;
    let turn = s * hips.rotation * s.inverse();
    let offset = sk.joints[sk.fk_order[0]].offset;
    let position = s * (hips.translation.vector * scale) - turn * offset;
    RootOut { position: [position.x, position.y, position.z], rotation: quaternion(&turn) }
}

/// A map checked against a skeleton and a clip.
struct Resolved {
    /// The clip's root bone.
    root: usize,
    /// The clip's bone that drives each mapped joint.
    bones: BTreeMap<JointId, usize>,
    rest_pose: Vec<f64>,
    source_rotation: UnitQuaternion<f64>,
}

fn resolve(sk: &Skeleton, clip: &BvhClip, map: &BoneMap) -> Result<Resolved, Problem> {
    let mut e = crate::core::error::Errors::default();
    // Suggestions without namespace prefixes, as the lookup ignores them.
    let bone_names = || clip.joints.iter().map(|j| j.name.rsplit_once(':').map_or(j.name.as_str(), |(_, n)| n));
    let bone = |e: &mut crate::core::error::Errors, path: String, name: &str| {
        let found = clip.joint(name);
        if found.is_none() {
            e.push(path, format!("the clip has no bone '{name}'{}", did_you_mean(name, bone_names())));
        }
        found
    };
    let root = bone(&mut e, "map.root".into(), &map.root);
    let mut bones = BTreeMap::new();
    for (target, source) in &map.bones {
        let path = format!("map.bones.{target}");
        match sk.joint_index(target) {
            None => e.push(
                path.clone(),
                format!("unknown joint '{target}' in skeleton '{}'{}", sk.name, sk.joint_names().suggestion(target)),
            ),
            Some(j) if sk.joints[j].dofs.is_empty() => {
                e.push(path.clone(), format!("joint '{target}' has no DOFs to drive"))
            }
            Some(j) => {
                if let Some(s) = bone(&mut e, path, source) {
                    bones.insert(j, s);
                }
            }
        }
    }
    let mut rest_pose = vec![0.0; sk.dof_count];
    for (target, angles) in &map.rest_pose {
        let path = format!("map.rest_pose.{target}");
        let Some(j) = sk.joint_index(target) else {
            e.push(
                path,
                format!("unknown joint '{target}' in skeleton '{}'{}", sk.name, sk.joint_names().suggestion(target)),
            );
            continue;
        };
        let joint = &sk.joints[j];
        if angles.len() != joint.dofs.len() {
            e.push(
                path,
                format!(
                    "joint '{target}' has {} DOFs, so it needs {} angles; got {}",
                    joint.dofs.len(),
                    joint.dofs.len(),
                    angles.len()
                ),
            );
            continue;
        }
        for (k, &a) in angles.iter().enumerate() {
            if !a.is_finite() || a.abs() > 360.0 {
                e.push(format!("{path}[{k}]"), format!("must be a finite angle within ±360 degrees, got {a}"));
            }
            rest_pose[joint.dof(k)] = a;
        }
    }
    let source_rotation = match map.source_rotation {
        None => UnitQuaternion::identity(),
        Some([x, y, z, w]) => {
            let q = Quaternion::new(w, x, y, z);
            let n = q.norm();
            if !n.is_finite() || (n - 1.0).abs() > 0.01 {
                e.push(
                    "map.source_rotation",
                    format!("must be a unit quaternion [x, y, z, w] (within 1%); its norm is {n}"),
                );
            }
            UnitQuaternion::from_quaternion(q)
        }
    };
    if map.bones.is_empty() {
        e.push("map.bones", "the map drives no joint");
    }
    e.finish().map_err(Problem::from)?;
    // Every error path above returned; `root` was found.
    let root = root.unwrap_or(0);
    Ok(Resolved { root, bones, rest_pose, source_rotation })
}

fn check_times(clip: &BvhClip, times: &[f64]) -> Result<(), Problem> {
    if times.is_empty() {
        return Err(Problem::field("times", "name at least one time, in seconds from the clip's first frame"));
    }
    let end = clip.duration();
    let mut e = crate::core::error::Errors::default();
    for (k, &t) in times.iter().enumerate() {
        if !t.is_finite() || t < 0.0 || t > end + 1e-9 {
            e.push(format!("times[{k}]"), format!("{t} s is outside the clip, which lasts {end} s"));
        } else if k > 0 && t <= times[k - 1] {
            e.push(format!("times[{k}]"), format!("times must strictly increase: {t} follows {}", times[k - 1]));
        }
    }
    e.finish().map_err(Problem::from)
}

/// The frames around `t` (seconds from the first frame, clamped to the
/// clip) and the fraction of the way from the first to the second.
fn frames_around(clip: &BvhClip, t: f64) -> (usize, usize, f64) {
    let last = clip.frames.len() - 1;
    let u = (t / clip.frame_time).clamp(0.0, last as f64);
    let f0 = (u.floor() as usize).min(last);
    let f1 = (f0 + 1).min(last);
    (f0, f1, u - f0 as f64)
}

/// Bone `j`'s local rotation at `t`, slerped between the frames around it.
fn local_rotation_at(clip: &BvhClip, j: usize, (f0, f1, w): (usize, usize, f64)) -> UnitQuaternion<f64> {
    let a = clip.local_rotation(j, f0);
    if w > 0.0 && f1 != f0 {
        let b = clip.local_rotation(j, f1);
        // Two frames of a clip are close, far from opposite.
        a.try_slerp(&b, w, 1e-9).unwrap_or(a)
    } else {
        a
    }
}

/// World rotation of every bone of the clip at time `t`, each bone's local
/// rotation slerped between the two frames around `t`.
fn source_rotations(clip: &BvhClip, t: f64) -> Vec<UnitQuaternion<f64>> {
    let around = frames_around(clip, t);
    let mut world: Vec<UnitQuaternion<f64>> = Vec::with_capacity(clip.joints.len());
    for (j, joint) in clip.joints.iter().enumerate() {
        let local = local_rotation_at(clip, j, around);
        world.push(match joint.parent {
            Some(p) => world[p] * local,
            None => local,
        });
    }
    world
}

/// World frame of bone `bone` at time `t`, in the clip's units: each bone
/// of its chain translated by its offset and position channels (linear
/// between frames) and turned by its rotation channels (slerp).
fn bone_frame(clip: &BvhClip, bone: usize, t: f64) -> Isometry3<f64> {
    let around = frames_around(clip, t);
    let (f0, f1, w) = around;
    let mut chain = Vec::new();
    let mut at = Some(bone);
    while let Some(j) = at {
        chain.push(j);
        at = clip.joints[j].parent;
    }
    chain.iter().rev().fold(Isometry3::identity(), |frame, &j| {
        let (a, b) = (clip.local_translation(j, f0), clip.local_translation(j, f1));
        let p = a + (b - a) * w;
        frame * Isometry3::from_parts(Translation3::from(p), local_rotation_at(clip, j, around))
    })
}
