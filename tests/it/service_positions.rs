//! World positions over a real socket: `options.include_positions` on
//! every keyframe and frame equals a second forward kinematics written
//! here — rotation matrices by Rodrigues' formula from the skeleton's
//! offsets and DOF axes as `GET /v1/skeletons/adult-50th` serves them, the
//! root placement applied — to 1e-9 m, for a figure placed away from the
//! origin and turned, in the gltf, unity and unreal conventions, with
//! detection frames and baked ones; and `/v1/mobility` answers in each
//! convention what its gltf answer becomes converted by hand.

use crate::support::{expect_problem, mobility_request, placed_scene, TestServer};
use serde_json::{json, Value};

type M3 = [[f64; 3]; 3];
type V3 = [f64; 3];

fn mul(a: &M3, b: &M3) -> M3 {
    let mut m = [[0.0; 3]; 3];
    for (i, row) in m.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    m
}

fn apply(a: &M3, v: &V3) -> V3 {
    [0, 1, 2].map(|i| (0..3).map(|k| a[i][k] * v[k]).sum())
}

fn transpose(a: &M3) -> M3 {
    [0, 1, 2].map(|i| [0, 1, 2].map(|j| a[j][i]))
}

fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

const I3: M3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// Rotation by `deg` degrees about the unit axis `k` (Rodrigues).
fn rodrigues(k: V3, deg: f64) -> M3 {
    let (s, c) = deg.to_radians().sin_cos();
    let n = (k[0] * k[0] + k[1] * k[1] + k[2] * k[2]).sqrt();
    let k = k.map(|x| x / n);
    let cross = [[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]];
    [0, 1, 2].map(|i| [0, 1, 2].map(|j| I3[i][j] * c + s * cross[i][j] + (1.0 - c) * k[i] * k[j]))
}

/// The rotation matrix of a quaternion `[x, y, z, w]` (normalised first).
fn quat_matrix(q: &Value) -> M3 {
    let q: Vec<f64> = q.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
    let (x, y, z, w) = (q[0] / n, q[1] / n, q[2] / n, q[3] / n);
    [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)],
        [2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)],
        [2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)],
    ]
}

fn v3(v: &Value) -> V3 {
    [0, 1, 2].map(|i| v[i].as_f64().unwrap())
}

/// A convention written out by hand from docs/contract.md §2.7: the matrix
/// taking glTF axes to the client's, and client units per metre.
#[derive(Clone, Copy)]
struct Conv {
    name: &'static str,
    to_client: M3,
    unit: f64,
}

const CONVENTIONS: [Conv; 3] = [
    Conv { name: "gltf", to_client: I3, unit: 1.0 },
    // Unity mirrors X.
    Conv { name: "unity", to_client: [[-1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], unit: 1.0 },
    // Unreal: x = glTF z (forward), y = −glTF x (the figure's right), z = glTF y (up); centimetres.
    Conv { name: "unreal", to_client: [[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], unit: 100.0 },
];

impl Conv {
    fn point_out(&self, p: V3) -> V3 {
        apply(&self.to_client, &p).map(|x| x * self.unit)
    }

    fn point_in(&self, p: V3) -> V3 {
        apply(&transpose(&self.to_client), &p).map(|x| x / self.unit)
    }

    fn direction_out(&self, v: V3) -> V3 {
        apply(&self.to_client, &v)
    }

    /// A client rotation matrix in glTF axes.
    fn rotation_in(&self, r: &M3) -> M3 {
        let m = self.to_client;
        mul(&mul(&transpose(&m), r), &m)
    }

    fn det(&self) -> f64 {
        let m = self.to_client;
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    }

    /// A glTF quaternion in client axes: its vector part is a pseudo-vector.
    fn quaternion_out(&self, q: &Value) -> Value {
        let v = self.direction_out(v3(q)).map(|x| x * self.det());
        json!([v[0], v[1], v[2], q[3]])
    }

    /// The glTF request `req` in this convention: roots and obstacle
    /// positions and sizes converted (the scene's obstacles are spheres).
    fn request(&self, req: &Value) -> Value {
        let mut r = req.clone();
        r["convention"] = json!(self.name);
        for k in r["keyframes"].as_array_mut().unwrap() {
            let root = &mut k["root"];
            root["position"] = json!(self.point_out(v3(&root["position"])));
            root["rotation"] = self.quaternion_out(&root["rotation"]);
        }
        for o in r["obstacles"].as_array_mut().unwrap() {
            o["position"] = json!(self.point_out(v3(&o["position"])));
            let radius = o["shape"]["radius"].as_f64().unwrap();
            o["shape"]["radius"] = json!(radius * self.unit);
        }
        r
    }
}

/// The figure as the service serves it, read here.
struct Figure {
    /// Name, parent, offset, DOF axes; parents listed first.
    joints: Vec<(String, Option<usize>, V3, Vec<V3>)>,
    /// Arm name, elbow joint, hand limb's joint and the limb's end in it.
    arms: Vec<(String, usize, usize, V3)>,
}

impl Figure {
    fn from(spec: &Value) -> Self {
        let names: Vec<&str> = spec["joints"].as_array().unwrap().iter().map(|j| j["name"].as_str().unwrap()).collect();
        let index = |n: &str| names.iter().position(|x| *x == n).unwrap();
        let joints: Vec<_> = spec["joints"]
            .as_array()
            .unwrap()
            .iter()
            .map(|j| {
                let axes = j["dofs"].as_array().into_iter().flatten().map(|d| v3(&d["axis"])).collect();
                (j["name"].as_str().unwrap().to_string(), j["parent"].as_str().map(index), v3(&j["offset"]), axes)
            })
            .collect();
        for (i, j) in joints.iter().enumerate() {
            assert!(j.1.is_none_or(|p| p < i), "parents are listed first");
        }
        let limbs = spec["limbs"].as_array().unwrap();
        let arms = spec["arms"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| {
                let hand = limbs.iter().find(|l| l["name"] == a["hand"]).unwrap();
                (
                    a["name"].as_str().unwrap().to_string(),
                    index(a["elbow"].as_str().unwrap()),
                    index(hand["joint"].as_str().unwrap()),
                    v3(&hand["end"]),
                )
            })
            .collect();
        Figure { joints, arms }
    }

    /// Each joint's world frame (rotation, origin) at `pose` (degrees, by
    /// joint name; joints not named at rest), the root's parent frame at
    /// `root` (glTF).
    fn frames(&self, pose: &Value, root: (M3, V3)) -> Vec<(M3, V3)> {
        let mut out: Vec<(M3, V3)> = Vec::with_capacity(self.joints.len());
        for (name, parent, offset, axes) in &self.joints {
            let (pr, pt) = parent.map_or(root, |p| out[p]);
            let origin = add(pt, apply(&pr, offset));
            let mut r = pr;
            if let Some(angles) = pose.get(name) {
                for (axis, a) in axes.iter().zip(angles.as_array().unwrap()) {
                    r = mul(&r, &rodrigues(*axis, a.as_f64().unwrap()));
                }
            }
            out.push((r, origin));
        }
        out
    }
}

fn close(got: &Value, want: V3, tol: f64, what: &str) {
    let got = v3(got);
    let d = (0..3).map(|i| (got[i] - want[i]).abs()).fold(0.0, f64::max);
    assert!(d <= tol, "{what}: {got:?} vs {want:?} ({d:e} apart)");
}

/// Checks the positions of one keyframe or frame of an answer in `c`.
fn check_positions(fig: &Figure, c: &Conv, at: &Value, what: &str) {
    let root = &at["root"];
    let root = (c.rotation_in(&quat_matrix(&root["rotation"])), c.point_in(v3(&root["position"])));
    let frames = fig.frames(&at["pose"], root);
    let p = &at["positions"];
    let tol = 1e-9 * c.unit;
    let joints = p["joints"].as_object().unwrap_or_else(|| panic!("{what}: no positions in {at}"));
    assert_eq!(joints.len(), fig.joints.len(), "{what}: every joint");
    for (j, (name, ..)) in fig.joints.iter().enumerate() {
        close(&joints[name], c.point_out(frames[j].1), tol, &format!("{what}: {name}"));
    }
    let arms = p["arms"].as_object().unwrap();
    assert_eq!(arms.len(), fig.arms.len());
    for (name, elbow, carrier, end) in &fig.arms {
        let (r, t) = frames[*carrier];
        close(&arms[name]["hand"], c.point_out(add(t, apply(&r, end))), tol, &format!("{what}: {name} hand"));
        close(&arms[name]["elbow"], c.point_out(frames[*elbow].1), tol, &format!("{what}: {name} elbow"));
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn positions_are_an_independent_forward_kinematics_in_every_convention() {
    let s = TestServer::start(&[]).await;
    let spec: Value = s.get("/v1/skeletons/adult-50th").await.json().await.unwrap();
    let fig = Figure::from(&spec);
    let mut scene = placed_scene();
    scene["options"]["include_positions"] = json!(true);
    // Detection frames, then frames baked at 30 Hz.
    let mut sampled = scene.clone();
    sampled["options"]["include_frames"] = json!(true);
    sampled["options"]["frames"] = json!(25);
    let mut baked = scene.clone();
    baked["options"]["output_rate_hz"] = json!(30);
    for c in &CONVENTIONS {
        for (kind, req) in [("sampled", &sampled), ("baked", &baked)] {
            let req = c.request(req);
            let res = s.post_json("/v1/plan", &req).await;
            assert_eq!(res.status(), 200, "{} {kind}", c.name);
            let plan: Value = res.json().await.unwrap();
            let keyframes = plan["keyframes"].as_array().unwrap();
            assert!(keyframes.iter().any(|k| k["inserted"] == true), "{} {kind}: a via point", c.name);
            for (i, k) in keyframes.iter().enumerate() {
                check_positions(&fig, c, k, &format!("{} {kind} keyframes[{i}]", c.name));
            }
            let frames = plan["frames"].as_array().unwrap();
            assert!(frames.len() >= 25, "{} {kind}: {} frames", c.name, frames.len());
            for (i, f) in frames.iter().enumerate() {
                check_positions(&fig, c, f, &format!("{} {kind} frames[{i}]", c.name));
            }
        }
    }
    s.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn positions_are_asked_for_and_checked_like_every_option() {
    let s = TestServer::start(&[]).await;
    let plan: Value = s.post_json("/v1/plan", &placed_scene()).await.json().await.unwrap();
    assert!(plan["keyframes"].as_array().unwrap().iter().all(|k| k.get("positions").is_none()), "off by default");
    for bad in [json!("yes"), json!(1)] {
        let mut req = placed_scene();
        req["options"]["include_positions"] = bad;
        let p = expect_problem(s.post_json("/v1/plan", &req).await, 422).await;
        assert_eq!(p["errors"][0]["path"], "options.include_positions", "{p}");
        assert!(p["errors"][0]["reason"].as_str().unwrap().ends_with("expected a boolean"), "{p}");
    }
    let mut req = placed_scene();
    req["options"]["include_positions"] = Value::Null;
    let p = expect_problem(s.post_json("/v1/plan", &req).await, 422).await;
    assert_eq!(p["errors"][0]["path"], "options.include_positions", "{p}");
    s.shutdown().await;
}

fn rows(v: &Value) -> Vec<Vec<f64>> {
    v.as_array().unwrap().iter().map(|r| r.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()).collect()
}

/// A unit vector signed as the contract says: its largest-magnitude
/// component positive.
fn signed(v: V3) -> V3 {
    let big = (0..3).fold(0, |b, i| if v[i].abs() >= v[b].abs() { i } else { b });
    if v[big] < 0.0 {
        v.map(|x| -x)
    } else {
        v
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mobility_answers_in_the_request_s_convention() {
    let s = TestServer::start(&[]).await;
    let gltf: Value = s.post_json("/v1/mobility", &mobility_request()).await.json().await.unwrap();
    for c in &CONVENTIONS {
        let mut req = mobility_request();
        req["convention"] = json!(c.name);
        let res = s.post_json("/v1/mobility", &req).await;
        assert_eq!(res.status(), 200, "{}", c.name);
        let m: Value = res.json().await.unwrap();
        let tol = 1e-12;
        assert_eq!(m["dofs"], gltf["dofs"]);
        assert_eq!(m["ellipsoid"], gltf["ellipsoid"]);
        assert_eq!(m["eigenvalues"], gltf["eigenvalues"], "1/kg, whatever the axes");
        for key in ["shoulder", "elbow", "point"] {
            let want = c.point_out(v3(&gltf["positions"][key]));
            close(&m["positions"][key], want, tol * c.unit, &format!("{} {key}", c.name));
        }
        // J' = u·A·J column by column; I' = u²·I; W' = A·W·Aᵀ.
        let (j, jc) = (rows(&gltf["jacobian"]), rows(&m["jacobian"]));
        for k in 0..j[0].len() {
            let want = c.point_out([j[0][k], j[1][k], j[2][k]]);
            close(&json!([jc[0][k], jc[1][k], jc[2][k]]), want, tol * c.unit, &format!("{} jacobian {k}", c.name));
        }
        let (i, ic) = (rows(&gltf["inertia"]), rows(&m["inertia"]));
        for (a, b) in i.iter().flatten().zip(ic.iter().flatten()) {
            assert!(
                (a * c.unit * c.unit - b).abs() <= 1e-12 * c.unit * c.unit * a.abs().max(1.0),
                "{} inertia",
                c.name
            );
        }
        let w = rows(&gltf["mobility"]);
        let w: M3 = [0, 1, 2].map(|r| [0, 1, 2].map(|k| w[r][k]));
        let want = mul(&mul(&c.to_client, &w), &transpose(&c.to_client));
        let wc = rows(&m["mobility"]);
        for r in 0..3 {
            close(&json!(wc[r]), want[r], 1e-12, &format!("{} mobility row {r}", c.name));
        }
        for e in 0..3 {
            let want = signed(c.direction_out(v3(&gltf["eigenvectors"][e])));
            close(&m["eigenvectors"][e], want, 1e-15, &format!("{} eigenvector {e}", c.name));
        }
        close(&m["preferred_axis"], v3(&m["eigenvectors"][0]), 0.0, &format!("{} preferred axis", c.name));
    }
    // Not a convention: the options' own message.
    let mut req = mobility_request();
    req["convention"] = json!("blender");
    let p = expect_problem(s.post_json("/v1/mobility", &req).await, 422).await;
    assert_eq!(p["errors"][0]["path"], "convention", "{p}");
    s.shutdown().await;
}
