//! Closed-loop harness shared by the tests: the simulated plant (`puma_sim::Plant`, true state
//! as measurement) driven at 1 kHz through the amplifiers' current limit and current servos, on
//! a smooth joint-space motion.

#![allow(dead_code, clippy::needless_range_loop)]

use puma_control::{clamp_torque, ControlInput, Controller};
use puma_hw::IoConfig;
use puma_model::{ArmParams, JointVector, Model};
use puma_sim::{Drive, Plant, PlantConfig};

/// Control period (s): 1 kHz.
pub const DT: f64 = 1e-3;

/// Joint torque per motor ampere `G Km` (N m/A, signed) and the limit `|G| Km I_max` (N m).
pub fn actuators() -> ([f64; 6], JointVector) {
    let io = IoConfig::puma560();
    let per_amp: [f64; 6] =
        std::array::from_fn(|i| io.joint[i].gear_ratio * io.joint[i].torque_constant_nm_per_a);
    let limit = JointVector::from_fn(|i, _| (per_amp[i] * io.joint[i].current_limit_a).abs());
    (per_amp, limit)
}

/// The "true" arm: the reference parameters with every mass and inertia scaled by
/// `inertia_scale` (as `puma_sim::SimulatedArm` does), at rest at `q0`.
pub fn plant(inertia_scale: f64, q0: JointVector) -> Plant {
    let mut params = ArmParams::puma560();
    for j in params.joint.iter_mut() {
        j.mass_kg *= inertia_scale;
        let i = &mut j.inertia_kg_m2;
        for v in [
            &mut i.xx, &mut i.yy, &mut i.zz, &mut i.xy, &mut i.yz, &mut i.xz,
        ] {
            *v *= inertia_scale;
        }
    }
    let model = Model::from_params(params).unwrap();
    Plant::new(model, &IoConfig::puma560(), PlantConfig::reference(), q0)
}

/// The simulated arm with its actuators.
pub struct Rig {
    pub plant: Plant,
    pub per_amp: [f64; 6],
    pub limit: JointVector,
    /// External torque on the links (N m), e.g. something blocking the arm.
    pub external_nm: [f64; 6],
    /// Brakes applied (they hold joints 1-3 against anything the motors can do).
    pub brakes: bool,
    /// Which side the measurement is taken on.
    pub measure: Measure,
    counts_per_rad: [f64; 6],
    velocity: puma_hw::VelocityFilter,
    measured: (JointVector, JointVector),
    substeps: usize,
}

/// Where the controller's measurement comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Measure {
    /// The motor shaft (true `rotor_q`, `rotor_qd` of the plant), as the arm's encoders.
    Motor,
    /// The link (true `q`, `qd`): through the wrist's backlash and gear compliance.
    Link,
    /// The motor shaft through the encoders: the angle quantised to whole counts, the velocity
    /// differenced and low-passed at 100 Hz (`puma_hw::VelocityFilter`), as the servo loop
    /// measures it.
    Encoder,
}

impl Rig {
    pub fn new(inertia_scale: f64, q0: JointVector) -> Self {
        let (per_amp, limit) = actuators();
        let plant = plant(inertia_scale, q0);
        let substeps = (DT / plant.substep_s()).round() as usize;
        Self {
            plant,
            per_amp,
            limit,
            external_nm: [0.0; 6],
            brakes: false,
            measure: Measure::Motor,
            counts_per_rad: puma_hw::Conversion::new(&IoConfig::puma560()).counts_per_joint_rad,
            velocity: puma_hw::VelocityFilter::new(100.0),
            measured: (JointVector::zeros(), JointVector::zeros()),
            substeps,
        }
    }

    /// Takes this tick's measurement (call once per tick, before [`Rig::q`], [`Rig::qd`]).
    pub fn sense(&mut self) {
        let s = self.plant.state();
        self.measured = match self.measure {
            Measure::Motor => (s.rotor_q, s.rotor_qd),
            Measure::Link => (s.q, s.qd),
            Measure::Encoder => {
                let q = JointVector::from_fn(|i, _| {
                    let c = self.counts_per_rad[i].abs();
                    (s.rotor_q[i] * c).floor() / c
                });
                let arr: [f64; 6] = std::array::from_fn(|i| q[i]);
                let qd = self.velocity.update(&arr, DT);
                (q, JointVector::from_row_slice(&qd))
            }
        };
    }

    /// Applies a joint torque for one control period: clamped to the current limit, sent as
    /// current commands `tau / (G Km)` to the current servos. Returns the clamped torque.
    pub fn apply(&mut self, tau: &JointVector) -> JointVector {
        let (clamped, _) = clamp_torque(tau, &self.limit);
        let drive = Drive {
            current_command_a: std::array::from_fn(|i| clamped[i] / self.per_amp[i]),
            amplifier_on: [true; 6],
            brakes_applied: self.brakes,
            external_torque_nm: self.external_nm,
            obstacle_nm: [0.0; 6],
        };
        for _ in 0..self.substeps {
            self.plant.step(&drive);
        }
        clamped
    }

    /// Measured joint angles: the true motor (rotor) angle referred to the joint, what a
    /// perfect encoder on the motor shaft reads (the PUMA's encoders are on the motors). Equal
    /// to the link angle on joints 1-3; on the wrist it differs by the backlash and the gear
    /// mesh deflection.
    /// Samples the sensors and builds this tick's controller input for `motion` at time `t`.
    pub fn control_input(&mut self, t: f64, motion: &Quintic) -> ControlInput {
        let (q_des, qd_des, qdd_des) = motion.sample(t);
        self.sense();
        ControlInput {
            t_s: t,
            dt_s: DT,
            q: self.q(),
            qd: self.qd(),
            q_des,
            qd_des,
            qdd_des,
            contact: puma_control::ContactInput::NONE,
        }
    }

    pub fn q(&self) -> JointVector {
        self.measured.0
    }

    /// Measured joint velocities, same side as [`Rig::q`].
    pub fn qd(&self) -> JointVector {
        self.measured.1
    }

    /// True link angles.
    pub fn link_q(&self) -> JointVector {
        self.plant.state().q
    }
}

/// A quintic (zero velocity and acceleration at both ends) from `q0` to `q1`, starting at
/// `t_start` and lasting `duration` (s); holds before and after.
#[derive(Debug, Clone, Copy)]
pub struct Quintic {
    pub q0: JointVector,
    pub q1: JointVector,
    pub t_start: f64,
    pub duration: f64,
}

impl Quintic {
    /// (q, qd, qdd) at time t.
    pub fn sample(&self, t: f64) -> (JointVector, JointVector, JointVector) {
        let s = ((t - self.t_start) / self.duration).clamp(0.0, 1.0);
        let moving = t > self.t_start && t < self.t_start + self.duration;
        let h = s * s * s * (10.0 - 15.0 * s + 6.0 * s * s);
        let hd = if moving {
            30.0 * s * s * (1.0 - s) * (1.0 - s) / self.duration
        } else {
            0.0
        };
        let hdd = if moving {
            60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / (self.duration * self.duration)
        } else {
            0.0
        };
        let d = self.q1 - self.q0;
        (self.q0 + d * h, d * hd, d * hdd)
    }

    pub fn end(&self) -> f64 {
        self.t_start + self.duration
    }
}

fn deg(v: [f64; 6]) -> JointVector {
    JointVector::from_fn(|i, _| v[i].to_radians())
}

/// The test motion: from near READY to a pose leaning forward, joints moving 25-35 deg in
/// 1.5 s (peak 0.55 to 0.76 rad/s, 1.1 to 1.6 rad/s^2), after a 0.3 s hold, followed by a
/// 2.5 s hold.
pub fn test_motion() -> Quintic {
    Quintic {
        q0: deg([-10.0, 80.0, -80.0, -10.0, 10.0, -10.0]),
        q1: deg([25.0, 50.0, -115.0, 20.0, 35.0, 20.0]),
        t_start: 0.3,
        duration: 1.5,
    }
}

/// Total time simulated (s).
pub const T_END: f64 = 4.3;
/// Steady-state window: from 1 s after the end of the motion to the end (1.5 s).
pub const T_STEADY: f64 = 2.8;

/// Tracking statistics of one run (rad).
#[derive(Debug, Clone, Copy)]
pub struct Stats {
    /// Per-joint RMS error during the motion.
    pub rms: JointVector,
    /// Per-joint max |error| during the motion.
    pub max: JointVector,
    /// Per-joint max |error| over the steady-state window.
    pub steady: JointVector,
    /// RMS over the motion of the error vector's norm.
    pub rms_norm: f64,
    /// Max over the steady window of the error vector's norm.
    pub steady_norm: f64,
    /// RMS over the motion of the norm of the arm joints' (1-3) error.
    pub rms_arm: f64,
    /// Max over the steady window of the norm of the arm joints' (1-3) error.
    pub steady_arm: f64,
    /// Largest |torque| commanded (before clamping), per joint (N m).
    pub peak_torque: JointVector,
    /// RMS of the tick-to-tick change of the commanded torque, per joint (N m): chatter.
    pub torque_roughness: JointVector,
}

/// Runs `controller` on the motion against a plant with this inertia scale; the controller
/// uses `model` (the nominal one).
pub fn run(controller: &mut dyn Controller, inertia_scale: f64) -> Stats {
    run_motion(
        controller,
        inertia_scale,
        Measure::Motor,
        &test_motion(),
        T_END,
        T_STEADY,
    )
}

pub fn run_motion(
    controller: &mut dyn Controller,
    inertia_scale: f64,
    measure: Measure,
    motion: &Quintic,
    t_end: f64,
    t_steady: f64,
) -> Stats {
    let model = Model::puma560();
    let mut rig = Rig::new(inertia_scale, motion.q0);
    rig.measure = measure;
    rig.sense();
    controller.reset();
    let mut sum2 = JointVector::zeros();
    let mut max = JointVector::zeros();
    let mut steady = JointVector::zeros();
    let mut norm2 = 0.0;
    let mut steady_norm: f64 = 0.0;
    let mut arm2 = 0.0;
    let mut steady_arm: f64 = 0.0;
    let mut peak = JointVector::zeros();
    let mut rough2 = JointVector::zeros();
    let mut last_tau: Option<JointVector> = None;
    let mut n = 0usize;
    let ticks = (t_end / DT).round() as usize;
    for k in 0..ticks {
        let t = k as f64 * DT;
        let input = rig.control_input(t, motion);
        let q_des = input.q_des;
        // Tracking error of the links (what the tool feels), not of the measurement.
        let e = q_des - rig.link_q();
        if t >= motion.t_start && t <= motion.end() {
            sum2 += e.component_mul(&e);
            max = max.zip_map(&e, |m, x| m.max(x.abs()));
            norm2 += e.norm_squared();
            arm2 += e.fixed_rows::<3>(0).norm_squared();
            n += 1;
        }
        if t >= t_steady {
            steady = steady.zip_map(&e, |m, x| m.max(x.abs()));
            steady_norm = steady_norm.max(e.norm());
            steady_arm = steady_arm.max(e.fixed_rows::<3>(0).norm());
        }
        let tau = controller.compute(&model, &input, &rig.limit);
        peak = peak.zip_map(&tau, |m, x| m.max(x.abs()));
        if let Some(last) = last_tau {
            let d = tau - last;
            rough2 += d.component_mul(&d);
        }
        last_tau = Some(tau);
        rig.apply(&tau);
    }
    Stats {
        rms: (sum2 / n as f64).map(f64::sqrt),
        max,
        steady,
        rms_norm: (norm2 / n as f64).sqrt(),
        steady_norm,
        rms_arm: (arm2 / n as f64).sqrt(),
        steady_arm,
        peak_torque: peak,
        torque_roughness: (rough2 / (ticks - 1) as f64).map(f64::sqrt),
    }
}

/// Formats a joint vector of radians as milliradians.
pub fn mrad(v: &JointVector) -> String {
    v.iter()
        .map(|x| format!("{:7.3}", x * 1e3))
        .collect::<Vec<_>>()
        .join(" ")
}
