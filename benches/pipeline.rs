//! Criterion benchmarks of the planning core (no HTTP): `plan` on every
//! example scene, the mobility computation alone, and one collision sweep.
//! Results and the machine they were measured on: BENCHMARKS.md.

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use std::time::Instant;
use viapoint::api::{Engine, PlanRequest};
use viapoint::core::collision::{capsules_into, pair_distance, pairs};
use viapoint::core::kinematics::forward;
use viapoint::core::mobility::{mobility, TaskPoint};
use viapoint::core::plan::plan;
use viapoint::core::skeleton::{builtin, FLEXION};

const SCENES: &[(&str, &str)] = &[
    ("cy_right", include_str!("../examples/cy_right.json")),
    ("cx_right", include_str!("../examples/cx_right.json")),
    ("cz_right", include_str!("../examples/cz_right.json")),
    ("cz_left", include_str!("../examples/cz_left.json")),
    ("two_obstacles", include_str!("../examples/two_obstacles.json")),
    ("unsolvable", include_str!("../examples/unsolvable.json")),
];

fn bench_plan(c: &mut Criterion) {
    let engine = Engine::default();
    let mut g = c.benchmark_group("plan");
    for (name, json) in SCENES {
        let req: PlanRequest = serde_json::from_str(json).expect("example parses");
        let scene = engine.scene(req, Instant::now()).expect("example is valid");
        g.bench_function(*name, |b| b.iter(|| plan(black_box(&scene))));
    }
    g.finish();
    // The whole request path the service runs: parse, validate, plan, serialise.
    c.bench_function("request/cy_right", |b| {
        let body = SCENES[0].1.as_bytes();
        b.iter(|| serde_json::to_vec(&engine.plan_bytes(black_box(body)).expect("valid")).expect("serialises"))
    });
}

fn bench_mobility(c: &mut Criterion) {
    let sk = builtin("adult-50th").expect("built-in");
    let mut q = vec![0.0; sk.dof_count];
    let arm = &sk.arms[0];
    q[arm.dofs[0]] = 40.0;
    q[arm.dofs[1]] = 20.0;
    q[arm.dofs[FLEXION]] = 70.0;
    let frames = forward(&sk, &q);
    c.bench_function("mobility/hand", |b| b.iter(|| mobility(&sk, arm, black_box(&frames), TaskPoint::Hand)));
    c.bench_function("kinematics/forward", |b| b.iter(|| forward(&sk, black_box(&q))));
}

fn bench_sweep(c: &mut Criterion) {
    // One collision sweep: every checked pair of the Cy scene at one pose.
    let engine = Engine::default();
    let req: PlanRequest = serde_json::from_str(SCENES[0].1).expect("example parses");
    let scene = engine.scene(req, Instant::now()).expect("valid");
    let sk = &*scene.skeleton;
    let all = pairs(sk, scene.obstacles.len(), true);
    let frames = forward(sk, &scene.keyframes[0].pose);
    let mut caps = Vec::new();
    capsules_into(sk, &frames, &mut caps);
    c.bench_function("collision/sweep_exact", |b| {
        b.iter(|| {
            all.iter().map(|p| pair_distance(p, black_box(&caps), &scene.obstacles)).fold(f64::INFINITY, f64::min)
        })
    });
}

criterion_group!(benches, bench_plan, bench_mobility, bench_sweep);
criterion_main!(benches);
