//! A plan as one binary glTF 2.0 file (`.glb`, `model/gltf-binary`), written
//! by hand: a JSON chunk built with `serde_json` and a BIN chunk of
//! little-endian arrays (the glTF 2.0 specification, sections 4 and 5).
//!
//! What it holds (docs/engines.md, "glTF"):
//! - **the skeleton as a skin**: one node per joint, named as the joint,
//!   whose rest transform is its `offset` (rotation identity: all angles 0
//!   is the rest pose); the skin lists every joint node with its inverse
//!   bind matrix (the inverse of the joint's rest world transform);
//! - **the body** as one skinned mesh: every limb's collision capsule, its
//!   vertices bound wholly (weight 1) to the limb's carrying joint;
//! - **the obstacles**, each a node with the obstacle's pose and a mesh of
//!   its surface (round shapes faceted, hulls and meshes as they are);
//! - **two animations**, `corrected` (the answer) and `original` (the input
//!   keyframes alone), one LINEAR rotation channel per joint with DOFs:
//!   the joint's local rotation `Rot(axis₁, q₁)·Rot(axis₂, q₂)·…` as a
//!   quaternion per sample;
//! - **via points** as marker nodes named after their correction.
//!
//! glTF's frame is the contract's (right-handed, +Y up, metres, the figure
//! facing +Z), so nothing is converted. Animation time starts at 0 at the
//! first keyframe (glTF has no negative times); the offset is in
//! `asset.extras.time_origin_s`.

use super::{mesh, Clip, ExportScene, Marker};
use crate::core::kinematics::{forward, local_rotation};
use crate::core::skeleton::Skeleton;
use nalgebra::{Point3, UnitQuaternion, Vector3};
use serde_json::{json, Map, Value};

/// glTF component type: 32-bit float.
const FLOAT: u32 = 5126;
/// glTF component type: unsigned byte.
const UNSIGNED_BYTE: u32 = 5121;
/// glTF component type: unsigned short.
const UNSIGNED_SHORT: u32 = 5123;
/// glTF component type: unsigned int.
const UNSIGNED_INT: u32 = 5125;
/// Buffer view target: vertex attributes.
const ARRAY_BUFFER: u32 = 34962;
/// Buffer view target: indices.
const ELEMENT_ARRAY_BUFFER: u32 = 34963;

/// Divisions around a round obstacle's axis: a 4 cm cylinder's facets then
/// sit within 0.8 mm of its surface.
const OBSTACLE_SEGMENTS: u32 = 32;

/// Radius of a via-point marker, metres: visible next to a hand, small
/// enough not to hide it.
const MARKER_RADIUS_M: f64 = 0.015;

/// GLB chunk type of the JSON chunk (`JSON`).
const CHUNK_JSON: u32 = 0x4E4F_534A;
/// GLB chunk type of the binary chunk (`BIN\0`).
const CHUNK_BIN: u32 = 0x004E_4942;

/// The growing BIN chunk with its buffer views and accessors.
#[derive(Default)]
struct Bin {
    data: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Bin {
    /// Appends `bytes` as a new buffer view, 4-byte aligned (every
    /// component type here is at most 4 bytes).
    fn view(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        while !self.data.len().is_multiple_of(4) {
            self.data.push(0);
        }
        let mut v = json!({ "buffer": 0, "byteOffset": self.data.len(), "byteLength": bytes.len() });
        if let Some(t) = target {
            v["target"] = t.into();
        }
        self.data.extend_from_slice(bytes);
        self.views.push(v);
        self.views.len() - 1
    }

    /// A float accessor of `kind` (`SCALAR`, `VEC3`, `VEC4`, `MAT4`) with
    /// `width` components per element; with `bounds`, the exact per-component
    /// min and max of the stored values (required for positions and
    /// animation inputs, checked by validators to the bit).
    fn floats(&mut self, values: &[f32], kind: &str, width: usize, bounds: bool, target: Option<u32>) -> usize {
        let bytes: Vec<u8> = values.iter().flat_map(|x| x.to_le_bytes()).collect();
        let view = self.view(&bytes, target);
        let mut a = json!({ "bufferView": view, "componentType": FLOAT, "count": values.len() / width, "type": kind });
        if bounds {
            let mut min = vec![f32::INFINITY; width];
            let mut max = vec![f32::NEG_INFINITY; width];
            for chunk in values.chunks(width) {
                for (k, &x) in chunk.iter().enumerate() {
                    min[k] = min[k].min(x);
                    max[k] = max[k].max(x);
                }
            }
            a["min"] = min.iter().map(|&x| f64::from(x)).collect::<Vec<_>>().into();
            a["max"] = max.iter().map(|&x| f64::from(x)).collect::<Vec<_>>().into();
        }
        self.push(a)
    }

    /// Triangle indices, in the smallest unsigned type that holds them.
    fn indices(&mut self, tris: &[[u32; 3]], vertices: usize) -> usize {
        let flat = tris.iter().flatten();
        let (bytes, ty): (Vec<u8>, u32) = if vertices <= usize::from(u16::MAX) {
            // Every index is below `vertices`, so it fits.
            (flat.flat_map(|&i| (i as u16).to_le_bytes()).collect(), UNSIGNED_SHORT)
        } else {
            (flat.flat_map(|&i| i.to_le_bytes()).collect(), UNSIGNED_INT)
        };
        let view = self.view(&bytes, Some(ELEMENT_ARRAY_BUFFER));
        self.push(json!({ "bufferView": view, "componentType": ty, "count": tris.len() * 3, "type": "SCALAR" }))
    }

    /// `JOINTS_0`: one joint per vertex (the others at index 0 with weight 0).
    fn joints(&mut self, joints: &[usize], joint_count: usize) -> usize {
        let (bytes, ty): (Vec<u8>, u32) = if joint_count <= 256 {
            (joints.iter().flat_map(|&j| [j as u8, 0, 0, 0]).collect(), UNSIGNED_BYTE)
        } else {
            (joints.iter().flat_map(|&j| [j as u16, 0, 0, 0]).flat_map(u16::to_le_bytes).collect(), UNSIGNED_SHORT)
        };
        let view = self.view(&bytes, Some(ARRAY_BUFFER));
        self.push(json!({ "bufferView": view, "componentType": ty, "count": joints.len(), "type": "VEC4" }))
    }

    fn push(&mut self, accessor: Value) -> usize {
        self.accessors.push(accessor);
        self.accessors.len() - 1
    }
}

/// Positions as f32 triples.
fn positions(v: &[Point3<f64>]) -> Vec<f32> {
    v.iter().flat_map(|p| [p.x as f32, p.y as f32, p.z as f32]).collect()
}

/// Writes the scene as a `.glb` file.
pub fn write_glb(scene: &ExportScene<'_>) -> Vec<u8> {
    let sk = scene.skeleton;
    let mut bin = Bin::default();
    let mut nodes: Vec<Value> = Vec::new();
    let mut meshes: Vec<Value> = Vec::new();
    // Materials are added as first used: validators flag unused ones.
    let mut materials = vec![material("body", [0.80, 0.62, 0.50, 1.0], false)];
    // Node j is joint j: the glTF node indices are the joints' positions.
    let root = sk.root().index();

    // Joint nodes: node j is joint j, at its rest offset.
    for j in &sk.joints {
        // Node transforms are JSON numbers (doubles), not buffer data: kept exact.
        nodes.push(json!({ "name": j.name, "translation": [j.offset.x, j.offset.y, j.offset.z] }));
    }
    for (j, joint) in sk.joints.iter().enumerate() {
        if let Some(p) = joint.parent {
            let children = nodes[p].as_object_mut().map(|o| o.entry("children").or_insert_with(|| json!([])));
            if let Some(Value::Array(c)) = children {
                c.push(j.into());
            }
        }
    }

    // The skin: inverse bind matrices of the rest pose (all angles 0).
    let rest = forward(sk, &vec![0.0; sk.dof_count]);
    let ibm: Vec<f32> = rest
        .joint
        .iter()
        .flat_map(|iso| iso.inverse().to_homogeneous().as_slice().to_vec())
        .map(|x| x as f32)
        .collect();
    let ibm = bin.floats(&ibm, "MAT4", 16, false, None);
    let skin = json!({ "name": sk.name, "joints": (0..sk.joints.len()).collect::<Vec<_>>(), "skeleton": root, "inverseBindMatrices": ibm });

    // The body: every limb's capsule at rest, bound to its carrying joint.
    let (mut v, mut t, mut bound) = (Vec::new(), Vec::new(), Vec::new());
    for limb in &sk.limbs {
        let frame = &rest.joint[limb.joint];
        let (cv, ct) = mesh::capsule(frame * limb.start, frame * limb.end, limb.radius);
        let base = v.len() as u32;
        t.extend(ct.iter().map(|tri| tri.map(|i| i + base)));
        bound.extend(std::iter::repeat_n(limb.joint.index(), cv.len()));
        v.extend(cv);
    }
    let weights: Vec<f32> = bound.iter().flat_map(|_| [1.0, 0.0, 0.0, 0.0]).collect();
    let body_mesh = json!({ "name": "body", "primitives": [{
        "attributes": {
            "POSITION": bin.floats(&positions(&v), "VEC3", 3, true, Some(ARRAY_BUFFER)),
            "JOINTS_0": bin.joints(&bound, sk.joints.len()),
            "WEIGHTS_0": bin.floats(&weights, "VEC4", 4, false, Some(ARRAY_BUFFER)),
        },
        "indices": bin.indices(&t, v.len()),
        "material": 0,
    }]});
    meshes.push(body_mesh);
    let body = nodes.len();
    nodes.push(json!({ "name": "body", "mesh": 0, "skin": 0 }));
    let mut scene_nodes = vec![root, body];

    // Obstacles, each at its pose.
    if !scene.obstacles.is_empty() {
        materials.push(material("obstacle", [0.35, 0.55, 0.85, 1.0], true));
        let obstacle_material = materials.len() - 1;
        let mut children = Vec::new();
        for o in scene.obstacles {
            let (v, t) = o.surface(OBSTACLE_SEGMENTS);
            meshes.push(json!({ "name": o.id, "primitives": [{
                "attributes": { "POSITION": bin.floats(&positions(&v), "VEC3", 3, true, Some(ARRAY_BUFFER)) },
                "indices": bin.indices(&t, v.len()),
                "material": obstacle_material,
            }]}));
            let pose = o.pose();
            let q = pose.rotation.coords;
            let tr = pose.translation.vector;
            children.push(nodes.len());
            // Marked as an obstacle, so the file can be planned again as a rig.
            nodes.push(json!({
                "name": o.id,
                "mesh": meshes.len() - 1,
                "translation": [tr.x, tr.y, tr.z],
                "rotation": [q.x, q.y, q.z, q.w],
                "extras": { "viapoint": crate::api::rig::OBSTACLE_MARK },
            }));
        }
        scene_nodes.push(nodes.len());
        nodes.push(json!({ "name": "obstacles", "children": children }));
    }

    // Via points: a small sphere at each.
    if !scene.markers.is_empty() {
        materials.push(material("via point", [0.90, 0.15, 0.15, 1.0], false));
        let marker_material = materials.len() - 1;
        let (v, t) = mesh::capsule(Point3::origin(), Point3::origin(), MARKER_RADIUS_M);
        meshes.push(json!({ "name": "via point", "primitives": [{
            "attributes": { "POSITION": bin.floats(&positions(&v), "VEC3", 3, true, Some(ARRAY_BUFFER)) },
            "indices": bin.indices(&t, v.len()),
            "material": marker_material,
        }]}));
        let marker_mesh = meshes.len() - 1;
        let mut children = Vec::new();
        for m in &scene.markers {
            children.push(nodes.len());
            nodes.push(marker_node(m, marker_mesh));
        }
        scene_nodes.push(nodes.len());
        nodes.push(json!({ "name": "via points", "children": children }));
    }

    // Animations, times from 0 at the first sample of the first clip.
    let origin = scene.clips.iter().filter_map(|c| c.times.first().copied()).fold(f64::INFINITY, f64::min);
    let mut time_accessors: Vec<(Vec<f64>, usize)> = Vec::new();
    let mut animations = Vec::new();
    for clip in &scene.clips {
        let input = match time_accessors.iter().find(|(t, _)| *t == clip.times) {
            Some((_, a)) => *a,
            None => {
                let times: Vec<f32> = clip.times.iter().map(|t| (t - origin) as f32).collect();
                let a = bin.floats(&times, "SCALAR", 1, true, None);
                time_accessors.push((clip.times.clone(), a));
                a
            }
        };
        let a = animation(sk, clip, input, &mut bin);
        // glTF requires at least one channel (a figure without DOFs has none).
        if a["channels"].as_array().is_some_and(|c| !c.is_empty()) {
            animations.push(a);
        }
    }

    let mut doc = json!({
        "asset": {
            "version": "2.0",
            "generator": concat!("viapoint ", env!("CARGO_PKG_VERSION")),
            "extras": {
                "status": scene.status,
                "rate_hz": scene.rate_hz,
                "time_origin_s": if origin.is_finite() { origin } else { 0.0 },
                "skeleton": sk.name,
            },
        },
        "scene": 0,
        "scenes": [{ "name": "viapoint plan", "nodes": scene_nodes }],
        "nodes": nodes,
        "meshes": meshes,
        "materials": materials,
        "skins": [skin],
        "animations": animations,
        "accessors": bin.accessors,
        "bufferViews": bin.views,
        "buffers": [{ "byteLength": bin.data.len() }],
    });
    if animations_empty(&doc) {
        if let Some(o) = doc.as_object_mut() {
            o.remove("animations");
        }
    }
    glb(&doc, bin.data)
}

fn animations_empty(doc: &Value) -> bool {
    doc["animations"].as_array().is_none_or(|a| a.is_empty())
}

/// One clip as a glTF animation: a LINEAR rotation sampler per joint with
/// DOFs (and the root's translation when the clip moves the figure).
fn animation(sk: &Skeleton, clip: &Clip, input: usize, bin: &mut Bin) -> Value {
    let root = sk.fk_order[0];
    let mut samplers = Vec::new();
    let mut channels = Vec::new();
    for j in sk.joint_ids() {
        let joint = &sk.joints[j];
        let placed = j == root && clip.root.is_some();
        if joint.dofs.is_empty() && !placed {
            continue;
        }
        let mut out: Vec<f32> = Vec::with_capacity(clip.times.len() * 4);
        let mut prev: Option<UnitQuaternion<f64>> = None;
        let mut translations: Vec<f32> = Vec::new();
        for (s, pose) in clip.poses.iter().enumerate() {
            let mut q = local_rotation(sk, pose, j);
            if let (true, Some(roots)) = (placed, &clip.root) {
                q = roots[s].rotation * q;
                let p = roots[s] * Point3::from(joint.offset);
                translations.extend([p.x as f32, p.y as f32, p.z as f32]);
            }
            // Consecutive samples on the same hemisphere, so an engine's
            // interpolation takes the short way between them.
            let mut c = q.into_inner().coords;
            if prev.is_some_and(|p| p.coords.dot(&c) < 0.0) {
                c = -c;
            }
            prev = Some(UnitQuaternion::new_unchecked(nalgebra::Quaternion::from(c)));
            out.extend([c.x as f32, c.y as f32, c.z as f32, c.w as f32]);
        }
        let output = bin.floats(&out, "VEC4", 4, false, None);
        samplers.push(json!({ "input": input, "output": output, "interpolation": "LINEAR" }));
        channels.push(json!({ "sampler": samplers.len() - 1, "target": { "node": j.index(), "path": "rotation" } }));
        if placed {
            let output = bin.floats(&translations, "VEC3", 3, false, None);
            samplers.push(json!({ "input": input, "output": output, "interpolation": "LINEAR" }));
            channels
                .push(json!({ "sampler": samplers.len() - 1, "target": { "node": j.index(), "path": "translation" } }));
        }
    }
    json!({ "name": clip.name, "samplers": samplers, "channels": channels })
}

fn marker_node(m: &Marker, mesh: usize) -> Value {
    let p: Vector3<f64> = m.position.coords;
    json!({
        "name": m.name,
        "mesh": mesh,
        "translation": [p.x, p.y, p.z],
        "extras": {
            "time_s": m.time,
            "correction": m.correction,
            "arm": m.arm,
            "task": m.task,
            "obstacle": m.obstacle,
        },
    })
}

fn material(name: &str, colour: [f64; 4], double_sided: bool) -> Value {
    let mut m = Map::new();
    m.insert("name".into(), name.into());
    m.insert(
        "pbrMetallicRoughness".into(),
        json!({ "baseColorFactor": colour, "metallicFactor": 0.0, "roughnessFactor": 0.8 }),
    );
    if double_sided {
        m.insert("doubleSided".into(), true.into());
    }
    Value::Object(m)
}

/// The GLB container: a 12-byte header, the JSON chunk padded with spaces,
/// the BIN chunk padded with zeros (glTF 2.0 §4.4).
fn glb(doc: &Value, mut bin: Vec<u8>) -> Vec<u8> {
    // A JSON value of strings and finite numbers always serialises.
    let mut json = serde_json::to_vec(doc).expect("the glTF document serialises");
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(&CHUNK_JSON.to_le_bytes());
    out.extend_from_slice(&json);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(&CHUNK_BIN.to_le_bytes());
    out.extend_from_slice(&bin);
    out
}
