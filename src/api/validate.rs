//! A plan request into a scene, in one place (docs/contract.md §2): the
//! convention's own checks, the skeleton, the options, the keyframes with
//! their poses and roots, the baked-frame limit, the obstacles, and the
//! warnings validation raises (clamped angles, a suspicious unit). Every
//! broken rule is reported with its JSON path; what JSON alone can check
//! (shapes, NaN, sizes) was checked by [`super::request`] when parsing.

use super::*;
use crate::api::request::sections::Broken;
use crate::core::error::{FieldError, MAX_REPORTED_ERRORS};
use crate::core::skeleton::{JointId, LIMIT_SLACK_DEG};

/// Default `options.clamp_to_limits`: off, so an angle beyond a limit is a
/// mistake the client hears about (422) unless it asks for clamping.
pub const DEFAULT_CLAMP_TO_LIMITS: bool = false;

/// Default `options.include_positions`: off, as the positions of every
/// joint at every frame are most of a large answer.
pub const DEFAULT_INCLUDE_POSITIONS: bool = false;

/// Obstacles all smaller than this across (metres, the diagonal of the
/// bounding box) under a centimetre convention suggest a scene in metres:
/// a forearm is 8 cm thick, so a scene of nothing but things smaller than
/// 5 cm is unlikely, while metres read as centimetres shrink anything
/// under 5 m (a wall, a table, a pole) below it.
const IMPLAUSIBLY_SMALL_M: f64 = 0.05;

/// A validated plan request: the scene, and the warnings its validation raised.
pub(super) struct Prepared {
    pub(super) scene: Scene,
    pub(super) warnings: Vec<WarningOut>,
    /// `options.include_positions`: an option of the answer's form, not the
    /// planner's.
    pub(super) include_positions: bool,
}

impl Engine {
    /// A plan request validated and converted to the core's terms, with the
    /// warnings validation raised (clamped angles, a suspicious unit).
    pub(super) fn prepare(&self, req: PlanRequest, started: Instant) -> Result<Prepared, Problem> {
        self.prepare_read(req, started, Broken::default())
    }

    /// [`Engine::prepare`] of a request some of whose fields did not read
    /// (`broken`, each at its default): every check that does not depend on
    /// them. Each of the skeleton, the options, the keyframes and the
    /// obstacles is checked whatever the others hold, and one answer lists
    /// the mistakes of all.
    pub(super) fn prepare_read(
        &self,
        mut req: PlanRequest,
        started: Instant,
        broken: Broken,
    ) -> Result<Prepared, Problem> {
        let convention = req.convention.unwrap_or_default();
        let mut e = Errors::default();
        req.check_world(convention, &self.limits, &mut e);
        // Numbers that do not convert cannot be checked further.
        e.finish()?;
        req.convert_to_gltf(convention);
        let mut failed: Vec<Problem> = Vec::new();
        let sk = keep(&mut failed, self.skeleton(req.skeleton));
        let spec = req.options.unwrap_or_default();
        // Options that did not read may have asked to clamp: angles are
        // then not held to the limits.
        let clamp = broken.options || spec.clamp_to_limits.unwrap_or(DEFAULT_CLAMP_TO_LIMITS);
        let include_positions = spec.include_positions.unwrap_or(DEFAULT_INCLUDE_POSITIONS);
        let options = keep(&mut failed, self.options(spec, convention, started));
        let mut warnings = Vec::new();
        let keyframes = match &sk {
            Some(sk) if !broken.keyframes && !broken.skeleton => {
                keep(&mut failed, self.keyframes(sk, &req.keyframes, clamp, &mut warnings))
            }
            _ => None,
        };
        if let (Some(o), Some((k, _))) = (&options, &keyframes) {
            keep(&mut failed, self.check_output_frames(o, k));
        }
        let obstacles = keep(&mut failed, Obstacle::from_specs(&req.obstacles, &self.limits).map_err(Problem::from));
        if !failed.is_empty() {
            return Err(merged(failed));
        }
        let (Some(sk), Some(options), Some((keyframes, placement)), Some(obstacles)) =
            (sk, options, keyframes, obstacles)
        else {
            // Only where a field did not read: its mistakes are the caller's.
            return Err(Problem::invalid(Vec::new()));
        };
        warnings.extend(units_suspect(&sk, &placement, &obstacles, convention));
        let scene = Scene { skeleton: sk, keyframes, obstacles, placement, options };
        Ok(Prepared { scene, warnings, include_positions })
    }

    /// The baked frames an `output_rate_hz` asks for must fit the limit.
    fn check_output_frames(&self, o: &Options, keyframes: &[Keyframe]) -> Result<(), Problem> {
        let Some(rate) = o.output_rate_hz else { return Ok(()) };
        let span = keyframes[keyframes.len() - 1].time - keyframes[0].time;
        if let Some(why) = crate::core::plan::rate_refusal(span, rate) {
            return Err(Problem::field("options.output_rate_hz", why));
        }
        let n = crate::core::plan::grid_len(span, rate);
        if n > self.limits.max_output_frames {
            return Err(Problem::field(
                "options.output_rate_hz",
                format!(
                    "{rate} Hz over {span} s is {n} frames; the limit is {} (--max-output-frames): lower the rate \
                     or split the clip",
                    self.limits.max_output_frames
                ),
            ));
        }
        Ok(())
    }

    pub(super) fn skeleton(&self, r: Option<SkeletonRef>) -> Result<Arc<Skeleton>, Problem> {
        match r {
            None => Ok(self.builtins[DEFAULT_SKELETON].clone()),
            Some(SkeletonRef::Name(n)) => self.builtins.get(n.as_str()).cloned().ok_or_else(|| {
                Problem::field(
                    "skeleton",
                    format!(
                        "unknown skeleton '{n}'; built-in: {} (or send a skeleton object){}",
                        skeleton::BUILTIN_NAMES.join(", "),
                        did_you_mean(&n, skeleton::BUILTIN_NAMES.iter().copied())
                    ),
                )
            }),
            Some(SkeletonRef::Inline(spec)) => {
                let sk = Skeleton::from_spec(*spec, &self.limits).map_err(|e| prefixed(e, "skeleton"))?;
                if sk.arms.is_empty() {
                    return Err(Problem::field("skeleton.arms", "a skeleton needs at least one arm to plan for"));
                }
                Ok(Arc::new(sk))
            }
        }
    }

    /// The options of a request: each one given is checked against its
    /// bounds, each one left out is [`Options::default`]'s. Lengths are
    /// read, and their messages worded, in the convention's unit.
    pub(super) fn options(&self, o: OptionsSpec, convention: Convention, started: Instant) -> Result<Options, Problem> {
        use scene::{MAX_CLEARANCE_M, MAX_DIVERGENCE_LIMIT_DEG, MAX_OUTPUT_RATE_HZ, MAX_PROXIMITY_M, MIN_FRAMES};
        let (unit, per_m) = (convention.unit(), convention.units_per_metre());
        let l = &self.limits;
        let d = Options::default();
        let mut e = Errors::default();
        let frames = o.frames.unwrap_or(d.frames);
        if !(MIN_FRAMES..=l.max_frames).contains(&frames) {
            e.push("options.frames", format!("must be {MIN_FRAMES} to {}, got {frames}", l.max_frames));
        }
        // Checked in client units (messages in its terms), used in metres.
        let clearance = o.clearance.unwrap_or(convention.length_out(d.clearance));
        let max_clearance = MAX_CLEARANCE_M * per_m;
        if !(clearance.is_finite() && (0.0..=max_clearance).contains(&clearance)) {
            e.push("options.clearance", format!("must be 0 to {max_clearance} {unit}, got {clearance}"));
        }
        let proximity = o.proximity.unwrap_or(convention.length_out(d.proximity));
        let max_proximity = MAX_PROXIMITY_M * per_m;
        if !(proximity.is_finite() && proximity > clearance && proximity <= max_proximity) {
            e.push(
                "options.proximity",
                format!("must exceed clearance ({clearance}) and be at most {max_proximity} {unit}, got {proximity}"),
            );
        }
        // An option left out is the default in metres exactly.
        let clearance = o.clearance.map_or(d.clearance, |c| convention.length_in(c));
        let proximity = o.proximity.map_or(d.proximity, |p| convention.length_in(p));
        if let Some(r) = o.output_rate_hz {
            if !(r.is_finite() && r > 0.0 && r <= MAX_OUTPUT_RATE_HZ) {
                e.push(
                    "options.output_rate_hz",
                    format!("must be above 0 and at most {MAX_OUTPUT_RATE_HZ} frames per second, got {r}"),
                );
            }
        }
        let divergence_limit_deg = o.divergence_limit_deg.or(d.divergence_limit_deg);
        if let Some(t) = divergence_limit_deg {
            if !(t.is_finite() && (0.0..=MAX_DIVERGENCE_LIMIT_DEG).contains(&t)) {
                e.push(
                    "options.divergence_limit_deg",
                    format!("must be 0 to {MAX_DIVERGENCE_LIMIT_DEG} degrees, got {t}"),
                );
            }
        }
        let max_ins = o.max_keyframes_inserted.unwrap_or(d.max_keyframes_inserted);
        if max_ins > l.max_inserted {
            e.push("options.max_keyframes_inserted", format!("must be at most {}, got {max_ins}", l.max_inserted));
        }
        let caution = o.caution.unwrap_or(d.caution);
        if !(caution.is_finite() && (0.0..=1.0).contains(&caution)) {
            e.push("options.caution", format!("must be 0 to 1, got {caution}"));
        }
        if o.deadline_ms == Some(0) {
            e.push("options.deadline_ms", "must be at least 1 millisecond");
        }
        e.finish()?;
        let cutoff = self.cutoff.get();
        if cutoff.is_some_and(|c| Instant::now() >= c) {
            return Err(Problem::new(
                503,
                "shutting-down",
                "Shutting down",
                "the service is shutting down and this plan could not start within the shutdown grace period; \
                 send it to another instance",
            ));
        }
        let asked = o.deadline_ms.map(Duration::from_millis);
        let budget = match (asked, self.max_deadline) {
            (Some(a), Some(m)) => Some(a.min(m)),
            (a, m) => a.or(m),
        };
        let deadline = budget.and_then(|b| started.checked_add(b)).or(d.deadline);
        let deadline = match (deadline, cutoff) {
            (Some(d), Some(c)) => Some(d.min(c)),
            (d, c) => d.or(c),
        };
        Ok(Options {
            frames,
            clearance,
            proximity,
            divergence_limit_deg,
            max_keyframes_inserted: max_ins,
            self_collision: o.self_collision.unwrap_or(d.self_collision),
            caution,
            deadline,
            include_frames: o.include_frames.unwrap_or(d.include_frames),
            include_candidates: o.include_candidates.unwrap_or(d.include_candidates),
            output_rate_hz: o.output_rate_hz.or(d.output_rate_hz),
        })
    }

    /// The keyframes of a request and the figure's placement (keyed at
    /// their roots, or the origin when none has one). With `clamp`, angles
    /// beyond a limit are clamped, each with a warning in `warnings`.
    fn keyframes(
        &self,
        sk: &Skeleton,
        specs: &[KeyframeSpec],
        clamp: bool,
        warnings: &mut Vec<WarningOut>,
    ) -> Result<(Vec<Keyframe>, Placement), Problem> {
        if specs.len() < 2 {
            return Err(Problem::field("keyframes", format!("at least two keyframes are needed, got {}", specs.len())));
        }
        if specs.len() > self.limits.max_keyframes {
            return Err(Problem::field(
                "keyframes",
                format!("{} keyframes; the limit is {}", specs.len(), self.limits.max_keyframes),
            ));
        }
        let mut e = Errors::default();
        let mut out = Vec::with_capacity(specs.len());
        for (i, k) in specs.iter().enumerate() {
            if !k.time.is_finite() || k.time.abs() > self.limits.max_abs_coordinate {
                e.push(
                    format!("keyframes[{i}].time"),
                    format!("must be a finite number of seconds within ±{}", self.limits.max_abs_coordinate),
                );
            } else if i > 0 && specs[i - 1].time.is_finite() && k.time <= specs[i - 1].time {
                e.push(
                    format!("keyframes[{i}].time"),
                    format!("times must strictly increase: {} follows {}", k.time, specs[i - 1].time),
                );
            }
            let clamped = clamp.then_some((i, &mut *warnings));
            let (pose, given) = pose_vector(sk, &k.pose, &format!("keyframes[{i}].pose"), &mut e, clamped);
            out.push(Keyframe { time: k.time, pose, given });
        }
        let placement = self.placement(specs, &mut e);
        e.finish_with((out, placement)).map_err(Problem::from)
    }

    /// The figure's placement from the keyframes' roots (already in glTF
    /// axes and metres): every keyframe has one, or none has.
    fn placement(&self, specs: &[KeyframeSpec], e: &mut Errors) -> Placement {
        let Some(first) = specs.iter().position(|k| k.root.is_some()) else { return Placement::origin() };
        let max = self.limits.max_abs_coordinate;
        let mut keys = Vec::with_capacity(specs.len());
        for (i, k) in specs.iter().enumerate() {
            let Some(r) = &k.root else {
                e.push(
                    format!("keyframes[{i}].root"),
                    format!("every keyframe needs a root once one has one (keyframes[{first}] has)"),
                );
                continue;
            };
            for (c, x) in r.position.iter().enumerate() {
                if !x.is_finite() || x.abs() > max {
                    e.push(
                        format!("keyframes[{i}].root.position[{c}]"),
                        format!("must be a finite number of metres within ±{max}, got {x}"),
                    );
                }
            }
            let rotation = match r.rotation {
                None => UnitQuaternion::identity(),
                Some(q) => unit_quaternion(q).unwrap_or_else(|m| {
                    e.push(format!("keyframes[{i}].root.rotation"), m);
                    UnitQuaternion::identity()
                }),
            };
            keys.push(Isometry3::from_parts(Translation3::from(Vector3::from(r.position)), rotation));
        }
        if keys.len() != specs.len() {
            return Placement::origin();
        }
        Placement::keyed(specs.iter().map(|k| k.time).collect(), keys)
    }
}

/// The guard against a scene in the wrong unit (docs/contract.md §2.7): a
/// `units_suspect` warning when no obstacle lies within reach of the
/// figure's arms but one would if the request's lengths were read in the
/// other unit (centimetres under a metres convention, metres under
/// `unreal`), or, under `unreal`, when every obstacle is under 5 cm
/// across ([`IMPLAUSIBLY_SMALL_M`]). Silence is not proof of the right unit, only the
/// absence of these two signs.
fn units_suspect(sk: &Skeleton, placement: &Placement, obstacles: &[Obstacle], c: Convention) -> Option<WarningOut> {
    use crate::core::plan::WarningKind;
    if obstacles.is_empty() {
        return None;
    }
    let reach = Reach::of(sk);
    // What one of the request's length units would be, in metres, if the
    // other reading were right, relative to the convention's own.
    let (factor, other, convention_hint) = match c {
        Convention::Unreal => (100.0, "metres", "\"convention\": \"gltf\" or \"unity\""),
        _ => (0.01, "centimetres", "\"convention\": \"unreal\""),
    };
    let gaps: Vec<f64> = obstacles.iter().map(|o| reach.gap(placement, o.bounds(), 1.0)).collect();
    if gaps.iter().all(|&g| g > 0.0) {
        let reachable = obstacles.iter().position(|o| reach.gap(placement, o.bounds(), factor) == 0.0);
        if let Some(o) = reachable {
            let (near, gap) =
                gaps.iter().enumerate().fold((0, f64::INFINITY), |b, (i, &g)| if g < b.1 { (i, g) } else { b });
            return Some(WarningOut {
                kind: WarningKind::UnitsSuspect,
                message: format!(
                    "no obstacle is within reach of the figure's arms (the nearest, '{}', lies {:.3} {} beyond \
                     it), yet with every length read in {other} '{}' would be: is the scene in {other}? Send {} \
                     or set {convention_hint}",
                    obstacles[near].id,
                    c.length_out(gap),
                    c.unit(),
                    obstacles[o].id,
                    c.unit(),
                ),
                obstacle: Some(obstacles[o].id.clone()),
                factor: Some(factor),
                ..WarningOut::default()
            });
        }
    }
    let across = |o: &Obstacle| {
        let (lo, hi) = o.bounds();
        (hi - lo).norm()
    };
    if c == Convention::Unreal && obstacles.iter().all(|o| across(o) < IMPLAUSIBLY_SMALL_M) {
        return Some(WarningOut {
            kind: WarningKind::UnitsSuspect,
            message: format!(
                "every obstacle is under {} {} across: is the scene in metres? Send centimetres or set \
                 {convention_hint}",
                c.length_out(IMPLAUSIBLY_SMALL_M),
                c.unit()
            ),
            obstacle: Some(obstacles[0].id.clone()),
            factor: Some(factor),
            ..WarningOut::default()
        });
    }
    None
}

/// A pose object into a pose vector (degrees) and the joints it gave, in
/// skeleton order; every joint must exist (an unknown one is reported with
/// the closest names), have one angle per DOF, each finite and within its
/// DOF's limits — or, with `clamp` (the keyframe's index and where to warn),
/// clamped to them.
pub(super) fn pose_vector(
    sk: &Skeleton,
    pose: &BTreeMap<String, Vec<f64>>,
    path: &str,
    e: &mut Errors,
    mut clamp: Option<(usize, &mut Vec<WarningOut>)>,
) -> (Vec<f64>, Vec<JointId>) {
    let mut q = vec![0.0; sk.dof_count];
    let mut given = Vec::with_capacity(pose.len());
    for (name, angles) in pose {
        let p = format!("{path}.{name}");
        let Some(j) = sk.joint_index(name) else {
            let hint = sk.joint_names().suggestion(name);
            e.push(p, format!("unknown joint '{name}' in skeleton '{}'{hint}", sk.name));
            continue;
        };
        let joint = &sk.joints[j];
        if angles.len() != joint.dofs.len() {
            let names: Vec<&str> = joint.dofs.iter().map(|d| d.name.as_str()).collect();
            e.push(
                p,
                format!(
                    "joint '{name}' has {} DOFs ({}), so it needs {} angles; got {}",
                    joint.dofs.len(),
                    names.join(", "),
                    joint.dofs.len(),
                    angles.len()
                ),
            );
            continue;
        }
        given.push(j);
        for (k, (&a, dof)) in angles.iter().zip(&joint.dofs).enumerate() {
            let mut a = a;
            if !a.is_finite() {
                e.push(format!("{p}[{k}]"), "must be a finite number of degrees");
            } else if a < dof.min_deg - LIMIT_SLACK_DEG || a > dof.max_deg + LIMIT_SLACK_DEG {
                match clamp.as_mut() {
                    Some((keyframe, warnings)) => {
                        let limit = a.clamp(dof.min_deg, dof.max_deg);
                        let side = if a < dof.min_deg { "lower" } else { "upper" };
                        warnings.push(WarningOut {
                            kind: crate::core::plan::WarningKind::ClampedToLimits,
                            message: format!(
                                "{p}[{k}]: {a}° is outside the limits [{}, {}] of {name}.{}; clamped to the {side} \
                                 limit {limit}°",
                                dof.min_deg, dof.max_deg, dof.name
                            ),
                            keyframe: Some(*keyframe),
                            joint: Some(name.clone()),
                            dof: Some(dof.name.clone()),
                            angle: Some(a),
                            limit: Some(limit),
                            ..WarningOut::default()
                        });
                        a = limit;
                    }
                    None => e.push(
                        format!("{p}[{k}]"),
                        format!(
                            "{a}° is outside the limits [{}, {}] of {name}.{} (or set options.clamp_to_limits)",
                            dof.min_deg, dof.max_deg, dof.name
                        ),
                    ),
                }
            }
            q[joint.dof(k)] = a;
        }
    }
    given.sort_unstable();
    (q, given)
}

/// `r`'s value, or `None` with its problem added to `failed`.
fn keep<T>(failed: &mut Vec<Problem>, r: Result<T, Problem>) -> Option<T> {
    r.map_err(|p| failed.push(p)).ok()
}

/// One answer for the problems of several checks: the first that is not a
/// 422 as it is (a 503 while shutting down), else every field error of
/// all, in order, at most [`MAX_REPORTED_ERRORS`].
pub(super) fn merged(problems: Vec<Problem>) -> Problem {
    if let Some(p) = problems.iter().find(|p| p.status != 422) {
        return p.clone();
    }
    let mut errors: Vec<FieldError> = Vec::new();
    for e in problems.into_iter().flat_map(|p| p.errors) {
        if errors.len() < MAX_REPORTED_ERRORS && !errors.iter().any(|x| x.path == e.path) {
            errors.push(e);
        }
    }
    Problem::invalid(errors)
}
