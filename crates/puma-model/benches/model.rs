//! Criterion benchmarks of the model routines the servo loop calls every tick.
#![allow(clippy::needless_range_loop)]

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use puma_model::{JointVector, Model};
use rand::{Rng, SeedableRng};

fn random_states(model: &Model, n: usize) -> Vec<(JointVector, JointVector, JointVector)> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    (0..n)
        .map(|_| {
            let q = JointVector::from_fn(|i, _| {
                rng.gen_range(model.lower_limits()[i]..model.upper_limits()[i])
            });
            let qd = JointVector::from_fn(|_, _| rng.gen_range(-2.0..2.0));
            let qdd = JointVector::from_fn(|_, _| rng.gen_range(-5.0..5.0));
            (q, qd, qdd)
        })
        .collect()
}

fn bench_model(c: &mut Criterion) {
    let model = Model::puma560();
    let states = random_states(&model, 256);
    let poses: Vec<_> = states.iter().map(|(q, _, _)| model.fk(q)).collect();
    let mut k = 0usize;
    let mut next = || {
        k = (k + 1) % states.len();
        k
    };
    c.bench_function("fk", |b| b.iter(|| model.fk(black_box(&states[next()].0))));
    c.bench_function("jacobian", |b| {
        b.iter(|| model.jacobian(black_box(&states[next()].0)))
    });
    c.bench_function("ik_all8", |b| {
        b.iter(|| model.ik(black_box(&poses[next()])))
    });
    c.bench_function("rnea", |b| {
        b.iter(|| {
            let (q, qd, qdd) = &states[next()];
            model.rnea(black_box(q), black_box(qd), black_box(qdd))
        })
    });
    c.bench_function("inertia", |b| {
        b.iter(|| model.inertia(black_box(&states[next()].0)))
    });
    c.bench_function("gravity", |b| {
        b.iter(|| model.gravity(black_box(&states[next()].0)))
    });
    c.bench_function("coriolis", |b| {
        b.iter(|| {
            let (q, qd, _) = &states[next()];
            model.coriolis(black_box(q), black_box(qd))
        })
    });
    c.bench_function("fdyn", |b| {
        b.iter(|| {
            let (q, qd, tau) = &states[next()];
            model.forward_dynamics(black_box(q), black_box(qd), black_box(tau))
        })
    });
    c.bench_function("fdyn_aba", |b| {
        b.iter(|| {
            let (q, qd, tau) = &states[next()];
            model.forward_dynamics_aba(black_box(q), black_box(qd), black_box(tau))
        })
    });
}

criterion_group!(benches, bench_model);
criterion_main!(benches);
