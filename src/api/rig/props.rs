//! The obstacles of a rig's scene: mesh nodes marked
//! `"extras": {"viapoint": "obstacle"}` (a custom property in Blender) or
//! named by the request (`?obstacles=Pole,Table`), each where the node
//! stands at rest: the sphere, box, cylinder or capsule its mesh is, where
//! it is one ([`super::fit`]), else the convex hull of its vertices.

use super::fit::fit;
use super::glb::{bad, Glb};
use super::tree::{origin_of, rotation_of, Tree};
use super::OBSTACLE_MARK;
use crate::api::problem::Problem;
use crate::core::error::{did_you_mean, Errors};
use nalgebra::{Point3, Vector3};
use serde_json::{json, Value};

/// The obstacles, in the request format: the nodes marked as obstacles
/// and those `named`, each once, in the file's order, named as the node
/// (made unique by its index where two share a name); each the primitive
/// its mesh is, else its hull.
///
/// # Errors
/// 422 at `obstacles[k]` for a name no node has or whose nodes have no
/// mesh (with the nearest mesh node's name); at `nodes[i].mesh` for a
/// marked node without a mesh; at `nodes[i]` for a mesh over
/// `max_vertices`; and the accessors' own errors.
pub fn obstacles(glb: &Glb<'_>, tree: &Tree, max_vertices: usize, named: &[String]) -> Result<Vec<Value>, Problem> {
    let nodes = &glb.gltf.nodes;
    let mut chosen = vec![false; nodes.len()];
    let mut e = Errors::default();
    for (k, name) in named.iter().enumerate() {
        let with_name: Vec<usize> = (0..nodes.len()).filter(|&i| nodes[i].name.as_deref() == Some(name)).collect();
        let meshes: Vec<usize> = with_name.iter().copied().filter(|&i| nodes[i].mesh.is_some()).collect();
        if meshes.is_empty() {
            let mesh_nodes: Vec<&str> =
                nodes.iter().filter(|n| n.mesh.is_some()).filter_map(|n| n.name.as_deref()).collect();
            let reason = match with_name.first() {
                Some(i) => format!("node '{name}' (nodes[{i}]) has no mesh: an obstacle is a mesh node"),
                None => format!("no node is named '{name}'{}", did_you_mean(name, mesh_nodes.iter().copied())),
            };
            e.push(format!("obstacles[{k}]"), reason);
        }
        for i in meshes {
            chosen[i] = true;
        }
    }
    e.finish().map_err(Problem::from)?;
    let world = tree.world_at(None, 0.0);
    let mut out = Vec::new();
    let mut ids: Vec<String> = Vec::new();
    for (i, node) in nodes.iter().enumerate() {
        let marked =
            node.extras.as_ref().and_then(|e| e.get("viapoint")).and_then(Value::as_str) == Some(OBSTACLE_MARK);
        if !marked && !chosen[i] {
            continue;
        }
        let path = format!("nodes[{i}]");
        let mesh = node
            .mesh
            .and_then(|m| glb.gltf.meshes.get(m))
            .ok_or_else(|| bad(format!("{path}.mesh"), "an obstacle node needs a mesh"))?;
        let mut points: Vec<[f64; 3]> = Vec::new();
        for p in &mesh.primitives {
            let Some(&a) = p.attributes.get("POSITION") else { continue };
            let rows = glb.rows(a, &["VEC3"])?;
            if points.len() + rows.len() > max_vertices {
                return Err(bad(&path, format!("its mesh has over {max_vertices} vertices, the limit of an obstacle")));
            }
            for r in rows {
                let v = world[i].transform_point(&Point3::new(r[0], r[1], r[2]));
                points.push([v.x, v.y, v.z]);
            }
        }
        let base = node.name.clone().unwrap_or_else(|| format!("node {i}"));
        let id = if ids.contains(&base) { format!("{base} #{i}") } else { base };
        ids.push(id.clone());
        // Fitted in the node's own frame, so a turned prop keeps its axes.
        let fitted = rotation_of(&world[i]).and_then(|r| {
            let o = origin_of(&world[i]);
            let local: Vec<Vector3<f64>> = points.iter().map(|p| r.inverse() * (Vector3::from(*p) - o)).collect();
            let f = fit(&local)?;
            let shape = serde_json::to_value(&f.shape).ok()?;
            let (at, turn) = (o + r * f.center, r * f.turn);
            Some(json!({ "id": id, "shape": shape, "position": [at.x, at.y, at.z], "rotation": [turn.i, turn.j, turn.k, turn.w] }))
        });
        out.push(fitted.unwrap_or_else(
            || json!({ "id": id, "shape": { "type": "convex", "points": points }, "position": [0.0, 0.0, 0.0] }),
        ));
    }
    Ok(out)
}
