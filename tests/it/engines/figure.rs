//! An independent figure (see the parent module): forward kinematics from
//! the skeleton's JSON, and the scene helpers the tests share.

use super::*;

// ---------------------------------------------------------------------------
// An independent figure: forward kinematics from the skeleton's JSON
// ---------------------------------------------------------------------------

pub(super) struct Joint {
    pub(super) name: String,
    pub(super) parent: Option<usize>,
    pub(super) offset: Vector3<f64>,
    pub(super) axes: Vec<Unit<Vector3<f64>>>,
}

pub(super) struct Limb {
    pub(super) joint: usize,
    pub(super) start: Point3<f64>,
    pub(super) end: Point3<f64>,
    pub(super) radius: f64,
}

/// The built-in figure, read from its JSON; `arm` are the arm limbs (the
/// ones checked against obstacles).
pub(super) struct Figure {
    pub(super) joints: Vec<Joint>,
    pub(super) limbs: Vec<Limb>,
    pub(super) arm: Vec<usize>,
}

impl Figure {
    pub(super) fn builtin() -> Self {
        let spec = serde_json::to_value(builtin_spec("adult-50th").unwrap()).unwrap();
        let names: Vec<String> =
            spec["joints"].as_array().unwrap().iter().map(|j| j["name"].as_str().unwrap().into()).collect();
        let v3 = |v: &Value| Vector3::new(f(&v[0]), f(&v[1]), f(&v[2]));
        let joints = spec["joints"]
            .as_array()
            .unwrap()
            .iter()
            .map(|j| Joint {
                name: j["name"].as_str().unwrap().into(),
                parent: j["parent"].as_str().map(|p| names.iter().position(|n| n == p).unwrap()),
                offset: v3(&j["offset"]),
                axes: j["dofs"].as_array().into_iter().flatten().map(|d| Unit::new_normalize(v3(&d["axis"]))).collect(),
            })
            .collect();
        let limb_names: Vec<&str> =
            spec["limbs"].as_array().unwrap().iter().map(|l| l["name"].as_str().unwrap()).collect();
        let limbs = spec["limbs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|l| Limb {
                joint: names.iter().position(|n| n == l["joint"].as_str().unwrap()).unwrap(),
                start: Point3::from(v3(&l["start"])),
                end: Point3::from(v3(&l["end"])),
                radius: f(&l["radius"]),
            })
            .collect();
        let arm = spec["arms"]
            .as_array()
            .unwrap()
            .iter()
            .flat_map(|a| ["upper", "lower", "hand"].map(|k| a[k].as_str().unwrap().to_string()))
            .map(|n| limb_names.iter().position(|l| *l == n).unwrap())
            .collect();
        Figure { joints, limbs, arm }
    }

    /// Local rotations from a pose object `{joint: [degrees]}` (joints
    /// missing are at rest): each DOF's rotation in declared order.
    pub(super) fn rotations_of(&self, pose: &Value) -> Vec<UnitQuaternion<f64>> {
        self.joints
            .iter()
            .map(|j| match pose.get(&j.name) {
                None => UnitQuaternion::identity(),
                Some(a) => j.axes.iter().zip(a.as_array().unwrap()).fold(UnitQuaternion::identity(), |r, (ax, q)| {
                    r * UnitQuaternion::from_axis_angle(ax, f(q).to_radians())
                }),
            })
            .collect()
    }

    /// World frame of every joint: `parent · Translate(offset) · R`, the
    /// root's parent being `root`.
    pub(super) fn world(&self, root: &Isometry3<f64>, local: &[UnitQuaternion<f64>]) -> Vec<Isometry3<f64>> {
        let mut out: Vec<Isometry3<f64>> = Vec::with_capacity(self.joints.len());
        for (j, joint) in self.joints.iter().enumerate() {
            // Parents come first in the built-in figure's JSON.
            let parent = joint.parent.map_or(*root, |p| out[p]);
            out.push(parent * Translation3::from(joint.offset) * local[j]);
        }
        out
    }

    /// The smallest signed gap between an arm limb and an obstacle (in
    /// glTF metres, as the JSON gives it) at these joint frames.
    pub(super) fn gap(&self, frames: &[Isometry3<f64>], obstacles: &[Value]) -> f64 {
        let mut best = f64::INFINITY;
        for &l in &self.arm {
            let limb = &self.limbs[l];
            let seg = Segment::new(frames[limb.joint] * limb.start, frames[limb.joint] * limb.end);
            for o in obstacles {
                let iso = Isometry3::from_parts(
                    Translation3::from(Vector3::new(f(&o["position"][0]), f(&o["position"][1]), f(&o["position"][2]))),
                    o.get("rotation").map_or(UnitQuaternion::identity(), quaternion),
                );
                let s = &o["shape"];
                let d = match s["type"].as_str().unwrap() {
                    "cylinder" => query::distance(
                        &iso,
                        &Cylinder::new(f(&s["half_height"]), f(&s["radius"])),
                        &Isometry3::identity(),
                        &seg,
                    ),
                    "sphere" => query::distance(&iso, &Ball::new(f(&s["radius"])), &Isometry3::identity(), &seg),
                    other => panic!("shape {other}"),
                }
                .unwrap();
                best = best.min(d - limb.radius);
            }
        }
        best
    }
}

pub(super) fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("a number: {v}"))
}

pub(super) fn quaternion(q: &Value) -> UnitQuaternion<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(f(&q[3]), f(&q[0]), f(&q[1]), f(&q[2])))
}

pub(super) fn root(r: &Value) -> Isometry3<f64> {
    let p = &r["position"];
    Isometry3::from_parts(
        Translation3::new(f(&p[0]), f(&p[1]), f(&p[2])),
        r.get("rotation").map_or(UnitQuaternion::identity(), quaternion),
    )
}

/// Position linear, rotation by nalgebra's own slerp.
pub(super) fn lerp_root(a: &Isometry3<f64>, b: &Isometry3<f64>, s: f64) -> Isometry3<f64> {
    let p = a.translation.vector.lerp(&b.translation.vector, s);
    Isometry3::from_parts(Translation3::from(p), a.rotation.try_slerp(&b.rotation, s, 1e-12).unwrap_or(a.rotation))
}

/// Unoptimised builds on a busy machine plan slowly: no deadline should cut
/// these plans short, or they would answer `unresolved` for the wrong reason.
pub(super) const SLOW_OK: &[&str] = &["--deadline-ms", "600000"];

pub(super) async fn plan(s: &TestServer, req: &Value) -> Value {
    let res = s.post_json("/v1/plan", req).await;
    let status = res.status();
    let body: Value = res.json().await.unwrap();
    assert_eq!(status, 200, "{body}");
    body
}
