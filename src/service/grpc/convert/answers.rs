//! The answers' side of the conversion: the JSON contract's answers into
//! their protobuf messages, field for field.

use super::*;
use crate::api::positions::PositionsOut;

fn vec3(a: [f64; 3]) -> proto::Vec3 {
    proto::Vec3 { x: a[0], y: a[1], z: a[2] }
}

fn interval(a: [f64; 2]) -> Option<proto::Interval> {
    Some(proto::Interval { start: a[0], end: a[1] })
}

fn quaternion(q: [f64; 4]) -> proto::Quaternion {
    proto::Quaternion { x: q[0], y: q[1], z: q[2], w: q[3] }
}

fn root_out(r: &RootOut) -> proto::Root {
    proto::Root { position: Some(vec3(r.position)), rotation: Some(quaternion(r.rotation)) }
}

fn rotations_out(r: Option<&RotationsOut>) -> BTreeMap<String, proto::Quaternion> {
    r.iter().flat_map(|r| r.0.iter()).map(|(j, q)| (j.clone(), quaternion(*q))).collect()
}

fn positions_out(p: Option<&PositionsOut>) -> Option<proto::WorldPositions> {
    p.map(|p| proto::WorldPositions {
        joints: p.joints.0.iter().map(|(j, v)| (j.clone(), vec3(*v))).collect(),
        arms: p
            .arms
            .0
            .iter()
            .map(|(a, pts)| (a.clone(), proto::ArmPoints { hand: Some(vec3(pts.hand)), elbow: Some(vec3(pts.elbow)) }))
            .collect(),
    })
}

fn warning(w: &WarningOut) -> proto::Warning {
    proto::Warning {
        kind: match w.kind {
            WarningKind::LimitOvershoot => proto::WarningKind::LimitOvershoot,
            WarningKind::ClampedToLimits => proto::WarningKind::ClampedToLimits,
            WarningKind::UnitsSuspect => proto::WarningKind::UnitsSuspect,
            WarningKind::PlaybackClearance => proto::WarningKind::PlaybackClearance,
        } as i32,
        message: w.message.clone(),
        joint: w.joint.clone().unwrap_or_default(),
        dof: w.dof.clone().unwrap_or_default(),
        interval: w.interval.and_then(interval),
        angle: w.angle,
        keyframe: w.keyframe.map(index),
        limit: w.limit,
        obstacle: w.obstacle.clone().unwrap_or_default(),
        factor: w.factor,
        limb: w.limb.clone().unwrap_or_default(),
        interpolation: match w.interpolation {
            None => proto::Interpolation::Unspecified,
            Some(Interpolation::Linear) => proto::Interpolation::Linear,
            Some(Interpolation::Slerp) => proto::Interpolation::Slerp,
        } as i32,
        distance: w.distance,
    }
}

fn pose_out(p: &PoseOut) -> BTreeMap<String, proto::Angles> {
    p.0.iter().map(|(j, a)| (j.clone(), proto::Angles { degrees: a.clone() })).collect()
}

fn ellipsoid(e: Ellipsoid) -> proto::Ellipsoid {
    match e {
        Ellipsoid::Axis => proto::Ellipsoid::Axis,
        Ellipsoid::Plane => proto::Ellipsoid::Plane,
        Ellipsoid::Sphere => proto::Ellipsoid::Sphere,
    }
}

fn index(i: usize) -> u32 {
    // Indices are bounded by the limits (candidates, corrections): far below u32::MAX.
    u32::try_from(i).unwrap_or(u32::MAX)
}

/// A plan's status.
pub fn plan_status(v: Verdict) -> i32 {
    let status = match v {
        Verdict::CollisionFree => proto::PlanStatus::CollisionFree,
        Verdict::Unresolved => proto::PlanStatus::Unresolved,
    };
    status as i32
}

/// A plan, field for field.
pub fn plan(p: &Plan) -> proto::Plan {
    proto::Plan {
        status: plan_status(p.status),
        keyframes: p
            .keyframes
            .iter()
            .map(|k| proto::PlanKeyframe {
                time: k.time,
                pose: pose_out(&k.pose),
                inserted: k.inserted,
                correction: k.correction.map(index),
                root: k.root.as_ref().map(root_out),
                rotations: rotations_out(k.rotations.as_ref()),
                positions: positions_out(k.positions.as_ref()),
            })
            .collect(),
        corrections: p.corrections.iter().map(correction).collect(),
        unresolved: p.unresolved.iter().map(unresolved).collect(),
        warnings: p.warnings.iter().map(warning).collect(),
        frames: p
            .frames
            .iter()
            .flatten()
            .map(|f| proto::Frame {
                time: f.time,
                pose: pose_out(&f.pose),
                rotations: rotations_out(f.rotations.as_ref()),
                root: f.root.as_ref().map(root_out),
                extra: f.extra,
                positions: positions_out(f.positions.as_ref()),
            })
            .collect(),
        stats: Some(proto::Stats {
            elapsed_ms: p.stats.elapsed_ms,
            candidates_evaluated: p.stats.candidates_evaluated,
            collision_queries: p.stats.collision_queries,
            iterations: p.stats.iterations,
        }),
    }
}

fn correction(c: &CorrectionOut) -> proto::Correction {
    proto::Correction {
        time: c.time,
        arm: c.arm.clone(),
        limb: c.limb.clone(),
        obstacle: c.obstacle.clone(),
        task: match c.task {
            TaskPoint::Hand => proto::Task::Hand,
            TaskPoint::Elbow => proto::Task::Elbow,
        } as i32,
        interval: interval(c.interval),
        selected: index(c.selected),
        divergence_deg: c.divergence_deg,
        candidates_evaluated: index(c.candidates_evaluated),
        candidates: c
            .candidates
            .iter()
            .map(|k| proto::Candidate {
                pose: pose_out(&k.pose),
                status: match k.status {
                    Status::Valid => proto::CandidateStatus::Valid,
                    Status::Collides => proto::CandidateStatus::Collides,
                    Status::JointLimit => proto::CandidateStatus::JointLimit,
                    Status::TooFar => proto::CandidateStatus::TooFar,
                    Status::PathCollides => proto::CandidateStatus::PathCollides,
                } as i32,
                reason: k.reason.clone(),
                divergence_deg: k.divergence_deg,
                ellipsoid: k.ellipsoid.map_or(proto::Ellipsoid::Unspecified, ellipsoid) as i32,
                eigenvalues: k.eigenvalues.map(|e| e.to_vec()).unwrap_or_default(),
                distance: k.distance,
            })
            .collect(),
    }
}

fn unresolved(u: &UnresolvedOut) -> proto::Unresolved {
    use proto::UnresolvedReason as R;
    proto::Unresolved {
        arm: u.arm.clone(),
        limb: u.limb.clone(),
        obstacle: u.obstacle.clone(),
        interval: interval(u.interval),
        reason: match u.reason {
            Reason::NoValidCandidate => R::NoValidCandidate,
            Reason::KeyframeCollides => R::KeyframeCollides,
            Reason::NotCorrectable => R::NotCorrectable,
            Reason::LimitReached => R::LimitReached,
            Reason::Deadline => R::Deadline,
        } as i32,
    }
}

/// A mobility answer, field for field.
pub fn mobility(m: &MobilityResponse) -> proto::MobilityResponse {
    let rows = |m: &[Vec<f64>]| m.iter().map(|r| proto::Row { values: r.clone() }).collect();
    proto::MobilityResponse {
        dofs: m.dofs.clone(),
        inertia: rows(&m.inertia),
        jacobian: rows(&m.jacobian),
        mobility: rows(&m.mobility),
        eigenvalues: m.eigenvalues.to_vec(),
        eigenvectors: m.eigenvectors.iter().map(|&v| vec3(v)).collect(),
        ellipsoid: ellipsoid(m.ellipsoid) as i32,
        preferred_axis: Some(vec3(m.preferred_axis)),
        plane_normal: m.plane_normal.map(vec3),
        positions: Some(proto::Positions {
            shoulder: Some(vec3(m.positions.shoulder)),
            elbow: Some(vec3(m.positions.elbow)),
            point: Some(vec3(m.positions.point)),
        }),
    }
}

/// A skeleton in the request format, field for field.
pub fn skeleton_spec(s: &SkeletonSpec) -> proto::Skeleton {
    proto::Skeleton {
        name: s.name.clone(),
        note: s.note.clone(),
        joints: s
            .joints
            .iter()
            .map(|j| proto::Joint {
                name: j.name.clone(),
                parent: j.parent.clone(),
                offset: Some(vec3(j.offset)),
                dofs: j
                    .dofs
                    .iter()
                    .map(|d| proto::Dof { name: d.name.clone(), axis: Some(vec3(d.axis)), min: d.min, max: d.max })
                    .collect(),
                note: j.note.clone(),
            })
            .collect(),
        limbs: s
            .limbs
            .iter()
            .map(|l| proto::Limb {
                name: l.name.clone(),
                joint: l.joint.clone(),
                start: Some(vec3(l.start)),
                end: Some(vec3(l.end)),
                radius: l.radius,
                mass: l.mass,
                com: l.com,
                inertia: Some(proto::Inertia {
                    inertia: Some(match &l.inertia {
                        InertiaSpec::Model(m) => proto::inertia::Inertia::Model(match m.as_str() {
                            "rod" => proto::InertiaModel::Rod,
                            "cylinder" => proto::InertiaModel::Cylinder,
                            "point" => proto::InertiaModel::Point,
                            _ => proto::InertiaModel::Unspecified,
                        } as i32),
                        InertiaSpec::Tensor(t) => proto::inertia::Inertia::Tensor(proto::InertiaTensor {
                            rows: t.iter().map(|&r| vec3(r)).collect(),
                        }),
                    }),
                }),
                note: l.note.clone(),
            })
            .collect(),
        arms: s
            .arms
            .iter()
            .map(|a| proto::Arm {
                name: a.name.clone(),
                shoulder: a.shoulder.clone(),
                elbow: a.elbow.clone(),
                wrist: a.wrist.clone(),
                upper: a.upper.clone(),
                lower: a.lower.clone(),
                hand: a.hand.clone(),
            })
            .collect(),
    }
}

/// A problem, field for field.
pub fn problem(p: &Problem) -> proto::Problem {
    proto::Problem {
        r#type: p.kind.clone(),
        title: p.title.clone(),
        status: u32::from(p.status),
        detail: p.detail.clone(),
        errors: p.errors.iter().map(|f| proto::FieldError { path: f.path.clone(), reason: f.reason.clone() }).collect(),
    }
}
