//! Criterion benchmarks of the simulated arm: one plant sub-step, and the seed paper's 11 s
//! Table 2 trajectory at 1 kHz control with 10 kHz plant sub-steps through the full I/O path.
#![allow(clippy::needless_range_loop)]

use criterion::{black_box, criterion_group, criterion_main, Criterion};
use puma_hw::{ArmIo, Conversion, CycleClock, RawOutputs, N_JOINTS};
use puma_model::{poses, JointVector, Model};
use puma_sim::{Drive, Plant, PlantConfig, SimOptions, SimulatedArm};

/// Table 2 knots in joint space (deg), the "ldn" branch of the reference sheet TABLE2.md.
const KNOTS: [(f64, [f64; 6]); 4] = [
    (0.0, [0.0, 90.0, -90.0, 0.0, 0.0, 0.0]),
    (4.0, [-51.56, 198.45, -183.41, 81.45, -45.27, 66.29]),
    (7.0, [59.47, 167.16, -138.82, -74.24, -64.14, -1.84]),
    (11.0, [15.41, 116.06, -136.44, -16.38, -70.38, 5.64]),
];

/// Cubic segments with zero velocity at each knot (a stand-in for the trajectory planner).
fn desired(t: f64) -> JointVector {
    let k = KNOTS
        .iter()
        .rposition(|(tk, _)| *tk <= t)
        .unwrap_or(0)
        .min(2);
    let (t0, a) = KNOTS[k];
    let (t1, b) = KNOTS[k + 1];
    let s = ((t - t0) / (t1 - t0)).clamp(0.0, 1.0);
    let h = 3.0 * s * s - 2.0 * s * s * s;
    JointVector::from_fn(|i, _| (a[i] + (b[i] - a[i]) * h).to_radians())
}

fn run_table2(model: &Model) -> f64 {
    let mut arm = SimulatedArm::new(SimOptions {
        initial_q: Some(poses::ready()),
        ..SimOptions::default()
    });
    let conv: Conversion = arm.conversion().clone();
    let (mut bank, offsets) = arm.ideal_calibration(1e-3);
    let kp = [700.0, 1100.0, 400.0, 40.0, 30.0, 40.0];
    let kd = [20.0, 20.0, 20.0, 5.0, 5.0, 5.0];
    let mut last_q = poses::ready();
    let period_ns = 1_000_000;
    let mut deadline = arm.now_ns();
    let mut worst: f64 = 0.0;
    for tick in 0..11_000 {
        let inputs = arm.read_inputs().unwrap();
        let ext = bank.update(&inputs.encoder_counts, 1.0).unwrap();
        let q = JointVector::from_fn(|i, _| conv.counts_to_rad(i, ext[i], offsets[i]));
        let qd = (q - last_q) / 1e-3;
        last_q = q;
        let qdes = desired(tick as f64 * 1e-3);
        let g = model.gravity(&q);
        let mut tau = [0.0; N_JOINTS];
        for i in 0..N_JOINTS {
            tau[i] = kp[i] * (qdes[i] - q[i]) - kd[i] * qd[i] + g[i];
        }
        worst = worst.max((qdes - q).amax());
        let dac = conv.torque_to_dac(&tau);
        arm.write_outputs(&RawOutputs {
            dac_codes: dac.codes,
            amplifiers_enabled: true,
            brakes_released: true,
            clear_index_latch: [false; N_JOINTS],
        })
        .unwrap();
        deadline += period_ns;
        arm.wait_until(deadline);
    }
    worst
}

fn bench(c: &mut Criterion) {
    let mut plant = Plant::new(
        Model::puma560(),
        &puma_hw::IoConfig::puma560(),
        PlantConfig::reference(),
        poses::nominal(),
    );
    let mut s = *plant.state();
    s.qd = JointVector::new(0.3, -0.2, 0.4, 0.5, -0.3, 0.2);
    s.rotor_qd = s.qd;
    plant.set_state(s);
    let drive = Drive {
        current_command_a: [1.0, -1.0, 0.5, 0.2, -0.2, 0.1],
        amplifier_on: [true; 6],
        brakes_applied: false,
        external_torque_nm: [0.0; 6],
        obstacle_nm: [0.0; 6],
    };
    c.bench_function("plant_substep", |b| {
        b.iter(|| {
            plant.step(black_box(&drive));
            if plant.state().time_s > 0.5 {
                plant.set_state(s);
            }
        })
    });
    let model = Model::puma560();
    let mut group = c.benchmark_group("table2");
    group.sample_size(10);
    group.bench_function("11s_1khz_control_10khz_plant", |b| {
        b.iter(|| black_box(run_table2(&model)))
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
