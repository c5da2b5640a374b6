//! A plan request's world-space numbers in the client's convention
//! ([`Convention`]): checked in the client's own terms, then converted to
//! the glTF axes and metres the core works in. The convention knows only
//! axes and units; the request knows which of its numbers are world-space.

use super::{PlanRequest, RootSpec};
use crate::api::convention::Convention;
use crate::core::collision::ShapeSpec;
use crate::core::error::Errors;
use crate::core::limits::Limits;

impl PlanRequest {
    /// The numbers conversion moves from one component to another or
    /// rescales, checked in the client's own terms (its paths, its unit):
    /// positions, points and vertices, sizes, roots, mesh corners. After
    /// conversion the core checks everything else with the same paths.
    /// Nothing to do for `gltf`, which the core checks as it is.
    pub(crate) fn check_world(&self, convention: Convention, limits: &Limits, e: &mut Errors) {
        let req = self;
        if convention == Convention::Gltf {
            return;
        }
        let max = limits.max_abs_coordinate * convention.units_per_metre();
        let unit = convention.unit();
        let coords = |e: &mut Errors, path: &str, p: &[f64]| {
            for (c, x) in p.iter().enumerate() {
                if !x.is_finite() || x.abs() > max {
                    e.push(format!("{path}[{c}]"), format!("must be a finite number of {unit} within ±{max}, got {x}"));
                }
            }
        };
        let size = |e: &mut Errors, path: String, v: f64, allow_zero: bool| {
            if !(v.is_finite() && v <= max && (v > 0.0 || (allow_zero && v == 0.0))) {
                let need = if allow_zero { "≥ 0" } else { "> 0" };
                e.push(path, format!("must be a finite size in {unit} {need} and ≤ {max}, got {v}"));
            }
        };
        for (i, k) in req.keyframes.iter().enumerate() {
            if let Some(r) = &k.root {
                coords(e, &format!("keyframes[{i}].root.position"), &r.position);
            }
        }
        for (i, o) in req.obstacles.iter().enumerate() {
            coords(e, &format!("obstacles[{i}].position"), &o.position);
            let p = format!("obstacles[{i}].shape");
            match &o.shape {
                ShapeSpec::Cylinder { radius, half_height } => {
                    size(e, format!("{p}.radius"), *radius, false);
                    size(e, format!("{p}.half_height"), *half_height, false);
                }
                ShapeSpec::Capsule { radius, half_height } => {
                    size(e, format!("{p}.radius"), *radius, false);
                    size(e, format!("{p}.half_height"), *half_height, true);
                }
                ShapeSpec::Sphere { radius } => size(e, format!("{p}.radius"), *radius, false),
                ShapeSpec::Box { half_extents } => {
                    for (c, &h) in half_extents.iter().enumerate() {
                        size(e, format!("{p}.half_extents[{c}]"), h, false);
                    }
                }
                ShapeSpec::Convex { points } => {
                    for (k, q) in points.iter().enumerate() {
                        coords(e, &format!("{p}.points[{k}]"), q);
                    }
                }
                ShapeSpec::Mesh { vertices, indices } => {
                    for (k, q) in vertices.iter().enumerate() {
                        coords(e, &format!("{p}.vertices[{k}]"), q);
                    }
                    for (k, t) in indices.iter().enumerate() {
                        for (c, &v) in t.iter().enumerate() {
                            if v as usize >= vertices.len() {
                                e.push(
                                    format!("{p}.indices[{k}][{c}]"),
                                    format!(
                                        "vertex index {v} is out of range (the mesh has {} vertices)",
                                        vertices.len()
                                    ),
                                );
                            }
                        }
                    }
                }
            }
        }
    }

    /// The request's world-space numbers in glTF axes and metres (after
    /// `check_world` found them sound). `clearance` and `proximity`
    /// are converted by the options' own validation, which words its
    /// messages in the client's unit.
    pub fn convert_to_gltf(&mut self, convention: Convention) {
        let req = self;
        if convention == Convention::Gltf {
            return;
        }
        for k in &mut req.keyframes {
            if let Some(r) = &mut k.root {
                *r = RootSpec {
                    position: convention.point_in(r.position),
                    rotation: r.rotation.map(|q| convention.quaternion_in(q)),
                };
            }
        }
        for o in &mut req.obstacles {
            *o = convention.obstacle_in(o);
        }
    }
}
