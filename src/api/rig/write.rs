//! The answer to a rig: the file as it came, with one animation added.
//!
//! `corrected` is the planned animation's copy: every channel of it that
//! the plan does not change points at the original's own accessors (no
//! bytes copied), and the rotation channels of the bones of each arm the
//! planner corrected (shoulder, elbow, wrist) are replaced by new LINEAR
//! channels sampled at the request's rate from the planner's corrected
//! spline, turned back into each bone's local rotation under its parent
//! as the original animation moves it. An arm the planner left alone keeps
//! its original channels, so only the corrected arms' bones differ.
//!
//! Each via point is a node (no mesh) at the task point of its arm at the
//! inserted keyframe, in world space, marked `"extras": {"viapoint": "via
//! point", …}` with the correction's time, arm, task and obstacle, under a
//! node `via points` added to the file's default scene.
//!
//! The JSON chunk is the document as parsed, edited as a
//! `serde_json::Value` — new objects appended to `accessors`,
//! `bufferViews`, `animations` and `nodes` (and the via points' node to the
//! default scene's `nodes`), `buffers[0].byteLength` grown, the plan
//! in `extras.viapoint_plan` and the figure planned in `extras.viapoint_figure` — so every value the file held, known to us
//! or not, is kept (object keys come out in sorted order, numbers exact).
//! The BIN chunk is the original's bytes followed by the new data.

use super::tree::{rotation_of, Tree};
use super::{bone_rotation, Read, CORRECTED, FIGURE_KEY, PLAN_KEY, VIA_MARK};
use crate::api::export::clip_times;
use crate::api::response::Plan;
use crate::core::kinematics::forward;
use crate::core::plan::Outcome;
use crate::core::scene::Scene;
use crate::core::skeleton::{JointId, SkeletonSpec};
use crate::core::spline::Spline;
use nalgebra::{Matrix4, UnitQuaternion};
use serde_json::{json, Value};
use std::collections::BTreeMap;

/// glTF component type: 32-bit float.
const FLOAT: u32 = 5126;

/// What the answer adds to the file.
#[derive(Debug)]
pub struct Added {
    /// The `corrected` animation.
    animation: Value,
    /// New accessors, indices counted from the file's last.
    accessors: Vec<Value>,
    /// New buffer views, offsets counted from the start of the new data.
    views: Vec<Value>,
    /// The new data, appended to the BIN chunk.
    data: Vec<u8>,
    /// A node per via point, each at the task point of its corrected arm.
    markers: Vec<Value>,
}

impl Added {
    fn floats(&mut self, base: (usize, usize), values: &[f32], kind: &str, width: usize, bounds: bool) -> usize {
        while !self.data.len().is_multiple_of(4) {
            self.data.push(0);
        }
        let offset = self.data.len();
        self.data.extend(values.iter().flat_map(|x| x.to_le_bytes()));
        self.views.push(json!({ "buffer": 0, "byteOffset": offset, "byteLength": values.len() * 4 }));
        let view = base.1 + self.views.len() - 1;
        let mut a = json!({ "bufferView": view, "componentType": FLOAT, "count": values.len() / width, "type": kind });
        if bounds {
            let min = values.iter().copied().fold(f32::INFINITY, f32::min);
            let max = values.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            a["min"] = json!([f64::from(min)]);
            a["max"] = json!([f64::from(max)]);
        }
        self.accessors.push(a);
        base.0 + self.accessors.len() - 1
    }
}

/// The nodes on the chains of `nodes` (themselves and every node above
/// them), parents first.
fn chains(tree: &Tree, nodes: &[usize]) -> Vec<usize> {
    let mut on = vec![false; tree.parent.len()];
    for &n in nodes {
        let mut at = Some(n);
        while let Some(i) = at.filter(|&i| !on[i]) {
            on[i] = true;
            at = tree.parent[i];
        }
    }
    tree.order.iter().copied().filter(|&i| on[i]).collect()
}

/// The world matrices at `t` of the original animation of `chain` (as
/// [`chains`] gives it), each node's local transform evaluated once.
fn worlds_at(tree: &Tree, motion: &super::tree::Motion, chain: &[usize], t: f64) -> BTreeMap<usize, Matrix4<f64>> {
    let mut world: BTreeMap<usize, Matrix4<f64>> = BTreeMap::new();
    for &i in chain {
        let local = tree.local_at(i, Some(motion), t);
        let w = tree.parent[i].and_then(|p| world.get(&p)).map_or(local, |p| p * local);
        world.insert(i, w);
    }
    world
}

fn count(doc: &Value, key: &str) -> usize {
    doc.get(key).and_then(Value::as_array).map_or(0, Vec::len)
}

/// The `corrected` animation of a planned rig (see the module documentation).
pub fn corrected(read: &Read<'_>, scene: &Scene, outcome: &Outcome, rate_hz: f64) -> Added {
    let sk = &read.sk;
    let doc = &read.glb.doc;
    let base = (count(doc, "accessors"), count(doc, "bufferViews"));
    let mut added = Added {
        animation: Value::Null,
        accessors: Vec::new(),
        views: Vec::new(),
        data: Vec::new(),
        markers: Vec::new(),
    };
    for m in crate::api::export::markers(sk, &scene.obstacles, &scene.placement, outcome) {
        let p = m.position;
        added.markers.push(json!({
            "name": m.name,
            "translation": [p.x, p.y, p.z],
            "extras": { "viapoint": VIA_MARK, "time_s": m.time, "correction": m.correction, "arm": m.arm,
                        "task": m.task, "obstacle": m.obstacle },
        }));
    }

    // The bones of the corrected arms, parents first.
    let mut replaced: Vec<(JointId, usize)> = Vec::new();
    for c in &outcome.corrections {
        let arm = &sk.arms[c.arm];
        for j in [Some(arm.shoulder), Some(arm.elbow), arm.wrist].into_iter().flatten() {
            if let Some(&n) = read.rig.bones.get(&j) {
                if !replaced.iter().any(|&(_, m)| m == n) {
                    replaced.push((j, n));
                }
            }
        }
    }

    let mut new_channels: Vec<(usize, usize)> = Vec::new();
    let mut input = None;
    if !replaced.is_empty() {
        let k = &scene.keyframes;
        let times = clip_times(k[0].time, k[k.len() - 1].time, rate_hz);
        let t: Vec<f64> = outcome.keyframes.iter().map(|k| k.time).collect();
        let v: Vec<&[f64]> = outcome.keyframes.iter().map(|k| k.pose.as_slice()).collect();
        let spline = Spline::interpolate(&t, &v);
        let (h0, _) = read.rig.bind[&read.rig.root];
        let mut out: BTreeMap<usize, Vec<f32>> = BTreeMap::new();
        let mut previous: BTreeMap<usize, UnitQuaternion<f64>> = BTreeMap::new();
        let mut wanted: Vec<usize> = replaced.iter().filter_map(|&(_, n)| read.tree.parent[n]).collect();
        wanted.push(read.rig.root);
        let chain = chains(&read.tree, &wanted);
        for &time in &times {
            let frames = forward(sk, &spline.eval(time));
            let worlds = worlds_at(&read.tree, &read.motion, &chain, time);
            let world_rotation =
                |n: usize| worlds.get(&n).and_then(rotation_of).unwrap_or_else(UnitQuaternion::identity);
            let root_turn = world_rotation(read.rig.root) * h0.inverse();
            let mut placed: BTreeMap<usize, UnitQuaternion<f64>> = BTreeMap::new();
            for &(j, n) in &replaced {
                let w = bone_rotation(read, root_turn, &frames, j);
                let parent = read.tree.parent[n].map_or(UnitQuaternion::identity(), |p| {
                    placed.get(&p).copied().unwrap_or_else(|| world_rotation(p))
                });
                placed.insert(n, w);
                let mut local = (parent.inverse() * w).into_inner().coords;
                // Consecutive samples on one hemisphere: the short way between them.
                if previous.get(&n).is_some_and(|p| p.coords.dot(&local) < 0.0) {
                    local = -local;
                }
                previous.insert(n, UnitQuaternion::new_unchecked(nalgebra::Quaternion::from(local)));
                out.entry(n).or_default().extend([local.x as f32, local.y as f32, local.z as f32, local.w as f32]);
            }
        }
        let times32: Vec<f32> = times.iter().map(|&t| t as f32).collect();
        input = Some(added.floats(base, &times32, "SCALAR", 1, true));
        for (n, values) in &out {
            let output = added.floats(base, values, "VEC4", 4, false);
            new_channels.push((*n, output));
        }
    }

    // The original's channels, each with a copy of its sampler, but the
    // replaced bones' rotations; then theirs.
    let original = &doc["animations"][read.animation];
    let empty = Vec::new();
    let (mut channels, mut samplers) = (Vec::new(), Vec::new());
    for ch in original.get("channels").and_then(Value::as_array).unwrap_or(&empty) {
        let node = ch["target"]["node"].as_u64().map(|n| n as usize);
        let rotation = ch["target"]["path"].as_str() == Some("rotation");
        if rotation && node.is_some_and(|n| new_channels.iter().any(|&(m, _)| m == n)) {
            continue;
        }
        let sampler = ch["sampler"].as_u64().and_then(|s| original["samplers"].get(s as usize));
        let Some(sampler) = sampler else { continue };
        samplers.push(sampler.clone());
        let mut c = ch.clone();
        c["sampler"] = json!(samplers.len() - 1);
        channels.push(c);
    }
    if let Some(input) = input {
        for &(n, output) in &new_channels {
            samplers.push(json!({ "input": input, "output": output, "interpolation": "LINEAR" }));
            channels.push(json!({ "sampler": samplers.len() - 1, "target": { "node": n, "path": "rotation" } }));
        }
    }
    added.animation = json!({ "name": CORRECTED, "channels": channels, "samplers": samplers });
    added
}

/// The answer file: `glb`'s document with `added` and the plan, its BIN
/// chunk's bytes followed by the new data, and any later chunks as they came.
pub fn assemble(glb: &super::glb::Glb<'_>, mut added: Added, plan: &Plan, figure: &SkeletonSpec) -> Vec<u8> {
    let mut doc = glb.doc.clone();
    let mut bin = glb.bin.to_vec();
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let base = bin.len();
    for v in &mut added.views {
        let at = v["byteOffset"].as_u64().unwrap_or(0) as usize;
        v["byteOffset"] = json!(base + at);
    }
    bin.extend_from_slice(&added.data);
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let push = |doc: &mut Value, key: &str, items: Vec<Value>| {
        if items.is_empty() {
            return;
        }
        if !doc.get(key).is_some_and(Value::is_array) {
            doc[key] = json!([]);
        }
        if let Some(a) = doc[key].as_array_mut() {
            a.extend(items);
        }
    };
    if !added.data.is_empty() {
        match doc.get_mut("buffers").and_then(Value::as_array_mut).and_then(|b| b.first_mut()) {
            Some(b) => b["byteLength"] = json!(base + added.data.len()),
            None => doc["buffers"] = json!([{ "byteLength": base + added.data.len() }]),
        }
    }
    push(&mut doc, "bufferViews", std::mem::take(&mut added.views));
    push(&mut doc, "accessors", std::mem::take(&mut added.accessors));
    let plan = serde_json::to_value(plan).unwrap_or(Value::Null);
    let figure = serde_json::to_value(figure).unwrap_or(Value::Null);
    match doc.get_mut("extras") {
        None => doc["extras"] = json!({ PLAN_KEY: plan, FIGURE_KEY: figure }),
        Some(Value::Object(o)) => {
            o.insert(PLAN_KEY.into(), plan);
            o.insert(FIGURE_KEY.into(), figure);
        }
        // Extras that are not an object are the file's: the plan goes on the animation.
        Some(_) => added.animation["extras"] = json!({ PLAN_KEY: plan, FIGURE_KEY: figure }),
    }
    push(&mut doc, "animations", vec![added.animation]);
    // The via points under one node of the file's default scene (none
    // without a scene: nodes no scene shows are of no use).
    let scene = doc.get("scene").and_then(Value::as_u64).unwrap_or(0) as usize;
    let has_scene = doc.get("scenes").and_then(|s| s.get(scene)).is_some_and(Value::is_object);
    if has_scene && !added.markers.is_empty() {
        let base = count(&doc, "nodes");
        let children: Vec<usize> = (base..base + added.markers.len()).collect();
        let group = base + children.len();
        let mut nodes = std::mem::take(&mut added.markers);
        nodes.push(json!({ "name": "via points", "children": children }));
        push(&mut doc, "nodes", nodes);
        let roots = &mut doc["scenes"][scene]["nodes"];
        if !roots.is_array() {
            *roots = json!([]);
        }
        if let Some(r) = roots.as_array_mut() {
            r.push(json!(group));
        }
    }

    // A value of strings and finite numbers always serialises.
    let mut json = serde_json::to_vec(&doc).unwrap_or_default();
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    let chunks = 8 + json.len() + if bin.is_empty() { 0 } else { 8 + bin.len() };
    let total = 12 + chunks + glb.tail.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(&super::glb::CHUNK_JSON.to_le_bytes());
    out.extend_from_slice(&json);
    if !bin.is_empty() {
        out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
        out.extend_from_slice(&super::glb::CHUNK_BIN.to_le_bytes());
        out.extend_from_slice(&bin);
    }
    out.extend_from_slice(glb.tail);
    out
}
