//! The BVH export read back by a reader written here from the format's
//! description (channels applied in the order listed, each about a
//! coordinate axis of the joint's frame, after the joint's OFFSET; the root
//! placed by its position channels): joint positions composed from the
//! file match the core's forward kinematics of the plan's spline at every
//! frame, for the built-in figure (one channel per DOF, padded to three
//! with zero channels) and for a figure with oblique axes and joints
//! without DOFs (Euler channels).

use crate::support;
use crate::support::{pose_vector, spline_of};

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use serde_json::Value;
use viapoint::api::export::{bvh, uniform_times, Clip, ExportFormat};
use viapoint::api::Engine;
use viapoint::core::kinematics::{forward, forward_placed};
use viapoint::core::limits::Limits;
use viapoint::core::skeleton::{builtin, Skeleton, SkeletonSpec};
use viapoint::core::spline::Spline;

/// A joint of a parsed file: name, parent, offset and channels.
type BvhJoint = (String, Option<usize>, Vector3<f64>, Vec<String>);

/// A parsed BVH file: joints in file order, the frame time and the frames.
struct Parsed {
    joints: Vec<BvhJoint>,
    frame_time: f64,
    frames: Vec<Vec<f64>>,
}

fn parse(text: &str) -> Parsed {
    let mut joints: Vec<BvhJoint> = Vec::new();
    let mut stack: Vec<Option<usize>> = Vec::new();
    let mut lines = text.lines().map(str::trim);
    assert_eq!(lines.next(), Some("HIERARCHY"));
    let mut in_end_site = false;
    let mut pending: Option<usize> = None;
    for line in lines.by_ref() {
        let words: Vec<&str> = line.split_whitespace().collect();
        match words.first().copied() {
            Some("ROOT") | Some("JOINT") => {
                let parent = stack.last().copied().flatten();
                joints.push((words[1].to_string(), parent, Vector3::zeros(), Vec::new()));
                pending = Some(joints.len() - 1);
            }
            Some("End") => {
                in_end_site = true;
                pending = None;
            }
            Some("{") => stack.push(pending),
            Some("}") => {
                stack.pop();
                in_end_site = false;
            }
            Some("OFFSET") if !in_end_site => {
                let j = stack.last().copied().flatten().unwrap();
                joints[j].2 =
                    Vector3::new(words[1].parse().unwrap(), words[2].parse().unwrap(), words[3].parse().unwrap());
            }
            Some("OFFSET") => {}
            Some("CHANNELS") => {
                let j = stack.last().copied().flatten().unwrap();
                let n: usize = words[1].parse().unwrap();
                joints[j].3 = words[2..2 + n].iter().map(|w| w.to_string()).collect();
            }
            Some("MOTION") => break,
            other => panic!("unexpected line {other:?}"),
        }
    }
    let frames_line = lines.next().unwrap();
    let count: usize = frames_line.strip_prefix("Frames:").unwrap().trim().parse().unwrap();
    let frame_time: f64 = lines.next().unwrap().strip_prefix("Frame Time:").unwrap().trim().parse().unwrap();
    let frames: Vec<Vec<f64>> =
        lines.filter(|l| !l.is_empty()).map(|l| l.split_whitespace().map(|x| x.parse().unwrap()).collect()).collect();
    assert_eq!(frames.len(), count);
    let width: usize = joints.iter().map(|j| j.3.len()).sum();
    assert!(frames.iter().all(|f| f.len() == width));
    Parsed { joints, frame_time, frames }
}

impl Parsed {
    /// World position of every joint (by name) at frame `f`.
    fn positions(&self, f: usize) -> Vec<(String, Point3<f64>)> {
        let mut world: Vec<Isometry3<f64>> = Vec::with_capacity(self.joints.len());
        let mut at = 0;
        for (_, parent, offset, channels) in &self.joints {
            let mut local = Isometry3::from_parts(Translation3::from(*offset), UnitQuaternion::identity());
            for c in channels {
                let v = self.frames[f][at];
                at += 1;
                let axis = match &c[..1] {
                    "X" => Vector3::x_axis(),
                    "Y" => Vector3::y_axis(),
                    "Z" => Vector3::z_axis(),
                    _ => panic!("channel {c}"),
                };
                if c.ends_with("position") {
                    local.translation.vector += axis.into_inner() * v;
                } else {
                    local.rotation *= UnitQuaternion::from_axis_angle(&axis, v.to_radians());
                }
            }
            world.push(match parent {
                Some(p) => world[*p] * local,
                None => local,
            });
        }
        self.joints.iter().zip(&world).map(|(j, w)| (j.0.clone(), Point3::from(w.translation.vector))).collect()
    }
}

fn worst_error(parsed: &Parsed, sk: &Skeleton, spline: &Spline, times: &[f64]) -> f64 {
    let mut worst: f64 = 0.0;
    for (f, &t) in times.iter().enumerate() {
        let fk = forward(sk, &spline.eval(t));
        for (name, p) in parsed.positions(f) {
            worst = worst.max((p - fk.origin(sk.joint_index(&name).unwrap())).norm());
        }
    }
    worst
}

#[test]
fn the_built_in_figure_reads_back_to_its_forward_kinematics() {
    let sk = builtin("adult-50th").unwrap();
    for (name, rate) in [("cy_right", 30.0), ("two_obstacles", 24.0)] {
        let (bytes, plan) = Engine::default()
            .export_bytes(support::example(name).as_bytes(), ExportFormat::Bvh, Some(rate), "")
            .unwrap();
        let parsed = parse(std::str::from_utf8(&bytes).unwrap());
        assert_eq!(parsed.joints.len(), sk.joints.len());
        assert!((parsed.frame_time - 1.0 / rate).abs() < 1e-15);
        let plan = serde_json::to_value(plan).unwrap();
        let spline = spline_of(&sk, &plan["keyframes"]);
        let t = uniform_times(0.0, 1.0, rate);
        assert_eq!(parsed.frames.len(), t.len(), "{name}: 1 s at {rate} Hz");
        let e = worst_error(&parsed, &sk, &spline, &t);
        assert!(e < 1e-9, "{name}: joints {e} m from forward kinematics");
    }
}

#[test]
fn every_joint_has_three_rotation_channels_as_blender_requires() {
    // Blender's importer refuses joints of 1 or 2 channels (issue 22): the
    // elbows and wrists (2 DOFs) and knees and ankles (1) are padded with
    // zero channels about their other axes, in X, Y, Z order.
    let sk = builtin("adult-50th").unwrap();
    let (bytes, _) = Engine::default()
        .export_bytes(support::example("cy_right").as_bytes(), ExportFormat::Bvh, Some(30.0), "")
        .unwrap();
    let parsed = parse(std::str::from_utf8(&bytes).unwrap());
    let rotations = |channels: &[String]| channels.iter().filter(|c| c.ends_with("rotation")).count();
    for (name, _, _, channels) in &parsed.joints {
        assert_eq!(rotations(channels), 3, "{name}: {channels:?}");
    }
    assert_eq!(parsed.joints[0].3.len(), 6, "the root: positions and rotations");
    let channels_of = |name: &str| &parsed.joints.iter().find(|j| j.0 == name).unwrap().3;
    // The right elbow: flexion about −X, pronation about +Y, then Z.
    assert_eq!(channels_of("r_elbow"), &["Xrotation", "Yrotation", "Zrotation"]);
    // The right wrist: flexion about +Z, deviation about −X, then Y.
    assert_eq!(channels_of("r_wrist"), &["Zrotation", "Xrotation", "Yrotation"]);
    assert_eq!(channels_of("r_knee"), &["Xrotation", "Yrotation", "Zrotation"]);
    let knee = sk.joint_index("r_knee").unwrap();
    let bvh::Channels::Dofs(dofs) = bvh::channels(&sk, knee, false) else { panic!("the knee's axis is X") };
    assert_eq!(bvh::padding(&dofs).collect::<Vec<_>>(), [1, 2]);
    // The padding is zero in every frame; the DOF channels are the answer's
    // angles (the forward kinematics check above holds them to 1e-9 m).
    let mut at = 0;
    for (name, _, _, channels) in &parsed.joints {
        let j = sk.joint_index(name).unwrap();
        let own = if sk.joints[j].parent.is_none() { channels.len() } else { sk.joints[j].dofs.len() };
        for frame in &parsed.frames {
            assert!(frame[at + own..at + channels.len()].iter().all(|&v| v == 0.0), "{name}: {frame:?}");
        }
        at += channels.len();
    }
}

#[test]
fn oblique_axes_and_joints_without_dofs_are_written_as_euler_angles() {
    let spec: SkeletonSpec = serde_json::from_str(
        r#"{"name":"oblique","joints":[
            {"name":"base","parent":null,"offset":[0.1,1.0,0.2],"dofs":[{"name":"turn","axis":[0,1,0],"min":-90,"max":90}]},
            {"name":"sh","parent":"base","offset":[0,0.3,0],"dofs":[
                {"name":"a","axis":[0.6,0.8,0],"min":-120,"max":120},
                {"name":"b","axis":[0,0,1],"min":-120,"max":120},
                {"name":"c","axis":[0,0.6,0.8],"min":-120,"max":120}]},
            {"name":"fixed","parent":"sh","offset":[0,-0.2,0.05]},
            {"name":"el","parent":"fixed","offset":[0,-0.1,0],"dofs":[
                {"name":"x1","axis":[1,0,0],"min":0,"max":150},
                {"name":"x2","axis":[1,0,0],"min":-30,"max":30}]}
        ],"limbs":[
            {"name":"up","joint":"sh","start":[0,0,0],"end":[0,-0.3,0],"radius":0.04,"mass":2,"com":0.5},
            {"name":"lo","joint":"el","start":[0,0,0],"end":[0,-0.25,0],"radius":0.035,"mass":1.5,"com":0.5}
        ]}"#,
    )
    .unwrap();
    let sk = Skeleton::from_spec(spec, &Limits::default()).unwrap();
    let chans: Vec<bvh::Channels> = sk.joint_ids().map(|j| bvh::channels(&sk, j, false)).collect();
    // base: one channel about +Y; sh: oblique axes; fixed: none; el: X twice.
    assert_eq!(chans[0], bvh::Channels::Dofs(vec![(1, 1.0)]));
    assert!(chans[1..].iter().all(|c| *c == bvh::Channels::Zxy), "{chans:?}");
    let keys: [Vec<f64>; 3] =
        [vec![10.0, 20.0, -30.0, 40.0, 30.0, 5.0], vec![-40.0, 90.0, 60.0, -70.0, 120.0, -20.0], vec![0.0; 6]];
    let times = [0.0, 0.6, 1.3];
    let spline = Spline::interpolate(&times, &keys.iter().map(Vec::as_slice).collect::<Vec<_>>());
    let t = uniform_times(0.0, 1.3, 20.0);
    assert_eq!(t.len(), 27, "1.3 s at 20 Hz: 26 steps and the end");
    let clip = Clip::sample("corrected", &spline, &t);
    let parsed = parse(&bvh::write_bvh(&sk, &clip, 20.0));
    let e = worst_error(&parsed, &sk, &spline, &t);
    assert!(e < 1e-9, "joints {e} m from forward kinematics");
}

#[test]
fn a_root_transform_moves_the_whole_figure() {
    let sk = builtin("adult-50th").unwrap();
    let mut q = vec![0.0; sk.dof_count];
    q[sk.joints[sk.joint_index("r_shoulder").unwrap()].first_dof] = 45.0;
    let spline = Spline::interpolate(&[0.0, 1.0], &[&vec![0.0; sk.dof_count], &q]);
    let t = uniform_times(0.0, 1.0, 10.0);
    let mut clip = Clip::sample("corrected", &spline, &t);
    let place = |t: f64| {
        Isometry3::from_parts(
            Translation3::new(2.0 * t, 0.0, -1.0),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), (90.0 * t).to_radians()),
        )
    };
    clip.root = Some(t.iter().map(|&t| place(t)).collect());
    let parsed = parse(&bvh::write_bvh(&sk, &clip, 10.0));
    let mut worst: f64 = 0.0;
    for (f, &time) in t.iter().enumerate() {
        let fk = forward(&sk, &spline.eval(time));
        for (name, p) in parsed.positions(f) {
            worst = worst.max((p - place(time) * fk.origin(sk.joint_index(&name).unwrap())).norm());
        }
    }
    assert!(worst < 1e-9, "{worst} m");
}

#[test]
fn a_placed_moving_figure_is_exported_where_it_stands() {
    let sk = builtin("adult-50th").unwrap();
    let mut request = support::placed_scene();
    // 1.2 s at 30 Hz is a whole number of frames: the BVH's frames are the
    // JSON answer's baked frames.
    request["options"]["output_rate_hz"] = serde_json::json!(30);
    let body = serde_json::to_vec(&request).unwrap();
    let engine = Engine::default();
    let (bytes, _) = engine.export_bytes(&body, ExportFormat::Bvh, Some(30.0), "rate_hz").unwrap();
    let answer = serde_json::to_value(engine.plan_bytes(&body).unwrap()).unwrap();
    assert_eq!(answer["corrections"].as_array().unwrap().len(), 1, "the walk into the ball is corrected");
    let frames: Vec<&Value> =
        answer["frames"].as_array().unwrap().iter().filter(|f| f.get("extra").is_none()).collect();
    let parsed = parse(std::str::from_utf8(&bytes).unwrap());
    assert_eq!(parsed.frames.len(), frames.len());
    let (name, _, offset, channels) = &parsed.joints[0];
    assert_eq!((name.as_str(), *offset), ("pelvis", Vector3::zeros()));
    assert_eq!(channels, &["Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"]);
    let pelvis = sk.fk_order[0];
    for (f, frame) in frames.iter().enumerate() {
        let place = support::root_of(&frame["root"]);
        // The root channels: the pelvis placed, the figure's turn.
        let row = &parsed.frames[f];
        let at = place * Point3::from(sk.joints[pelvis].offset);
        for c in 0..3 {
            assert!((row[c] - at[c]).abs() < 1e-9, "frame {f} position {c}: {} vs {}", row[c], at[c]);
        }
        let turn = bvh::from_zxy_degrees([row[3], row[4], row[5]]);
        assert!(turn.angle_to(&place.rotation) < 1e-9, "frame {f} rotation");
        // Every joint, the hand's included, where the JSON answer's pose
        // and root put it.
        let fk = forward_placed(&sk, &pose_vector(&sk, &frame["pose"]), place);
        for (joint, p) in parsed.positions(f) {
            let want = fk.origin(sk.joint_index(&joint).unwrap());
            assert!((p - want).norm() < 1e-9, "{joint} at frame {f}: {p} vs {want}");
        }
    }
}
