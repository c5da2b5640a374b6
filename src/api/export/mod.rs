//! Answers for game engines and DCC tools: a plan as a binary glTF 2.0 scene
//! ([`gltf`]) or as a BVH motion-capture clip ([`bvh`]) — the same plan as
//! the JSON answer of `POST /v1/plan`, baked at a frame rate (docs/engines.md).
//!
//! The motion is sampled from the core's own spline (docs/contract.md §3
//! step 1) at `rate_hz`, so what an engine plays between two baked frames
//! is its own interpolation of two points of that spline. The figure
//! stands where the scene places it (docs/contract.md §2.4): with roots in
//! the request, the root joint is animated by the root transform at each
//! sample and the via-point markers stand at the placed figure's task
//! points; without, nothing of the root is animated, as before roots
//! existed. Files are always in the format's own axes and metres (glTF's,
//! which BVH shares): a request's `convention` is converted at the edge on
//! the way in (docs/contract.md §2.7), so the scene is already in them.
//!
//! This module holds what both formats share: the sampled [`Clip`], the
//! sample grids, the via-point [`Marker`]s, the rate's bounds, and
//! [`Engine::export_bytes`], which validates, plans and writes one request.

pub mod bvh;
pub mod gltf;
mod mesh;

use crate::api::problem::Problem;
use crate::api::response::Plan;
use crate::api::{Engine, PlanRequest};
use crate::core::collision::Obstacle;
use crate::core::kinematics::forward_placed;
use crate::core::mobility::{task_point, TaskPoint};
use crate::core::placement::Placement;
use crate::core::plan::grid_times;
use crate::core::plan::Outcome;
use crate::core::scene::Scene;
use crate::core::skeleton::Skeleton;
use crate::core::spline::Spline;
use nalgebra::{Isometry3, Point3};
use std::time::Instant;

/// The frame rate of an export when the request names none, Hz: the rate
/// most engines and DCC tools default to.
pub const DEFAULT_RATE_HZ: f64 = 30.0;

/// Highest export rate, Hz: above any display or motion-capture rate in
/// use (VR runs at 72–144 Hz, optical capture at up to a few hundred), so
/// a larger value is a slip (a period in milliseconds for a rate).
pub const MAX_RATE_HZ: f64 = 1000.0;

/// Most samples in one exported clip: 11 minutes at 30 Hz, 3.7 minutes at
/// 90 Hz. A glTF export of the built-in figure holds about 450 bytes per
/// sample (two animations of 14 joints), so this keeps an answer under
/// 10 MB.
pub const MAX_EXPORT_SAMPLES: usize = 20_000;

/// An export format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExportFormat {
    /// Binary glTF 2.0 (`model/gltf-binary`, `.glb`).
    Gltf,
    /// Biovision hierarchy (`application/x-bvh`, `.bvh`).
    Bvh,
}

impl ExportFormat {
    /// The media type of the format.
    pub fn media_type(self) -> &'static str {
        match self {
            ExportFormat::Gltf => "model/gltf-binary",
            ExportFormat::Bvh => "application/x-bvh",
        }
    }

    /// The usual file extension, without the dot.
    pub fn extension(self) -> &'static str {
        match self {
            ExportFormat::Gltf => "glb",
            ExportFormat::Bvh => "bvh",
        }
    }
}

/// One sampled motion of the figure: a pose per sample time.
#[derive(Debug, Clone)]
pub struct Clip {
    /// Name of the animation (`corrected`, `original`).
    pub name: String,
    /// Sample times, seconds, strictly increasing.
    pub times: Vec<f64>,
    /// Full pose vectors (degrees), one per time.
    pub poses: Vec<Vec<f64>>,
    /// The figure's root placement per sample (world from figure), when the
    /// figure moves; `None` keeps the root joint at its rest offset.
    pub root: Option<Vec<Isometry3<f64>>>,
}

impl Clip {
    /// Samples a spline at `times`.
    pub fn sample(name: &str, spline: &Spline, times: &[f64]) -> Self {
        Clip {
            name: name.to_owned(),
            times: times.to_vec(),
            poses: times.iter().map(|&t| spline.eval(t)).collect(),
            root: None,
        }
    }
}

/// A via point: where the task point of a corrected arm passes, as a named
/// marker.
#[derive(Debug, Clone)]
pub struct Marker {
    /// Marker name, e.g. `via 0: r_hand past Cy at 0.447 s`.
    pub name: String,
    /// World position of the task point at the via posture, metres.
    pub position: Point3<f64>,
    /// Time of the via posture, seconds.
    pub time: f64,
    /// Index of the correction in the JSON answer's `corrections`.
    pub correction: usize,
    /// The arm corrected.
    pub arm: String,
    /// `hand` or `elbow`.
    pub task: TaskPoint,
    /// What the arm keeps clear of: an obstacle id or a body limb.
    pub obstacle: String,
}

/// Everything an export writes: the figure, the scene, the clips and the
/// via points.
#[derive(Debug, Clone)]
pub struct ExportScene<'a> {
    /// The figure.
    pub skeleton: &'a Skeleton,
    /// The obstacles, in request order.
    pub obstacles: &'a [Obstacle],
    /// The clips; the first is the corrected motion.
    pub clips: Vec<Clip>,
    /// Via points.
    pub markers: Vec<Marker>,
    /// Frame rate the clips were sampled at, Hz.
    pub rate_hz: f64,
    /// `collision_free` or `unresolved`.
    pub status: String,
}

/// Sample times for an animation over `[first, last]` at `rate_hz`: every
/// `1/rate_hz` from `first`, and `last` itself when it falls between two
/// (glTF keeps the exact end; an engine holds the last pose after it).
///
/// The same grid the planner bakes `output_rate_hz` frames on
/// ([`grid_times`]), so a file and a baked answer sample the same instants.
pub fn clip_times(first: f64, last: f64, rate_hz: f64) -> Vec<f64> {
    grid_times(first, last, rate_hz)
}

/// Uniform sample times for formats with a fixed frame time (BVH): every
/// `1/rate_hz` from `first` until `last` is reached, the final frame held
/// at `last` when the span is not a whole number of frames.
pub fn uniform_times(first: f64, last: f64, rate_hz: f64) -> Vec<f64> {
    let span = last - first;
    let frames = (span * rate_hz * (1.0 - 1e-12)).ceil().max(1.0) as usize;
    (0..=frames).map(|i| if i == frames { last } else { (first + i as f64 / rate_hz).min(last) }).collect()
}

/// Checks an export rate and the number of samples it makes of
/// `[first, last]`; `path` names the field that gave the rate.
///
/// # Errors
/// 422 when the rate is not a finite number in (0, [`MAX_RATE_HZ`]], or the
/// clip would have more than [`MAX_EXPORT_SAMPLES`] samples.
pub fn check_rate(rate_hz: f64, first: f64, last: f64, path: &str) -> Result<(), Problem> {
    if !(rate_hz.is_finite() && rate_hz > 0.0 && rate_hz <= MAX_RATE_HZ) {
        return Err(Problem::field(
            path,
            format!("must be a frame rate above 0 and at most {MAX_RATE_HZ} Hz, got {rate_hz}"),
        ));
    }
    if let Some(why) = crate::core::plan::rate_refusal(last - first, rate_hz) {
        return Err(Problem::field(path, why));
    }
    let samples = (last - first) * rate_hz + 2.0;
    if samples > MAX_EXPORT_SAMPLES as f64 {
        return Err(Problem::field(
            path,
            format!(
                "{:.0} samples over the animation's {} s at {rate_hz} Hz; an export holds at most {MAX_EXPORT_SAMPLES} \
                 (lower the rate)",
                samples.floor(),
                last - first
            ),
        ));
    }
    Ok(())
}

/// The via points of a plan: for each correction, the world position of
/// the task point of its arm at the inserted keyframe nearest its time,
/// the figure placed by `placement` at that time.
pub fn markers(sk: &Skeleton, obstacles: &[Obstacle], placement: &Placement, outcome: &Outcome) -> Vec<Marker> {
    let mut out = Vec::with_capacity(outcome.corrections.len());
    for (i, c) in outcome.corrections.iter().enumerate() {
        let key = outcome
            .keyframes
            .iter()
            .filter(|k| k.inserted())
            .min_by(|a, b| (a.time - c.time).abs().total_cmp(&(b.time - c.time).abs()));
        let Some(key) = key else { continue };
        let arm = &sk.arms[c.arm];
        let frames = forward_placed(sk, &key.pose, placement.at(key.time));
        let (position, _) = task_point(sk, arm, &frames, c.task);
        let limb = match c.task {
            TaskPoint::Hand => &sk.limbs[arm.hand_point_limb].name,
            TaskPoint::Elbow => &sk.joints[arm.elbow].name,
        };
        let obstacle = match c.other {
            crate::core::collision::Other::Obstacle(o) => obstacles[o].id.clone(),
            crate::core::collision::Other::Limb(l) => sk.limbs[l].name.clone(),
        };
        out.push(Marker {
            name: format!("via {i}: {limb} past {obstacle} at {:.3} s", key.time),
            position,
            time: key.time,
            correction: i,
            arm: arm.name.clone(),
            task: c.task,
            obstacle,
        });
    }
    out
}

/// Exports: the files' bytes, one per format asked for, and the plan they
/// were made from (the JSON answer, for its status and the metrics).
#[derive(Debug, Clone)]
pub struct Exports {
    /// One file per format, in the order asked.
    pub files: Vec<Vec<u8>>,
    /// The plan, as the JSON answer has it.
    pub plan: Plan,
}

impl Engine {
    /// Parses, validates and plans one request body once, and writes the
    /// plan in each of `formats`, sampled at `rate_hz` (default
    /// [`DEFAULT_RATE_HZ`]); `rate_path` names where the rate came from, for
    /// errors.
    ///
    /// # Errors
    /// Those of [`Engine::plan_bytes`], and 422 at `rate_path` for a rate
    /// out of bounds (see [`check_rate`]).
    pub fn export(
        &self,
        body: &[u8],
        formats: &[ExportFormat],
        rate_hz: Option<f64>,
        rate_path: &str,
    ) -> Result<Exports, Problem> {
        let started = Instant::now();
        let (req, _) = self.parse_plan(body)?;
        self.export_request(req, formats, rate_hz, rate_path, started)
    }

    /// [`Engine::export`] of a parsed request (the gRPC `Export` call's
    /// way in), timed from `started`. The plan is the JSON answer of the
    /// same request, roots, warnings and convention included.
    ///
    /// # Errors
    /// See [`Engine::export`].
    pub fn export_request(
        &self,
        req: PlanRequest,
        formats: &[ExportFormat],
        rate_hz: Option<f64>,
        rate_path: &str,
        started: Instant,
    ) -> Result<Exports, Problem> {
        let rate = rate_hz.unwrap_or(DEFAULT_RATE_HZ);
        let check = |scene: &Scene| {
            let (first, last) = span(scene);
            check_rate(rate, first, last, rate_path)
        };
        let files = |scene: &Scene, outcome: &Outcome| -> Vec<Vec<u8>> {
            formats.iter().map(|&f| write(scene, outcome, f, rate)).collect()
        };
        let (plan, files) = self.plan_and(req, started, check, files)?;
        Ok(Exports { files, plan })
    }

    /// [`Engine::export`] in one format: the file and the plan.
    ///
    /// # Errors
    /// See [`Engine::export`].
    pub fn export_bytes(
        &self,
        body: &[u8],
        format: ExportFormat,
        rate_hz: Option<f64>,
        rate_path: &str,
    ) -> Result<(Vec<u8>, Plan), Problem> {
        let mut e = self.export(body, &[format], rate_hz, rate_path)?;
        Ok((e.files.remove(0), e.plan))
    }
}

/// The first and last keyframe times of a scene.
fn span(scene: &Scene) -> (f64, f64) {
    // A validated scene has at least two keyframes.
    (scene.keyframes[0].time, scene.keyframes[scene.keyframes.len() - 1].time)
}

/// The corrected and the original motion of a planned scene, sampled at
/// `times`, each with the scene's root transform at every sample when the
/// request placed the figure (the original motion has the same roots: they
/// are the input keyframes', which a correction never changes).
pub fn clips(scene: &Scene, outcome: &Outcome, times: &[f64]) -> [Clip; 2] {
    let corrected = {
        let t: Vec<f64> = outcome.keyframes.iter().map(|k| k.time).collect();
        let v: Vec<&[f64]> = outcome.keyframes.iter().map(|k| k.pose.as_slice()).collect();
        Spline::interpolate(&t, &v)
    };
    let original = {
        let t: Vec<f64> = scene.keyframes.iter().map(|k| k.time).collect();
        let v: Vec<&[f64]> = scene.keyframes.iter().map(|k| k.pose.as_slice()).collect();
        Spline::interpolate(&t, &v)
    };
    let mut clips = [Clip::sample("corrected", &corrected, times), Clip::sample("original", &original, times)];
    // At the origin nothing of the root is animated: the files of an
    // unplaced figure stay as they were before roots existed.
    if !scene.placement.is_origin() {
        let roots: Vec<Isometry3<f64>> = times.iter().map(|&t| scene.placement.at(t)).collect();
        for c in &mut clips {
            c.root = Some(roots.clone());
        }
    }
    clips
}

/// Writes a planned scene in `format` at `rate_hz` (already checked).
pub fn write(scene: &Scene, outcome: &Outcome, format: ExportFormat, rate_hz: f64) -> Vec<u8> {
    let (first, last) = span(scene);
    let sk = &scene.skeleton;
    let status = match outcome.verdict {
        crate::core::plan::Verdict::CollisionFree => "collision_free",
        crate::core::plan::Verdict::Unresolved => "unresolved",
    };
    match format {
        ExportFormat::Gltf => {
            let [corrected, original] = clips(scene, outcome, &clip_times(first, last, rate_hz));
            let export = ExportScene {
                skeleton: sk,
                obstacles: &scene.obstacles,
                clips: vec![corrected, original],
                markers: markers(sk, &scene.obstacles, &scene.placement, outcome),
                rate_hz,
                status: status.to_owned(),
            };
            gltf::write_glb(&export)
        }
        ExportFormat::Bvh => {
            let [corrected, _] = clips(scene, outcome, &uniform_times(first, last, rate_hz));
            bvh::write_bvh(sk, &corrected, rate_hz).into_bytes()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_times_end_exactly_at_the_last_keyframe() {
        let t = clip_times(0.0, 1.0, 30.0);
        assert_eq!(t.len(), 31);
        assert_eq!(t[0], 0.0);
        assert_eq!(t[30], 1.0);
        assert!((t[7] - 7.0 / 30.0).abs() < 1e-15);
        // 0.95 s at 10 Hz: the grid to 0.9, then the end.
        let t = clip_times(0.0, 0.95, 10.0);
        assert_eq!(t.len(), 11);
        assert!((t[9] - 0.9).abs() < 1e-15 && t[10] == 0.95);
        assert!(t.windows(2).all(|w| w[1] > w[0]));
        // A negative start is kept (the glTF writer shifts to 0 itself).
        let t = clip_times(-0.5, 0.5, 4.0);
        assert_eq!(t, vec![-0.5, -0.25, 0.0, 0.25, 0.5]);
    }

    #[test]
    fn uniform_times_cover_the_span_at_the_frame_time() {
        let t = uniform_times(0.0, 1.0, 30.0);
        assert_eq!(t.len(), 31);
        assert_eq!(t[30], 1.0);
        // 0.95 s at 10 Hz: 11 frames 0.1 s apart, the last held at 0.95.
        let t = uniform_times(0.0, 0.95, 10.0);
        assert_eq!(t.len(), 11);
        assert!((t[9] - 0.9).abs() < 1e-15);
        assert_eq!(t[10], 0.95);
    }

    #[test]
    fn rates_out_of_bounds_are_rejected_with_the_path() {
        for bad in [0.0, -30.0, f64::NAN, f64::INFINITY, 1000.5] {
            let p = check_rate(bad, 0.0, 1.0, "rate_hz").unwrap_err();
            assert_eq!((p.status, p.errors[0].path.as_str()), (422, "rate_hz"), "{bad}");
        }
        let p = check_rate(1000.0, 0.0, 100.0, "rate_hz").unwrap_err();
        assert!(p.errors[0].reason.contains("at most 20000"), "{p:?}");
        assert!(check_rate(1000.0, 0.0, 1.0, "rate_hz").is_ok());
        // Under one frame interval (a BVH Frame Time of 1/5e-324 = inf): refused.
        for tiny in [5e-324, 1e-6, 0.5] {
            let p = check_rate(tiny, 0.0, 1.0, "rate_hz").unwrap_err();
            assert!(p.errors[0].reason.contains("less than one frame interval"), "{tiny}: {p:?}");
        }
    }
}
