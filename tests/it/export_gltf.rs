//! The glTF export read back by a reader written from the glTF 2.0
//! specification (`support::gltf`, not the writer's code): the GLB container, every
//! accessor inside its buffer view and the buffer, the animations' sample
//! counts, unit quaternions, the skin's inverse bind matrices, and the
//! figure's joint positions — composed from the file's node hierarchy and
//! animation samples — against the core's forward kinematics of the JSON
//! answer's own keyframes.

use crate::support;

use crate::support::gltf::{parse, Glb};
use crate::support::{pose_vector, spline_of};
use nalgebra::{Isometry3, Matrix4, Point3, Translation3, UnitQuaternion, Vector3};
use serde_json::Value;
use viapoint::api::export::ExportFormat;
use viapoint::api::Engine;
use viapoint::core::kinematics::{forward, forward_placed};
use viapoint::core::skeleton::{builtin, Skeleton};
use viapoint::core::spline::Spline;

/// The export of every example at the default rate, made once for all
/// tests and in parallel (planning is the slow part).
fn example_export(name: &str) -> &'static (Glb, Value) {
    type Exports = std::collections::BTreeMap<String, (Glb, Value)>;
    static EXPORTS: std::sync::OnceLock<Exports> = std::sync::OnceLock::new();
    &EXPORTS.get_or_init(|| {
        std::thread::scope(|scope| {
            let jobs: Vec<_> = support::example_names()
                .into_iter()
                .map(|n| scope.spawn(move || (n.clone(), export(&support::example(&n), None))))
                .collect();
            jobs.into_iter().map(|j| j.join().expect("an export")).collect()
        })
    })[name]
}

fn export(body: &str, rate: Option<f64>) -> (Glb, Value) {
    let engine = Engine::default();
    let (bytes, plan) = engine.export_bytes(body.as_bytes(), ExportFormat::Gltf, rate, "rate_hz").expect("exports");
    (parse(&bytes), serde_json::to_value(&plan).unwrap())
}

/// Largest distance between the file's joint nodes and the core's forward
/// kinematics of `pose`.
fn joint_error(glb: &Glb, sk: &Skeleton, channels: &[(usize, String, Vec<Vec<f64>>)], s: usize, pose: &[f64]) -> f64 {
    let world = glb.world_at(channels, s);
    let fk = forward(sk, pose);
    sk.joint_ids()
        .map(|j| (world[glb.node_index(&sk.joints[j].name)].translation.vector - fk.origin(j).coords).norm())
        .fold(0.0, f64::max)
}

#[test]
fn every_example_reads_back_with_accessors_in_bounds_and_unit_quaternions() {
    let sk = builtin("adult-50th").unwrap();
    for name in support::example_names() {
        let (glb, plan) = example_export(&name);
        for i in 0..glb.doc["accessors"].as_array().unwrap().len() {
            glb.accessor(i);
        }
        // 1 s at 30 Hz: 31 samples, 0 to 1 s.
        for animation in ["corrected", "original"] {
            let a = glb.animation(animation);
            for s in a["samplers"].as_array().unwrap() {
                assert_eq!(s["interpolation"], "LINEAR");
                let t = glb.accessor(s["input"].as_u64().unwrap() as usize);
                assert_eq!(t.len(), 31, "{name} {animation}");
                assert_eq!((t[0][0], t[30][0]), (0.0, 1.0));
                assert!(t.windows(2).all(|w| w[1][0] > w[0][0]));
                for q in glb.accessor(s["output"].as_u64().unwrap() as usize) {
                    let n = q.iter().map(|x| x * x).sum::<f64>().sqrt();
                    assert!((n - 1.0).abs() < 1e-6, "{name}: |q| = {n}");
                }
            }
            // One channel per joint with DOFs.
            let with_dofs = sk.joints.iter().filter(|j| !j.dofs.is_empty()).count();
            assert_eq!(a["channels"].as_array().unwrap().len(), with_dofs);
        }
        // Every obstacle is a node with a mesh; every correction a marker.
        for o in support::example_value(&name)["obstacles"].as_array().unwrap() {
            let n = &glb.doc["nodes"][glb.node_index(o["id"].as_str().unwrap())];
            assert!(n["mesh"].is_u64(), "{name}: obstacle {} has a mesh", o["id"]);
        }
        let markers = glb.doc["nodes"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|n| {
                n["name"]
                    .as_str()
                    .unwrap()
                    .strip_prefix("via ")
                    .is_some_and(|r| r.starts_with(|c: char| c.is_ascii_digit()))
            })
            .count();
        assert_eq!(markers, plan["corrections"].as_array().unwrap().len(), "{name}");
        assert_eq!(glb.doc["asset"]["extras"]["status"], plan["status"]);
    }
}

#[test]
fn joint_positions_match_forward_kinematics_at_every_sample() {
    let sk = builtin("adult-50th").unwrap();
    for name in ["cy_right", "cz_left", "two_obstacles"] {
        let request = support::example_value(name);
        let (glb, plan) = example_export(name);
        let corrected = spline_of(&sk, &plan["keyframes"]);
        let original = spline_of(&sk, &request["keyframes"]);
        for (animation, spline) in [("corrected", &corrected), ("original", &original)] {
            let a = glb.channels(glb.animation(animation));
            let a = a.as_slice();
            // t = 0 is the first keyframe itself.
            let first = pose_vector(&sk, &request["keyframes"][0]["pose"]);
            let e0 = joint_error(glb, &sk, a, 0, &first);
            assert!(e0 < 1e-6, "{name} {animation} at t = 0: {e0} m");
            for s in 0..31 {
                let e = joint_error(glb, &sk, a, s, &spline.eval(s as f64 / 30.0));
                assert!(e < 1e-6, "{name} {animation} sample {s}: {e} m");
            }
        }
        // The two animations differ where a via point was inserted.
        if plan["corrections"].as_array().unwrap().is_empty() {
            continue;
        }
        let original = glb.channels(glb.animation("original"));
        let mid =
            (0..31).map(|s| joint_error(glb, &sk, &original, s, &corrected.eval(s as f64 / 30.0))).fold(0.0, f64::max);
        assert!(mid > 0.01, "{name}: the original animation is not the corrected one ({mid} m)");
    }
}

#[test]
fn the_skin_binds_the_rest_pose_and_markers_sit_at_the_via_points() {
    let sk = builtin("adult-50th").unwrap();
    let (glb, plan) = example_export("cy_right");
    let skin = &glb.doc["skins"][0];
    let ibm = glb.accessor(skin["inverseBindMatrices"].as_u64().unwrap() as usize);
    let rest = forward(&sk, &vec![0.0; sk.dof_count]);
    for (k, joint) in skin["joints"].as_array().unwrap().iter().enumerate() {
        let node = joint.as_u64().unwrap() as usize;
        let j = sk.joint_index(glb.doc["nodes"][node]["name"].as_str().unwrap()).unwrap();
        let m = Matrix4::from_column_slice(&ibm[k]);
        let product = m * rest.joint[j].to_homogeneous();
        assert!((product - Matrix4::identity()).abs().max() < 1e-6, "joint {j:?}: {product}");
    }
    // The body's vertices are bound to one joint each, weight 1.
    let prim = &glb.doc["meshes"][0]["primitives"][0];
    let weights = glb.accessor(prim["attributes"]["WEIGHTS_0"].as_u64().unwrap() as usize);
    assert!(weights.iter().all(|w| w == &[1.0, 0.0, 0.0, 0.0]));
    // The Cy via point: the hand's tip at the inserted keyframe.
    let inserted = plan["keyframes"].as_array().unwrap().iter().find(|k| k["inserted"] == true).unwrap();
    let fk = forward(&sk, &pose_vector(&sk, &inserted["pose"]));
    let hand = &sk.limbs[sk.limb_index("r_hand").unwrap()];
    let tip = fk.point(hand.joint, &hand.end);
    let marker =
        glb.doc["nodes"].as_array().unwrap().iter().find(|n| n["name"].as_str().unwrap().starts_with("via 0")).unwrap();
    let p: Vec<f64> = marker["translation"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert!((Point3::new(p[0], p[1], p[2]) - tip).norm() < 1e-6, "{p:?} vs {tip}");
    assert_eq!(marker["extras"]["obstacle"], "Cy");
}

#[test]
fn the_rate_sets_the_sample_count_and_an_uneven_span_keeps_its_end() {
    let body = support::example("cy_right").replace("\"time\": 1", "\"time\": 0.95");
    let (glb, _) = export(&body, Some(10.0));
    let a = glb.animation("corrected");
    let t = glb.accessor(a["samplers"][0]["input"].as_u64().unwrap() as usize);
    let t: Vec<f64> = t.iter().map(|r| r[0]).collect();
    assert_eq!(t.len(), 11, "{t:?}");
    assert!((t[9] - 0.9).abs() < 1e-6 && t[10] == f64::from(0.95f32), "{t:?}");
    let engine = Engine::default();
    let p = engine.export_bytes(body.as_bytes(), ExportFormat::Gltf, Some(0.0), "rate_hz").unwrap_err();
    assert_eq!((p.status, p.errors[0].path.as_str()), (422, "rate_hz"));
}

#[test]
fn a_root_transform_animates_the_root_joint() {
    use viapoint::api::export::{clip_times, gltf, Clip, ExportScene};
    let sk = builtin("adult-50th").unwrap();
    let mut q = vec![0.0; sk.dof_count];
    q[sk.joints[sk.joint_index("l_elbow").unwrap()].first_dof] = 90.0;
    let spline = Spline::interpolate(&[0.0, 1.0], &[&vec![0.0; sk.dof_count], &q]);
    let t = clip_times(0.0, 1.0, 10.0);
    let place = |t: f64| {
        Isometry3::from_parts(
            Translation3::new(0.0, 0.5 * t, 3.0 * t),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), (30.0 * t).to_radians()),
        )
    };
    let mut clip = Clip::sample("corrected", &spline, &t);
    clip.root = Some(t.iter().map(|&t| place(t)).collect());
    let mut original = Clip::sample("original", &spline, &t);
    original.root = clip.root.clone();
    let scene = ExportScene {
        skeleton: &sk,
        obstacles: &[],
        clips: vec![clip, original],
        markers: vec![],
        rate_hz: 10.0,
        status: "collision_free".into(),
    };
    let glb = parse(&gltf::write_glb(&scene));
    let channels = glb.channels(glb.animation("corrected"));
    assert!(channels.iter().any(|(n, p, _)| *n == sk.fk_order[0].index() && p == "translation"));
    let mut worst: f64 = 0.0;
    for (s, &time) in t.iter().enumerate() {
        let world = glb.world_at(&channels, s);
        let fk = forward(&sk, &spline.eval(time));
        for j in sk.joint_ids() {
            let p = world[glb.node_index(&sk.joints[j].name)].translation.vector;
            worst = worst.max((Point3::from(p) - place(time) * fk.origin(j)).norm());
        }
    }
    assert!(worst < 1e-6, "{worst} m");
}

/// Within float32 rounding of `want` (glTF buffers hold 32-bit floats).
fn f32_close(got: f64, want: f64, what: &str) {
    assert!((got - want).abs() <= 2.0 * f64::from(f32::EPSILON) * want.abs().max(1.0), "{what}: {got} vs {want}");
}

#[test]
fn a_placed_moving_figure_is_exported_where_it_stands() {
    let sk = builtin("adult-50th").unwrap();
    let mut request = support::placed_scene();
    // The JSON answer's frames on the export's own grid, with their roots.
    request["options"]["output_rate_hz"] = serde_json::json!(30);
    let body = serde_json::to_vec(&request).unwrap();
    let engine = Engine::default();
    let (bytes, exported_plan) = engine.export_bytes(&body, ExportFormat::Gltf, None, "rate_hz").unwrap();
    let answer = serde_json::to_value(engine.plan_bytes(&body).unwrap()).unwrap();
    assert_eq!(answer["status"], "collision_free", "{answer}");
    assert_eq!(answer["corrections"].as_array().unwrap().len(), 1, "the walk into the ball is corrected");
    // The plan that comes with the file is the JSON answer itself (roots included).
    let mut exported_plan = serde_json::to_value(exported_plan).unwrap();
    let mut expected = answer.clone();
    support::zero_elapsed_value(&mut exported_plan);
    support::zero_elapsed_value(&mut expected);
    assert_eq!(exported_plan, expected);

    let glb = parse(&bytes);
    let frames: Vec<&Value> =
        answer["frames"].as_array().unwrap().iter().filter(|f| f.get("extra").is_none()).collect();
    assert_eq!(frames.len(), 37, "1.2 s at 30 Hz");
    let pelvis = sk.fk_order[0];
    let offset = sk.joints[pelvis].offset;
    let hand = &sk.limbs[sk.limb_index("r_hand").unwrap()];
    for animation in ["corrected", "original"] {
        let channels = glb.channels(glb.animation(animation));
        let track = |path: &str| {
            channels.iter().find(|(n, p, _)| *n == pelvis.index() && p == path).map(|(_, _, out)| out.clone()).unwrap()
        };
        let (translation, rotation) = (track("translation"), track("rotation"));
        assert_eq!(translation.len(), frames.len());
        for (s, frame) in frames.iter().enumerate() {
            // The root node holds the placement at the sample: the pelvis
            // at its offset in the placed figure frame, turned with it.
            let place = support::root_of(&frame["root"]);
            let at = place * Point3::from(offset);
            for c in 0..3 {
                f32_close(translation[s][c], at[c], &format!("{animation} root translation {s}"));
            }
            let q = &rotation[s];
            let got = UnitQuaternion::new_normalize(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]));
            assert!(got.angle_to(&place.rotation) < 1e-6, "{animation} root rotation {s}");
            if animation == "corrected" {
                // The hand's tip from the file's nodes is where the JSON
                // answer's pose puts it, placed by its root.
                let world = glb.world_at(&channels, s);
                let tip = world[glb.node_index(&sk.joints[hand.joint].name)] * hand.end;
                let want = forward_placed(&sk, &pose_vector(&sk, &frame["pose"]), place).point(hand.joint, &hand.end);
                // Float32 translations 3.5 m from the origin and rotations down the arm.
                assert!((tip - want).norm() < 2e-6, "hand at sample {s}: {tip} vs {want}");
            }
        }
    }
    // The via-point marker is at the placed hand of the inserted keyframe.
    let inserted = answer["keyframes"].as_array().unwrap().iter().find(|k| k["inserted"] == true).unwrap();
    let want = forward_placed(&sk, &pose_vector(&sk, &inserted["pose"]), support::root_of(&inserted["root"]))
        .point(hand.joint, &hand.end);
    let marker =
        glb.doc["nodes"].as_array().unwrap().iter().find(|n| n["name"].as_str().unwrap().starts_with("via 0")).unwrap();
    let p: Vec<f64> = marker["translation"].as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect();
    assert!((Point3::new(p[0], p[1], p[2]) - want).norm() < 1e-9, "{p:?} vs {want}");
    // The obstacle stands where the request put it, in world coordinates.
    let ball = &glb.doc["nodes"][glb.node_index("ball")]["translation"];
    assert_eq!(ball, &request["obstacles"][0]["position"]);
}

#[test]
fn an_unplaced_figure_animates_no_root() {
    // Without roots nothing of the root is animated: the files are those
    // of before roots existed.
    let (glb, _) = example_export("cy_right");
    let pelvis = glb.node_index("pelvis");
    for animation in ["corrected", "original"] {
        let channels = glb.channels(glb.animation(animation));
        assert!(channels.iter().all(|(n, _, _)| *n != pelvis), "{animation}");
    }
}
