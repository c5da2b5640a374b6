//! The conventions, written out independently (see the parent module):
//! glTF's axes and metres into each client's, and scenes moved rigidly.

use super::*;

// ---------------------------------------------------------------------------
// The conventions, written out independently: glTF → client
// ---------------------------------------------------------------------------

#[derive(Clone, Copy, Debug)]
pub(super) enum Conv {
    Unity,
    Unreal,
}

impl Conv {
    pub(super) fn name(self) -> &'static str {
        match self {
            Conv::Unity => "unity",
            Conv::Unreal => "unreal",
        }
    }

    /// Unity mirrors X; Unreal is X forward (glTF Z), Y right (−glTF X), Z up (glTF Y), in cm.
    pub(super) fn point(self, p: [f64; 3]) -> [f64; 3] {
        match self {
            Conv::Unity => [-p[0], p[1], p[2]],
            Conv::Unreal => [100.0 * p[2], -100.0 * p[0], 100.0 * p[1]],
        }
    }

    pub(super) fn point_back(self, p: [f64; 3]) -> [f64; 3] {
        match self {
            Conv::Unity => [-p[0], p[1], p[2]],
            Conv::Unreal => [-p[1] / 100.0, p[2] / 100.0, p[0] / 100.0],
        }
    }

    /// R' = A R Aᵀ: the vector part turns as a pseudo-vector (det A = −1).
    pub(super) fn quat(self, q: [f64; 4]) -> [f64; 4] {
        match self {
            Conv::Unity => [q[0], -q[1], -q[2], q[3]],
            Conv::Unreal => [-q[2], q[0], -q[1], q[3]],
        }
    }

    pub(super) fn quat_back(self, q: [f64; 4]) -> [f64; 4] {
        match self {
            Conv::Unity => [q[0], -q[1], -q[2], q[3]],
            Conv::Unreal => [q[1], -q[2], -q[0], q[3]],
        }
    }

    pub(super) fn length(self, x: f64) -> f64 {
        match self {
            Conv::Unity => x,
            Conv::Unreal => 100.0 * x,
        }
    }

    pub(super) fn unit_symbol(self) -> &'static str {
        match self {
            Conv::Unity => "m",
            Conv::Unreal => "cm",
        }
    }

    pub(super) fn request(self, gltf: &Value) -> Value {
        let mut r = gltf.clone();
        r["convention"] = json!(self.name());
        for k in r["keyframes"].as_array_mut().unwrap() {
            if let Some(root) = k.get_mut("root") {
                root["position"] = json!(self.point(arr3(&root["position"])));
                if let Some(q) = root.get("rotation").cloned() {
                    root["rotation"] = json!(self.quat(arr4(&q)));
                }
            }
        }
        for o in r["obstacles"].as_array_mut().unwrap() {
            o["position"] = json!(self.point(arr3(&o["position"])));
            if let Some(q) = o.get("rotation").cloned() {
                o["rotation"] = json!(self.quat(arr4(&q)));
            }
            let s = o["shape"].as_object_mut().unwrap();
            for k in ["radius", "half_height"] {
                if let Some(v) = s.get_mut(k) {
                    *v = json!(self.length(f(v)));
                }
            }
        }
        if let Some(o) = r.get_mut("options") {
            for k in ["clearance", "proximity"] {
                if let Some(v) = o.get_mut(k) {
                    *v = json!(self.length(f(v)));
                }
            }
        }
        r
    }
}

pub(super) fn arr3(v: &Value) -> [f64; 3] {
    [f(&v[0]), f(&v[1]), f(&v[2])]
}

pub(super) fn arr4(v: &Value) -> [f64; 4] {
    [f(&v[0]), f(&v[1]), f(&v[2]), f(&v[3])]
}

pub(super) fn close(a: f64, b: f64, tol: f64, what: &str) {
    assert!((a - b).abs() <= tol * (1.0 + a.abs().max(b.abs())), "{what}: {a} vs {b}");
}

/// Every joint angle of two poses agrees to `tol` degrees.
pub(super) fn same_pose(a: &Value, b: &Value, tol: f64, what: &str) {
    let (a, b) = (a.as_object().unwrap(), b.as_object().unwrap());
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>(), "{what}");
    for (j, x) in a {
        for (k, (p, q)) in x.as_array().unwrap().iter().zip(b[j].as_array().unwrap()).enumerate() {
            close(f(p), f(q), tol, &format!("{what} {j}[{k}]"));
        }
    }
}

/// A glTF scene moved as a whole by `iso`: the figure placed by it (at
/// every keyframe) and every obstacle carried along.
pub(super) fn moved(scene: &Value, iso: &Isometry3<f64>) -> Value {
    let mut r = scene.clone();
    let q = |u: &UnitQuaternion<f64>| json!([u.i, u.j, u.k, u.w]);
    for k in r["keyframes"].as_array_mut().unwrap() {
        let t = iso.translation.vector;
        k["root"] = json!({ "position": [t.x, t.y, t.z], "rotation": q(&iso.rotation) });
    }
    for o in r["obstacles"].as_array_mut().unwrap() {
        let p = iso * Point3::from(arr3(&o["position"]));
        o["position"] = json!([p.x, p.y, p.z]);
        let rot = iso.rotation * o.get("rotation").map_or(UnitQuaternion::identity(), quaternion);
        o["rotation"] = q(&rot);
    }
    r
}
