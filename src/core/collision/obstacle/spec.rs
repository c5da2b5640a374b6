//! The JSON form of an obstacle (docs/contract.md §2) and its validation
//! into an [`Obstacle`]: every field checked with its path, the shape
//! built by parry3d with its bounding capsule and, for the round ones, the
//! closed form of its distance.

use super::*;

// ---------------------------------------------------------------------------
// JSON form
// ---------------------------------------------------------------------------

/// An obstacle as clients send it (docs/contract.md §2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObstacleSpec {
    /// Unique id, echoed in corrections.
    pub id: String,
    /// Geometry in the obstacle's local frame.
    pub shape: ShapeSpec,
    /// Position of the local origin, world frame, metres.
    pub position: [f64; 3],
    /// Orientation quaternion `[x, y, z, w]`; identity when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotation: Option<[f64; 4]>,
}

/// Obstacle geometry (docs/contract.md §2); every size in metres.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum ShapeSpec {
    /// Solid cylinder along local Y, total height `2·half_height`.
    Cylinder {
        /// Radius.
        radius: f64,
        /// Half the height.
        half_height: f64,
    },
    /// Solid ball.
    Sphere {
        /// Radius.
        radius: f64,
    },
    /// Solid box.
    Box {
        /// Half extents along local X, Y, Z.
        half_extents: [f64; 3],
    },
    /// Capsule along local Y; `half_height` is that of the inner segment.
    Capsule {
        /// Radius.
        radius: f64,
        /// Half length of the inner segment.
        half_height: f64,
    },
    /// Convex hull of the points.
    Convex {
        /// Points, local frame.
        points: Vec<[f64; 3]>,
    },
    /// Triangle mesh; a limb wholly inside a closed mesh collides.
    Mesh {
        /// Vertices, local frame.
        vertices: Vec<[f64; 3]>,
        /// Triangles as vertex indices.
        indices: Vec<[u32; 3]>,
    },
}
/// Quaternions within this relative distance of unit norm are normalised;
/// farther ones are a client mistake (docs/contract.md §2: 1%).
const QUATERNION_NORM_TOLERANCE: f64 = 0.01;

/// A client's rotation quaternion `[x, y, z, w]`, normalised when its norm
/// is within 1% of 1 (docs/contract.md §2.1, "Normalisation").
///
/// # Errors
/// What is wrong with it, for the field's message: a non-finite component
/// or a norm farther from 1.
pub fn unit_quaternion([x, y, z, w]: [f64; 4]) -> Result<UnitQuaternion<f64>, String> {
    let q = Quaternion::new(w, x, y, z);
    let n = q.norm();
    if !n.is_finite() {
        Err("components must be finite numbers".into())
    } else if (n - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        Err(format!("quaternion [x, y, z, w] must have unit norm (within 1%); its norm is {n}"))
    } else {
        Ok(UnitQuaternion::from_quaternion(q))
    }
}

impl Obstacle {
    /// Validates every obstacle of a request; paths are relative to the
    /// obstacle array (`[i].shape.radius`).
    ///
    /// # Errors
    /// [`Error::Invalid`] with each broken rule.
    pub fn from_specs(specs: &[ObstacleSpec], limits: &Limits) -> Result<Vec<Obstacle>, Error> {
        let mut e = Errors::default();
        if specs.len() > limits.max_obstacles {
            return Err(Error::field(
                "obstacles",
                format!("{} obstacles; the limit is {}", specs.len(), limits.max_obstacles),
            ));
        }
        let total: usize = specs
            .iter()
            .map(|s| match &s.shape {
                ShapeSpec::Convex { points } => points.len(),
                ShapeSpec::Mesh { vertices, .. } => vertices.len(),
                _ => 0,
            })
            .sum();
        if total > limits.max_total_vertices {
            return Err(Error::field(
                "obstacles",
                format!("{total} vertices in all; the limit is {}", limits.max_total_vertices),
            ));
        }
        let mut ids = HashMap::new();
        let mut out = Vec::with_capacity(specs.len());
        for (i, s) in specs.iter().enumerate() {
            let p = |f: &str| format!("obstacles[{i}].{f}");
            if s.id.is_empty() || s.id.len() > limits.max_name_len {
                e.push(p("id"), format!("must be 1 to {} bytes", limits.max_name_len));
            }
            if let Some(k) = ids.insert(s.id.clone(), i) {
                e.push(p("id"), format!("duplicate obstacle id '{}' (also obstacles[{k}])", s.id));
            }
            let mut pos_ok = true;
            for (k, x) in s.position.iter().enumerate() {
                if !x.is_finite() || x.abs() > limits.max_abs_coordinate {
                    e.push(
                        format!("{}[{k}]", p("position")),
                        format!("must be a finite number of metres within ±{}, got {x}", limits.max_abs_coordinate),
                    );
                    pos_ok = false;
                }
            }
            let rot = match s.rotation {
                None => Some(UnitQuaternion::identity()),
                Some(q) => unit_quaternion(q).map_err(|m| e.push(p("rotation"), m)).ok(),
            };
            let shape = build_shape(&mut e, &format!("obstacles[{i}].shape"), &s.shape, limits);
            if let (true, Some(rot), Some((shape, closed_mesh))) = (pos_ok, rot, shape) {
                let iso = Isometry3::from_parts(Translation3::from(Vector3::from(s.position)), rot);
                let aabb = shape.compute_aabb(&iso);
                let hull = bounding_capsule(&s.shape, &shape, &iso);
                let primitive = match s.shape {
                    // The hull of a ball or a capsule is the shape itself.
                    ShapeSpec::Sphere { .. } | ShapeSpec::Capsule { .. } => {
                        Some(Primitive::Round { a: hull.a, b: hull.b, radius: hull.r })
                    }
                    ShapeSpec::Cylinder { radius, half_height } => {
                        Some(Primitive::Cylinder { iso, radius, half_height })
                    }
                    _ => None,
                };
                out.push(Obstacle { id: s.id.clone(), shape, iso, aabb, hull, closed_mesh, primitive });
            }
        }
        e.finish()?;
        Ok(out)
    }
}

fn build_shape(e: &mut Errors, path: &str, s: &ShapeSpec, limits: &Limits) -> Option<(SharedShape, bool)> {
    let max = limits.max_abs_coordinate;
    let size = |e: &mut Errors, f: &str, v: f64, allow_zero: bool| {
        let ok = v.is_finite() && v <= max && (v > 0.0 || (allow_zero && v == 0.0));
        if !ok {
            let need = if allow_zero { "≥ 0" } else { "> 0" };
            e.push(format!("{path}.{f}"), format!("must be a finite size in metres {need} and ≤ {max}, got {v}"));
        }
        ok
    };
    let before = e.0.len();
    let points = |e: &mut Errors, f: &str, pts: &[[f64; 3]]| -> Vec<Point3<f64>> {
        for (k, p) in pts.iter().enumerate() {
            for (c, x) in p.iter().enumerate() {
                if !x.is_finite() || x.abs() > max {
                    e.push(
                        format!("{path}.{f}[{k}][{c}]"),
                        format!("must be a finite coordinate within ±{max}, got {x}"),
                    );
                }
            }
        }
        pts.iter().map(|p| Point3::from(*p)).collect()
    };
    let shape = match s {
        ShapeSpec::Cylinder { radius, half_height } => {
            let ok = size(e, "radius", *radius, false) & size(e, "half_height", *half_height, false);
            ok.then(|| SharedShape::cylinder(*half_height, *radius))
        }
        ShapeSpec::Sphere { radius } => size(e, "radius", *radius, false).then(|| SharedShape::ball(*radius)),
        ShapeSpec::Box { half_extents: h } => {
            let ok = size(e, "half_extents[0]", h[0], false)
                & size(e, "half_extents[1]", h[1], false)
                & size(e, "half_extents[2]", h[2], false);
            ok.then(|| SharedShape::cuboid(h[0], h[1], h[2]))
        }
        ShapeSpec::Capsule { radius, half_height } => {
            let ok = size(e, "radius", *radius, false) & size(e, "half_height", *half_height, true);
            ok.then(|| SharedShape::capsule_y(*half_height, *radius))
        }
        ShapeSpec::Convex { points: pts } => {
            if pts.len() < 4 || pts.len() > limits.max_mesh_vertices {
                e.push(
                    format!("{path}.points"),
                    format!("a convex hull needs 4 to {} points, got {}", limits.max_mesh_vertices, pts.len()),
                );
                return None;
            }
            let p = points(e, "points", pts);
            if e.0.len() != before {
                return None;
            }
            match SharedShape::convex_hull(&p) {
                Some(s) if s.compute_local_aabb().extents().min() > 1e-9 => Some(s),
                _ => {
                    e.push(
                        format!("{path}.points"),
                        "the points are degenerate (coplanar or coincident): their hull has no volume",
                    );
                    None
                }
            }
        }
        ShapeSpec::Mesh { vertices, indices } => {
            if vertices.len() < 3 || vertices.len() > limits.max_mesh_vertices {
                e.push(
                    format!("{path}.vertices"),
                    format!("a mesh needs 3 to {} vertices, got {}", limits.max_mesh_vertices, vertices.len()),
                );
                return None;
            }
            if indices.is_empty() || indices.len() > limits.max_mesh_triangles {
                e.push(
                    format!("{path}.indices"),
                    format!("a mesh needs 1 to {} triangles, got {}", limits.max_mesh_triangles, indices.len()),
                );
                return None;
            }
            let p = points(e, "vertices", vertices);
            for (k, t) in indices.iter().enumerate() {
                for (c, &i) in t.iter().enumerate() {
                    if i as usize >= vertices.len() {
                        e.push(
                            format!("{path}.indices[{k}][{c}]"),
                            format!("vertex index {i} is out of range (the mesh has {} vertices)", vertices.len()),
                        );
                    }
                }
                if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                    e.push(format!("{path}.indices[{k}]"), "a triangle must have three distinct vertices");
                }
            }
            if e.0.len() != before {
                return None;
            }
            let closed = is_closed(indices);
            match SharedShape::trimesh(p, indices.clone()) {
                Ok(s) => return Some((s, closed)),
                Err(err) => {
                    e.push(path.to_string(), format!("invalid mesh: {err}"));
                    None
                }
            }
        }
    };
    shape.map(|s| (s, false))
}

/// A capsule containing the shape: its own axis for cylinders and capsules,
/// the longest axis for boxes, a point for balls, and the bounding sphere of
/// the local box for hulls and meshes.
fn bounding_capsule(spec: &ShapeSpec, shape: &SharedShape, iso: &Isometry3<f64>) -> Capsule {
    let seg = |a: Vector3<f64>, r: f64| Capsule { a: iso * Point3::from(-a), b: iso * Point3::from(a), r };
    match spec {
        ShapeSpec::Sphere { radius } => seg(Vector3::zeros(), *radius),
        ShapeSpec::Cylinder { radius, half_height } | ShapeSpec::Capsule { radius, half_height } => {
            seg(Vector3::new(0.0, *half_height, 0.0), *radius)
        }
        ShapeSpec::Box { half_extents: h } => {
            let k = (0..3).max_by(|&a, &b| h[a].total_cmp(&h[b])).unwrap_or(0);
            let mut axis = Vector3::zeros();
            axis[k] = h[k];
            let r = (0..3).filter(|&j| j != k).map(|j| h[j] * h[j]).sum::<f64>().sqrt();
            seg(axis, r)
        }
        ShapeSpec::Convex { .. } | ShapeSpec::Mesh { .. } => {
            let local = shape.compute_local_aabb();
            let c = iso * local.center();
            Capsule { a: c, b: c, r: local.half_extents().norm() }
        }
    }
}

/// Watertight: every edge is shared by exactly two triangles.
fn is_closed(indices: &[[u32; 3]]) -> bool {
    let mut edges: HashMap<(u32, u32), u32> = HashMap::new();
    for t in indices {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            *edges.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    edges.values().all(|&n| n == 2)
}
#[cfg(test)]
mod tests {
    use super::super::tests::obstacle;
    use super::*;

    #[test]
    fn bad_shapes_are_rejected_with_paths() {
        let bad = [
            (r#"{"id":"a","shape":{"type":"sphere","radius":-1},"position":[0,0,0]}"#, "obstacles[0].shape.radius"),
            (
                r#"{"id":"a","shape":{"type":"sphere","radius":1},"position":[0,0,0],"rotation":[0,0,0,2]}"#,
                "obstacles[0].rotation",
            ),
            (
                r#"{"id":"a","shape":{"type":"convex","points":[[0,0,0],[1,0,0],[0,1,0],[1,1,0]]},"position":[0,0,0]}"#,
                "obstacles[0].shape.points",
            ),
            (
                r#"{"id":"a","shape":{"type":"mesh","vertices":[[0,0,0],[1,0,0],[0,1,0]],"indices":[[0,1,3]]},"position":[0,0,0]}"#,
                "obstacles[0].shape.indices[0][2]",
            ),
        ];
        for (json, path) in bad {
            let spec: ObstacleSpec = serde_json::from_str(json).unwrap();
            let err = Obstacle::from_specs(&[spec], &Limits::default()).unwrap_err();
            assert_eq!(err.field_errors()[0].path, path, "{json}: {err}");
        }
        let unknown = serde_json::from_str::<ObstacleSpec>(
            r#"{"id":"a","shape":{"type":"sphere","radius":1,"colour":"red"},"position":[0,0,0]}"#,
        );
        assert!(unknown.is_err(), "unknown shape fields are rejected");
    }

    #[test]
    fn nearly_unit_quaternions_are_normalised() {
        let o =
            obstacle(r#"{"id":"s","shape":{"type":"sphere","radius":1},"position":[0,0,0],"rotation":[0,0,0,1.005]}"#);
        assert!((o.iso.rotation.norm() - 1.0).abs() < 1e-12);
    }
}
