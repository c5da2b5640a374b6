//! Your own rig, in and out: a binary glTF scene — a skinned figure, its
//! animation, the props around it — planned as it is, and answered as the
//! same file with the corrected animation added (docs/engines.md, "Your
//! own rig").
//!
//! The stages, each in its own file:
//! 1. [`glb`] reads the container and the JSON chunk, every accessor
//!    bounds-checked before a value is read;
//! 2. [`tree`] makes the node forest and evaluates the animation at any time;
//! 3. [`bones`] finds the bones that play the figure's joints (by a bone
//!    map's names, Unity's humanoid names or a VRM avatar's humanoid
//!    extension), and [`figure`] builds the figure from the skin's bind
//!    pose: `adult-50th`'s joints, DOFs and limits, placed and sized by the
//!    rig's bones;
//! 4. here, the keyframes — the figure's angles read from the bones'
//!    rotations at the animation's keyframe times by the BVH import's own
//!    fit ([`crate::api::import::fit_pose`]), the figure placed where the
//!    root bone is — and the obstacles ([`props`]: mesh nodes marked
//!    `"extras": {"viapoint": "obstacle"}` or named by the request, each
//!    the primitive its mesh is ([`fit`]), else the mesh's convex hull in
//!    world space) become a plan request in the JSON
//!    contract, which is validated and planned as any other ([`query`]
//!    reads what the request asks besides the file);
//! 5. [`write`] adds the animation `corrected`, the via points and the plan to the file,
//!    leaving every byte of the BIN chunk and every JSON value as it came.

pub mod bones;
pub mod figure;
pub mod fit;
pub mod glb;
pub mod props;
pub mod query;
pub mod tree;
mod write;

use crate::api::export::{check_rate, DEFAULT_RATE_HZ};
use crate::api::import::{fit_pose, Clamp};
use crate::api::problem::Problem;
use crate::api::response::Plan;
use crate::api::{Engine, DEFAULT_SKELETON};
use crate::core::error::did_you_mean;
use crate::core::kinematics::{forward, Frames};
use crate::core::skeleton::{JointId, Skeleton};
pub use bones::RIG_MAPS;
use figure::Rig;
use glb::{bad, Glb};
use nalgebra::UnitQuaternion;
pub use query::{option_names, parse_map, parse_names, parse_option, parse_times, RigQuery};
use serde_json::{json, Map, Value};
use std::collections::BTreeMap;
use std::time::Instant;
use tree::{origin_of, rotation_of, Motion, Tree};

/// Largest `.glb` the CLI reads (the service's own body limit comes first):
/// a game character with its animations is a few MiB.
pub const MAX_RIG_BYTES: usize = 64 << 20;

/// The node extra that marks an obstacle: `"extras": {"viapoint": "obstacle"}`.
pub const OBSTACLE_MARK: &str = "obstacle";

/// The node extra of the via points the answer adds: `"extras": {"viapoint": "via point", …}`.
pub const VIA_MARK: &str = "via point";

/// The key of the scene's `extras` that may hold the plan's options.
pub const OPTIONS_KEY: &str = "viapoint_options";

/// The key of the scene's `extras` the answer's plan is written to.
pub const PLAN_KEY: &str = "viapoint_plan";

/// The key of the scene's `extras` the figure planned is written to (the
/// request format: a client sees the joints, limbs and radii it was
/// planned with).
pub const FIGURE_KEY: &str = "viapoint_figure";

/// The name of the animation the answer adds.
pub const CORRECTED: &str = "corrected";

/// Placements closer than this to the identity (metres, radians) are the
/// identity: a figure at the origin is planned without roots.
const PLACED_EPS: f64 = 1e-12;

/// A rig read and turned into a plan request.
struct Read<'a> {
    glb: Glb<'a>,
    tree: Tree,
    rig: Rig,
    /// The figure, validated.
    sk: Skeleton,
    /// The figure's frames at the rig's rest.
    rest: Frames,
    animation: usize,
    motion: Motion,
    /// The plan request, in the JSON contract.
    request: Value,
    clamped: Vec<Clamp>,
}

impl Engine {
    /// The plan request a rig makes (the JSON form `POST /v1/plan` would
    /// plan the same way): its figure, keyframes, obstacles and options.
    ///
    /// # Errors
    /// See [`Engine::plan_glb`].
    pub fn rig_request(&self, bytes: &[u8], query: &RigQuery) -> Result<Value, Problem> {
        self.read_rig(bytes, query, MAX_RIG_BYTES).map(|r| r.request)
    }

    /// Plans a rig (`POST /v1/plan` with `Content-Type: model/gltf-binary`,
    /// `viapoint plan scene.glb -o corrected.glb`): the same file with the
    /// animation `corrected` added, the plan in `extras.viapoint_plan` and
    /// the figure in `extras.viapoint_figure`,
    /// and the plan. `max_bytes` bounds the file before it is parsed.
    ///
    /// # Errors
    /// 422 at `glb` for a file that is not binary glTF 2.0 or is larger
    /// than `max_bytes`; at the glTF JSON path of anything out of bounds
    /// or malformed (`accessors[3]`, `nodes[2].rotation`); at `map.…`
    /// naming a bone the rig lacks; at `skins[i].inverseBindMatrices[k]`
    /// naming a bone whose matrix is not invertible; and the plan's own
    /// errors, at the paths of the request the rig makes.
    pub fn plan_glb(&self, bytes: &[u8], query: &RigQuery, max_bytes: usize) -> Result<(Vec<u8>, Plan), Problem> {
        let started = Instant::now();
        let read = self.read_rig(bytes, query, max_bytes)?;
        let rate = query.rate_hz.unwrap_or(DEFAULT_RATE_HZ);
        let body = serde_json::to_vec(&read.request).map_err(|_| Problem::internal())?;
        let at_source = |p: Problem| query::options_at_their_source(p, &query.options);
        let (req, _) = self.parse_plan(&body).map_err(at_source)?;
        let check = |scene: &crate::core::scene::Scene| {
            let k = &scene.keyframes;
            check_rate(rate, k[0].time, k[k.len() - 1].time, "rate_hz")
        };
        let added = |scene: &crate::core::scene::Scene, outcome: &crate::core::plan::Outcome| {
            write::corrected(&read, scene, outcome, rate)
        };
        let (mut plan, added) = self.plan_and(req, started, check, added).map_err(at_source)?;
        plan.warnings.extend(read.clamped.iter().map(Clamp::warning));
        let file = write::assemble(&read.glb, added, &plan, &read.rig.spec);
        Ok((file, plan))
    }

    fn read_rig<'a>(&self, bytes: &'a [u8], query: &RigQuery, max_bytes: usize) -> Result<Read<'a>, Problem> {
        let glb = glb::read(bytes, max_bytes)?;
        let tree = Tree::of(&glb)?;
        let builtin = &self.builtins[DEFAULT_SKELETON];
        let found = bones::find(&glb, query.map.as_ref(), builtin)?;
        let rig = figure::build(&glb, &tree, &found, builtin)?;
        let sk = Skeleton::from_spec(rig.spec.clone(), &self.limits).map_err(Problem::from)?;
        let rest = forward(&sk, &rig.rest_pose);
        let animation = pick_animation(&glb, query.animation.as_deref())?;
        let motion = Motion::of(&glb, animation)?;
        // The mapped bones and every node above them move the figure.
        let mut moving: Vec<usize> = Vec::new();
        for &n in rig.bones.values() {
            let mut at = Some(n);
            while let Some(i) = at {
                if !moving.contains(&i) {
                    moving.push(i);
                }
                at = tree.parent[i];
            }
        }
        let times = match &query.times {
            Some(t) => t.clone(),
            None => motion.times_of(&moving),
        };
        let apath = format!("animations[{animation}]");
        if times.len() < 2 {
            return Err(bad(
                apath,
                "the animation moves the mapped bones at fewer than two keyframe times; give times",
            ));
        }
        if times.len() > self.limits.max_keyframes {
            return Err(bad(
                apath,
                format!(
                    "{} keyframe times; a plan takes at most {} (give times: the keyframes to plan through)",
                    times.len(),
                    self.limits.max_keyframes
                ),
            ));
        }
        let mut clamped = Vec::new();
        let mut keyframes = Vec::with_capacity(times.len());
        let mut placed = false;
        for (k, &t) in times.iter().enumerate() {
            let world = tree.world_at(Some(&motion), t);
            let rotation = |n: usize| {
                rotation_of(&world[n]).ok_or_else(|| {
                    bad(format!("nodes[{n}]"), format!("the bone has a degenerate or mirrored transform at {t} s"))
                })
            };
            let (h0, p0) = rig.bind[&rig.root];
            let root_turn = rotation(rig.root)? * h0.inverse();
            let mut turns = BTreeMap::new();
            for (&j, &n) in &rig.bones {
                let delta = rotation(n)? * rig.bind[&n].0.inverse();
                turns.insert(j, rig.turn * (root_turn.inverse() * delta) * rig.turn.inverse());
            }
            let q = fit_pose(&sk, &rest, &turns, (k, t), &mut clamped);
            let pose: Map<String, Value> = sk
                .joints
                .iter()
                .filter(|j| !j.dofs.is_empty())
                .map(|j| (j.name.clone(), json!(q[j.pose_span()])))
                .collect();
            // The figure's frame in the world: turned back from the figure's
            // facing, moved and turned as the root bone.
            let rotation = root_turn * rig.turn.inverse();
            let position = origin_of(&world[rig.root]) - root_turn * p0;
            placed |= rotation.angle() > PLACED_EPS || position.norm() > PLACED_EPS;
            keyframes.push((t, pose, rotation, position));
        }
        let keyframes: Vec<Value> = keyframes
            .into_iter()
            .map(|(time, pose, r, p)| {
                let mut k = json!({ "time": time, "pose": pose });
                if placed {
                    k["root"] = json!({ "position": [p.x, p.y, p.z], "rotation": [r.i, r.j, r.k, r.w] });
                }
                k
            })
            .collect();
        let named = query.obstacles.as_deref().unwrap_or_default();
        let obstacles = props::obstacles(&glb, &tree, self.limits.max_mesh_vertices, named)?;
        let mut request = json!({ "skeleton": rig.spec, "keyframes": keyframes, "obstacles": obstacles });
        // The file's options, then the request's over them.
        let mut options = match glb.gltf.extras.as_ref().and_then(|e| e.get(OPTIONS_KEY)) {
            None => None,
            Some(Value::Object(m)) => Some(m.clone()),
            Some(other) => {
                let got = crate::api::request::scan::JsonType::of(other).described();
                return Err(bad(format!("extras.{OPTIONS_KEY}"), format!("must be an options object, got {got}")));
            }
        };
        if !query.options.is_empty() {
            options.get_or_insert_with(Map::new).extend(query.options.clone());
        }
        if let Some(options) = options {
            request["options"] = Value::Object(options);
        }
        Ok(Read { glb, tree, rig, sk, rest, animation, motion, request, clamped })
    }
}

fn pick_animation(glb: &Glb<'_>, name: Option<&str>) -> Result<usize, Problem> {
    let anims = &glb.gltf.animations;
    match name {
        None if anims.is_empty() => Err(bad("animations", "the file has no animation to plan")),
        None => Ok(0),
        Some(n) => anims.iter().position(|a| a.name.as_deref() == Some(n)).ok_or_else(|| {
            let names: Vec<&str> = anims.iter().filter_map(|a| a.name.as_deref()).collect();
            bad("animation", format!("the file has no animation '{n}'{}", did_you_mean(n, names.iter().copied())))
        }),
    }
}

/// A world rotation of the figure turned back into the rig's frame: the
/// rig bone that plays figure joint `j` at the figure's pose `frames`
/// (`W' = Δh·S⁻¹·F'·F(rest)⁻¹·S·W₀`, the fit run backwards).
fn bone_rotation(read: &Read<'_>, root_turn: UnitQuaternion<f64>, frames: &Frames, j: JointId) -> UnitQuaternion<f64> {
    let s = read.rig.turn;
    let node = read.rig.bones[&j];
    let w0 = read.rig.bind[&node].0;
    root_turn * s.inverse() * frames.joint[j].rotation * read.rest.joint[j].rotation.inverse() * s * w0
}
