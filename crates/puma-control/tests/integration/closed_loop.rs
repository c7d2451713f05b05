//! Closed-loop tracking on the simulated arm (`puma_sim::Plant`: rigid body, Karnopp stiction,
//! wrist backlash, current servos with back-EMF), every controller at 1 kHz through the
//! amplifiers' current limit, on the test motion of `common::test_motion` (six joints moving
//! 25-35 deg in 1.5 s from near READY, then a 2.5 s hold). The controllers use the nominal
//! `Model::puma560()`; the plant is the nominal arm or one with every mass and inertia 10 %
//! larger.
//!
//! The measurement is the plant's true state on the motor side (what a perfect encoder on each
//! motor reads: the PUMA's encoders are on the motors); the errors are those of the links. Why
//! not the link state: the wrist links sit behind 0.1 deg of backlash and a 500 N m/rad gear
//! mesh, and feeding the link velocity back through that compliance makes joint 4 (0.0016
//! kg m^2 of link on the mesh: an 89 Hz mode with 1 % damping) limit-cycle at full current
//! with every controller here.
//!
//! Bounds are 1.6 x the values measured when the test was written (per joint, RMS and max
//! over the motion, max over the steady window 1-2.5 s after it), plus 0.02 mrad for the
//! smallest numbers; the table below is what was measured.

#![allow(clippy::needless_range_loop)]

use crate::common;
use common::{mrad, run, run_motion, test_motion, Measure, Stats, T_END, T_STEADY};
use puma_control::{AnyController, ControllerKind};
use puma_model::JointVector;

type Row = (&'static str, f64, [f64; 6], [f64; 6], [f64; 6]);

/// Measured (mrad): controller, inertia scale of the plant, RMS during the motion, max during
/// the motion, max in the steady window, per joint.
#[rustfmt::skip]
const MEASURED: [Row; 18] = [
    ("pd", 1.0, [36.226, 17.626, 13.753, 23.120, 24.457, 10.099], [56.450, 28.858, 24.714, 31.959, 32.632, 16.421], [29.285, 26.827, 9.598, 16.892, 21.106, 3.580]),
    ("pd", 1.1, [36.318, 19.763, 14.257, 23.032, 24.472, 10.098], [57.708, 32.843, 25.117, 31.908, 32.629, 16.419], [28.465, 30.194, 11.969, 16.875, 21.180, 4.274]),
    ("pd-gravity", 1.0, [36.275, 12.108, 18.237, 23.105, 24.324, 10.042], [56.988, 24.235, 27.635, 31.977, 32.619, 16.406], [29.541, 2.429, 10.845, 17.001, 20.639, 4.377]),
    ("pd-gravity", 1.1, [36.370, 11.769, 17.568, 23.135, 24.336, 10.175], [58.266, 24.503, 28.118, 31.918, 32.624, 16.430], [28.829, 0.630, 8.609, 16.983, 20.704, 4.376]),
    ("ct", 1.0, [22.678, 5.286, 18.849, 12.314, 11.337, 4.842], [31.581, 7.273, 23.718, 15.101, 14.150, 6.621], [16.464, 3.331, 13.934, 10.139, 10.574, 3.299]),
    ("ct", 1.1, [22.773, 4.614, 17.891, 12.268, 11.351, 4.747], [32.309, 7.369, 24.182, 14.922, 14.172, 6.615], [16.261, 1.661, 11.542, 10.132, 10.594, 4.764]),
    ("ct-full", 1.0, [0.456, 0.058, 0.224, 0.780, 0.829, 0.680], [1.909, 0.276, 0.933, 1.796, 1.181, 1.375], [0.270, 0.131, 0.239, 0.623, 1.177, 1.046]),
    ("ct-full", 1.1, [0.596, 1.022, 0.865, 0.805, 0.830, 0.681], [2.082, 1.581, 1.336, 1.799, 1.175, 1.362], [0.312, 1.384, 1.016, 0.627, 1.170, 0.700]),
    ("ct-observer", 1.0, [0.121, 0.027, 0.083, 0.711, 0.870, 0.728], [0.538, 0.126, 0.358, 1.294, 1.138, 1.031], [0.240, 0.101, 0.217, 0.657, 1.137, 1.015]),
    ("ct-observer", 1.1, [0.123, 0.042, 0.091, 0.700, 0.872, 0.650], [0.564, 0.116, 0.382, 1.295, 1.142, 1.046], [0.262, 0.116, 0.234, 0.657, 1.140, 0.463]),
    ("ct-integral", 1.0, [0.506, 0.083, 0.255, 0.773, 0.865, 0.665], [1.813, 0.275, 0.914, 1.778, 1.358, 1.371], [0.207, 0.078, 0.178, 0.676, 1.122, 0.986]),
    ("ct-integral", 1.1, [0.529, 0.274, 0.399, 0.763, 0.868, 0.707], [1.960, 0.410, 1.054, 1.783, 1.359, 1.362], [0.220, 0.043, 0.185, 0.682, 1.127, 0.760]),
    // The Cartesian controllers in free space (no contact, no force target): the impedance and
    // the hybrid law's stiff PD act through J^T without the arm's inertia, so they lag the
    // fast test motion; the operational-space law has the full model and tracks like ct-full.
    ("impedance", 1.0, [24.162, 29.268, 59.968, 13.392, 31.097, 14.424], [59.342, 54.388, 106.547, 29.079, 52.686, 28.470], [1.854, 12.469, 19.088, 10.764, 4.679, 11.047]),
    ("impedance", 1.1, [25.514, 25.922, 52.815, 14.155, 27.424, 15.645], [62.358, 47.144, 93.248, 30.109, 46.205, 30.641], [1.322, 25.627, 41.860, 15.527, 13.753, 16.911]),
    ("hybrid", 1.0, [6.678, 22.673, 45.061, 8.948, 22.506, 8.756], [20.143, 45.179, 89.467, 16.411, 44.287, 16.921], [0.168, 2.297, 4.218, 1.696, 2.055, 3.072]),
    ("hybrid", 1.1, [7.104, 21.113, 41.875, 9.020, 20.882, 8.748], [21.265, 40.294, 80.067, 17.633, 39.760, 16.568], [0.381, 6.347, 11.620, 0.377, 5.276, 0.897]),
    ("hybrid-osc", 1.0, [0.068, 0.351, 0.696, 0.841, 0.830, 0.766], [0.403, 1.667, 3.298, 1.133, 1.107, 0.903], [0.220, 0.083, 0.197, 0.691, 1.107, 0.930]),
    ("hybrid-osc", 1.1, [0.081, 0.410, 0.739, 0.813, 0.770, 0.790], [0.417, 1.804, 3.449, 1.142, 0.975, 0.964], [0.230, 0.095, 0.051, 0.618, 0.974, 0.838]),
];

const FACTOR: f64 = 1.6;
const FLOOR_MRAD: f64 = 0.02;

/// Half the wrist gear backlash (mrad): a wrist link may rest anywhere within it whatever the
/// controller does, so its errors are bounded by at least that much.
fn backlash_floor_mrad(joint: usize) -> f64 {
    0.5 * puma_sim::PlantConfig::reference().backlash_deg[joint].to_radians() * 1e3
}

fn check(label: &str, what: &str, got: &JointVector, measured_mrad: &[f64; 6]) {
    for i in 0..6 {
        let bound =
            (FACTOR * measured_mrad[i] + FLOOR_MRAD).max(backlash_floor_mrad(i) + 0.3) * 1e-3;
        assert!(
            got[i] <= bound,
            "{label}: {what} of joint {} is {:.3} mrad, bound {:.3} mrad (measured {:.3})",
            i + 1,
            got[i] * 1e3,
            bound * 1e3,
            measured_mrad[i]
        );
    }
}

fn run_all() -> Vec<(ControllerKind, f64, Stats)> {
    let mut out = Vec::new();
    for kind in ControllerKind::ALL {
        for scale in [1.0, 1.1] {
            let mut c = AnyController::from_kind(kind);
            let s = run(&mut c, scale);
            eprintln!(
                "{:12} x{scale:.1}: RMS {} | max {} | steady {} mrad; arm RMS {:.3}, arm steady {:.3}, peak torque {:.1} {:.1} {:.1} N m",
                kind.name(),
                mrad(&s.rms),
                mrad(&s.max),
                mrad(&s.steady),
                s.rms_arm * 1e3,
                s.steady_arm * 1e3,
                s.peak_torque[0],
                s.peak_torque[1],
                s.peak_torque[2],
            );
            out.push((kind, scale, s));
        }
    }
    out
}

fn find(results: &[(ControllerKind, f64, Stats)], name: &str, scale: f64) -> Stats {
    results
        .iter()
        .find(|(k, s, _)| k.name() == name && *s == scale)
        .map(|r| r.2)
        .unwrap()
}

#[test]
fn tracking_errors_ordering_and_degradation() {
    let results = run_all();

    // Per-joint bounds, every controller, both plants.
    for (name, scale, rms, max, steady) in MEASURED.iter() {
        let s = find(&results, name, *scale);
        let label = format!("{name} x{scale}");
        check(&label, "RMS error during the motion", &s.rms, rms);
        check(&label, "max error during the motion", &s.max, max);
        check(&label, "steady-state error", &s.steady, steady);
    }
    assert_eq!(MEASURED.len(), 2 * ControllerKind::ALL.len());

    for scale in [1.0, 1.1] {
        let pd = find(&results, "pd", scale);
        let pdg = find(&results, "pd-gravity", scale);
        let ct = find(&results, "ct", scale);
        let full = find(&results, "ct-full", scale);
        let obs = find(&results, "ct-observer", scale);
        let int = find(&results, "ct-integral", scale);
        // Dynamic RMS (norm of all six errors): full CT < paper CT < PD, each by a margin.
        assert!(full.rms_norm < 0.2 * ct.rms_norm, "x{scale}");
        assert!(ct.rms_norm < 0.8 * pd.rms_norm, "x{scale}");
        // Gravity compensation removes the PD's sag on joint 2.
        assert!(pdg.steady[1] < 0.2 * pd.steady[1], "x{scale}");
        // The observer: at least 2.5 x better than full CT on the arm joints' dynamic error, and
        // no worse in steady state (joints 1-3; the wrist's link error is the backlash for all
        // model-based controllers).
        assert!(obs.rms_arm < full.rms_arm / 2.5, "x{scale}");
        assert!(obs.steady_arm <= full.steady_arm, "x{scale}");
        // The integral variant: same dynamic error as full CT, better steady state.
        assert!(int.steady_arm <= full.steady_arm, "x{scale}");
    }

    // Degradation on the 10 % heavier arm (arm joints): the paper's CT hardly notices (its
    // error is dominated by the friction it does not compensate), full CT loses its gravity
    // cancellation (steady 1.4 mrad on joint 2), the observer does not care.
    let ratio = |name: &str, f: fn(&Stats) -> f64| {
        f(&find(&results, name, 1.1)) / f(&find(&results, name, 1.0))
    };
    let rms = |s: &Stats| s.rms_arm;
    let steady = |s: &Stats| s.steady_arm;
    assert!(ratio("ct", rms) < 1.1);
    assert!(ratio("ct-full", rms) < 4.0);
    assert!(ratio("ct-full", steady) < 6.0);
    assert!(ratio("ct-observer", rms) < 1.2);
    assert!(ratio("ct-observer", steady) < 1.3);
    assert!(ratio("ct-integral", rms) < 1.5);
    assert!(ratio("ct-integral", steady) < 1.3);
    let full_heavy = find(&results, "ct-full", 1.1);
    let obs_heavy = find(&results, "ct-observer", 1.1);
    assert!(obs_heavy.steady_arm < 0.3 * full_heavy.steady_arm);
    assert!(obs_heavy.rms_arm < 0.15 * full_heavy.rms_arm);
}

/// The same with the encoders as the servo loop sees them (whole counts, velocity differenced
/// and low-passed at 100 Hz): the ordering holds and the model-based controllers lose little.
/// The price of the observer is torque noise: its tick-to-tick torque change on joint 1 is
/// 3.1 N m RMS against 0.9 N m for full computed torque (measured).
#[test]
fn ordering_holds_with_quantised_encoders() {
    let motion = test_motion();
    let get = |name: &str| {
        let mut c = AnyController::by_name(name).unwrap();
        run_motion(&mut c, 1.0, Measure::Encoder, &motion, T_END, T_STEADY)
    };
    let pd = get("pd");
    let ct = get("ct");
    let full = get("ct-full");
    let obs = get("ct-observer");
    for (name, s) in [
        ("pd", &pd),
        ("ct", &ct),
        ("ct-full", &full),
        ("ct-observer", &obs),
    ] {
        eprintln!(
            "{name:12} encoders: arm RMS {:.3} mrad, arm steady {:.3} mrad, joint-1 torque roughness {:.2} N m",
            s.rms_arm * 1e3,
            s.steady_arm * 1e3,
            s.torque_roughness[0]
        );
    }
    assert!(full.rms_norm < 0.2 * ct.rms_norm);
    assert!(ct.rms_norm < 0.8 * pd.rms_norm);
    // Measured: full CT 0.523 / 0.518 mrad, observer 0.251 / 0.442 mrad (arm RMS / steady).
    assert!(full.rms_arm < FACTOR * 0.523e-3 && full.steady_arm < FACTOR * 0.518e-3);
    assert!(obs.rms_arm < FACTOR * 0.251e-3 && obs.steady_arm < FACTOR * 0.442e-3);
    assert!(obs.rms_arm < full.rms_arm / 1.5);
    assert!(obs.steady_arm <= full.steady_arm);
    // Torque noise (measured 0.88 and 3.07 N m).
    assert!(full.torque_roughness[0] < FACTOR * 0.88);
    assert!(obs.torque_roughness[0] < FACTOR * 3.07);
}
