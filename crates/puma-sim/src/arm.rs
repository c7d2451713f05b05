//! The simulated arm behind the [`ArmIo`] trait: the [`Plant`] plus the sensors and actuators
//! as the interface cards see them (wrapping quadrature counters, index latches, noisy
//! potentiometers through the ADC, DAC codes to the current servos), power, brakes, e-stop, and
//! injected faults.

use std::time::{Duration, Instant};

use puma_hw::{
    ArmIo, Conversion, CycleClock, IoConfig, IoError, RawInputs, RawOutputs, WrenchSensor, N_JOINTS,
};
use puma_model::{ArmParams, BodyInertia, JointVector, Model, Payload, Tool};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::config::{PlantConfig, PlantConfigError};
use crate::faults::{FaultKind, FaultSpec};
use crate::plant::{Drive, Plant, PlantState};
use crate::scene::Scene;
use crate::wrench_sensor::SimulatedWrenchSensor;

/// The wrist sensor's sampling period (ns): 1 kHz, the servo loop's default rate (a Net F/T
/// streams at up to 7 kHz; the figure for the loop is 1 kHz).
pub const WRENCH_SAMPLE_PERIOD_NS: u64 = 1_000_000;

/// How simulated time relates to wall-clock time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pacing {
    /// As fast as the computer allows (experiments, tests).
    AsFastAsPossible,
    /// Simulated time follows the wall clock, tick by tick, but the plant waits for the loop:
    /// a host stall longer than a period delays the simulation (the schedule moves on from the
    /// stall) instead of letting the arm run uncontrolled through it. What a real arm's
    /// controller sees on a real-time kernel; the default of the `--realtime` commands.
    FollowsLoop,
    /// Simulated time is the wall clock: a stall of the host is a stall of the controller while
    /// the arm goes on moving (`--wall-clock-plant`, to study what a stall does to the arm).
    WallClock,
}

impl Pacing {
    /// The default for a loop that runs on the wall clock (`realtime`) or not: the plant waits
    /// for the loop's ticks on the wall clock, so that a host stall delays the simulation
    /// rather than faulting it, and runs as fast as it can otherwise.
    pub fn for_loop(realtime: bool) -> Self {
        if realtime {
            Self::FollowsLoop
        } else {
            Self::AsFastAsPossible
        }
    }
}

/// How to build a simulated arm.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOptions {
    /// Seed of the power-on state and the sensor noise.
    pub seed: u64,
    /// How simulated time relates to the wall clock.
    pub pacing: Pacing,
    /// Start here instead of a random power-on pose (rad, in the plant parameter set's joint
    /// convention).
    pub initial_q: Option<JointVector>,
    /// Faults to inject.
    pub faults: Vec<FaultSpec>,
    /// Scale of every link mass and inertia of the "true" arm (model mismatch), 1 = nominal.
    pub inertia_scale: f64,
    /// Scale of every joint friction of the "true" arm (model mismatch), 1 = nominal: viscous,
    /// Coulomb (both directions) and static (breakaway) levels alike. Must be finite and
    /// positive ([`SimulatedArm::with_params`] refuses others).
    pub friction_scale: f64,
    /// A payload at the flange of the "true" arm, beyond any tool (model mismatch: the
    /// controllers' model does not know it).
    pub payload: Option<Payload>,
    /// The tool on the flange (and the wrist sensor it is mounted on, if its file says so).
    /// Without one nothing touches the scene.
    pub tool: Option<Tool>,
    /// The world the tool's tip can touch (reference base frame).
    pub scene: Scene,
}

impl Default for SimOptions {
    fn default() -> Self {
        Self {
            seed: 1,
            pacing: Pacing::AsFastAsPossible,
            initial_q: None,
            faults: Vec::new(),
            inertia_scale: 1.0,
            friction_scale: 1.0,
            payload: None,
            tool: None,
            scene: Scene::table(),
        }
    }
}

/// Why a simulated arm could not be built from a parameter set.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimBuildError {
    /// The plant's parameter set is not a valid PUMA-class arm.
    #[error("plant parameters: {0}")]
    Params(puma_model::ParamError),
    /// A mismatch scale of [`SimOptions`] is not finite and positive.
    #[error("{name} {value}: must be finite and positive")]
    Scale {
        /// The option's name (`inertia_scale`, `friction_scale`).
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// The I/O constants could not be rewritten for its joint convention.
    #[error("plant I/O constants: {0}")]
    Io(puma_hw::ConfigError),
    /// The scene cannot be placed in the plant's world.
    #[error("{0}")]
    Scene(crate::plant::PlacementError),
}

/// Per-joint fault and sensor state.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct JointIo {
    /// True motor counts (joint zero = 0) at power-on: the counter then read zero.
    counts_at_power_on: i64,
    /// Counts added by encoder-jump faults.
    jump_counts: i64,
    /// Frozen raw value while the encoder is stuck.
    stuck_raw: Option<u32>,
    latched: bool,
    latch_raw: u32,
    /// Index slot (number of index angles below the motor angle) at the last sub-step.
    index_slot: i64,
    dac_code: i16,
    dac_stuck: bool,
    index_missing: bool,
    amp_fault: bool,
    pot_open: bool,
    /// Torque an obstacle resists the joint's motion with (N m).
    collision_torque_nm: f64,
    collision_until_s: f64,
}

/// The simulated PUMA 560.
pub struct SimulatedArm {
    plant: Plant,
    conversion: Conversion,
    io: IoConfig,
    config: PlantConfig,
    rng: ChaCha8Rng,
    joints: [JointIo; N_JOINTS],
    counter_mask: u64,
    amplifiers_enabled: bool,
    brakes_released: bool,
    power_on: bool,
    estop: bool,
    faults: Vec<(FaultSpec, bool)>,
    pacing: Pacing,
    wall_start: Instant,
    /// Stalls the plant waited through ([`Pacing::FollowsLoop`]), and their total length (ns).
    stalls_absorbed: u64,
    /// Where the plant's true joint angles go after every step to the loop's deadline, for a
    /// simulated sensor that must see the real arm (a camera); `None` unless asked for.
    truth_tap: Option<rtrb::Producer<TruthSample>>,
    stall_absorbed_ns: u64,
    time_ns: u64,
    substep_ns: u64,
    /// The deadline of the previous `wait_until` (its spacing is the loop's period).
    last_deadline_ns: u64,
    lower: JointVector,
    upper: JointVector,
    /// The wrist force/torque sensor, when the tool is mounted on one.
    wrench_sensor: Option<SimulatedWrenchSensor>,
    /// Arm time of the wrist sensor's next sample (ns).
    next_wrench_sample_ns: u64,
}

/// The flange payload of a tool assembly and an extra payload together.
fn combined_payload(a: &Payload, b: &Payload) -> Payload {
    let body = |p: &Payload| BodyInertia {
        mass_kg: p.mass_kg,
        com_m: p.com_in_flange_m,
        inertia_com_kg_m2: p.inertia_com_kg_m2,
    };
    let total = body(a).combined(&body(b));
    Payload {
        mass_kg: total.mass_kg,
        com_in_flange_m: total.com_m,
        inertia_com_kg_m2: total.inertia_com_kg_m2,
    }
}

/// The "true" arm's parameters: `params` with the mismatch of `options` applied (masses and
/// inertias times `inertia_scale`, frictions times `friction_scale`).
///
/// Friction is scaled in the parameter set, at the motor shaft, rather than in the plant's
/// per-joint constants: [`Plant::new`] takes every friction level from the model, so scaling
/// the source scales viscous, Coulomb and static levels together (the joint-side levels are
/// the motor-side ones times `G^2` or `|G|`, linear in them), the plant's model
/// ([`Plant::model`]) then reports the friction the plant applies, the parameter checks
/// (static at least Coulomb) hold for any positive scale, and the plant stays what its doc
/// says: the physics of one model, however perturbed. The controllers' model is built
/// elsewhere and never sees this.
fn true_params(mut params: ArmParams, options: &SimOptions) -> ArmParams {
    let (m, f) = (options.inertia_scale, options.friction_scale);
    for j in params.joint.iter_mut() {
        j.mass_kg *= m;
        j.inertia_kg_m2.xx *= m;
        j.inertia_kg_m2.yy *= m;
        j.inertia_kg_m2.zz *= m;
        j.inertia_kg_m2.xy *= m;
        j.inertia_kg_m2.yz *= m;
        j.inertia_kg_m2.xz *= m;
        j.viscous_motor_nm_s_per_rad *= f;
        j.coulomb_motor_nm.positive *= f;
        j.coulomb_motor_nm.negative *= f;
        j.static_friction_motor_nm.positive *= f;
        j.static_friction_motor_nm.negative *= f;
    }
    params
}

impl SimulatedArm {
    /// The reference PUMA 560 (default parameter files) with `options`.
    pub fn new(options: SimOptions) -> Self {
        Self::with_parts(
            ArmParams::puma560(),
            IoConfig::puma560(),
            PlantConfig::reference(),
            options,
        )
    }

    /// The PUMA 560 described by `params` (any parameter set: the plant's own joint convention),
    /// wired with the reference I/O constants (`puma560_io.toml`, written in the reference
    /// set's convention) rewritten for that convention by [`IoConfig::in_convention`], and the
    /// reference plant constants. The encoders, index pulses and potentiometers then see the
    /// same motor angles for the same posture whatever set describes the plant.
    ///
    /// Mismatch scales of `options` that are not finite and positive are refused
    /// ([`SimBuildError::Scale`]), as is a "true" set they would make invalid
    /// ([`SimBuildError::Params`]), rather than left to [`SimulatedArm::with_parts`], which
    /// panics on them.
    pub fn with_params(params: ArmParams, options: SimOptions) -> Result<Self, SimBuildError> {
        let model = Model::from_params(params.clone()).map_err(SimBuildError::Params)?;
        for (name, scale) in [
            ("inertia_scale", options.inertia_scale),
            ("friction_scale", options.friction_scale),
        ] {
            if !(scale.is_finite() && scale > 0.0) {
                return Err(SimBuildError::Scale { name, value: scale });
            }
        }
        Model::from_params(true_params(params.clone(), &options)).map_err(SimBuildError::Params)?;
        let io = IoConfig::puma560()
            .in_convention(
                &(*model.reference_signs()).into(),
                &(*model.reference_offsets_rad()).into(),
            )
            .map_err(SimBuildError::Io)?;
        // The scene must fit this set's base frame (boxes stay axis-aligned).
        if options.scene.transformed(&model.reference_base()).is_none() {
            return Err(SimBuildError::Scene(
                crate::plant::PlacementError::NotAxisAligned(options.scene.name.clone()),
            ));
        }
        Ok(Self::with_parts(
            params,
            io,
            PlantConfig::reference(),
            options,
        ))
    }

    /// A simulated arm from explicit parameter sets. A scene that cannot be placed in the
    /// set's base frame (see [`SimulatedArm::with_params`], which refuses it) leaves the world
    /// empty.
    ///
    /// # Panics
    ///
    /// If `options`' mismatch scales make the parameter set invalid (a scale that is not
    /// finite and positive); [`SimulatedArm::with_params`] checks them and returns an error.
    pub fn with_parts(
        params: ArmParams,
        io: IoConfig,
        config: PlantConfig,
        options: SimOptions,
    ) -> Self {
        let mut model = Model::from_params(true_params(params, &options))
            .expect("simulated arm parameters are valid");
        if let Some(tool) = &options.tool {
            model.mount_tool(tool);
        }
        let payload = match (model.payload(), options.payload) {
            (Some(tool), Some(extra)) => Some(combined_payload(tool, &extra)),
            (tool, extra) => extra.or(tool.copied()),
        };
        model.set_payload(payload);
        let mut rng = ChaCha8Rng::seed_from_u64(options.seed);
        let lower = *model.lower_limits();
        let upper = *model.upper_limits();
        let margin = config.power_on_margin_deg.to_radians();
        let q0 = options.initial_q.unwrap_or_else(|| {
            JointVector::from_fn(|i, _| rng.gen_range(lower[i] + margin..upper[i] - margin))
        });
        let mut plant = Plant::new(model, &io, config.clone(), q0);
        // The built-in scenes are axis-aligned in every built-in set's base frame; a scene
        // that cannot be placed leaves the world empty rather than tilting its boxes.
        if plant.set_scene(&options.scene).is_err() {
            plant
                .set_scene(&Scene::empty())
                .expect("an empty scene fits any frame");
        }
        let wrench_sensor = options
            .tool
            .as_ref()
            .filter(|t| t.sensor.is_some())
            .map(|_| SimulatedWrenchSensor::reference(options.seed ^ 0x5745_4e43_4853_454e));
        // The rotors of backlash joints sit anywhere in their dead band at power-on.
        let mut state: PlantState = *plant.state();
        for i in 0..N_JOINTS {
            let half = 0.5 * config.backlash_deg[i].to_radians();
            if half > 0.0 {
                state.rotor_q[i] = state.q[i] + rng.gen_range(-half..half);
            }
        }
        plant.set_state(state);
        let conversion = Conversion::new(&io);
        let substep_ns = (1e9 / config.substep_rate_hz).round() as u64;
        let mut arm = Self {
            plant,
            conversion,
            counter_mask: if io.counter_bits >= 32 {
                u32::MAX as u64
            } else {
                (1u64 << io.counter_bits) - 1
            },
            io,
            config,
            rng,
            joints: [JointIo::default(); N_JOINTS],
            amplifiers_enabled: false,
            brakes_released: false,
            power_on: true,
            estop: false,
            faults: options.faults.iter().map(|f| (*f, false)).collect(),
            pacing: options.pacing,
            wall_start: Instant::now(),
            stalls_absorbed: 0,
            truth_tap: None,
            stall_absorbed_ns: 0,
            time_ns: 0,
            substep_ns,
            last_deadline_ns: 0,
            lower,
            upper,
            wrench_sensor,
            next_wrench_sample_ns: 0,
        };
        arm.sample_wrench();
        for i in 0..N_JOINTS {
            let counts = arm.true_counts(i);
            arm.joints[i].counts_at_power_on = counts;
            arm.joints[i].index_slot = arm.index_slot(i);
        }
        arm.apply_due_faults();
        arm
    }

    /// The wrist sensor (truth: its bias), when the tool is mounted on one.
    pub fn wrench_sensor(&self) -> Option<&SimulatedWrenchSensor> {
        self.wrench_sensor.as_ref()
    }

    /// The wrist sensor's gauges sample the plant's load when their period has come round.
    fn sample_wrench(&mut self) {
        if self.time_ns < self.next_wrench_sample_ns {
            return;
        }
        self.next_wrench_sample_ns = self.time_ns + WRENCH_SAMPLE_PERIOD_NS;
        if let Some(sensor) = self.wrench_sensor.as_mut() {
            let load = self.plant.sensor_load();
            sensor.sample(&load.to_array(), self.time_ns);
        }
    }

    /// The plant (truth: link and rotor states, currents).
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The I/O constants the arm is wired with.
    pub fn io_config(&self) -> &IoConfig {
        &self.io
    }

    /// The conversion layer for this arm's constants.
    pub fn conversion(&self) -> &Conversion {
        &self.conversion
    }

    /// True link angles (rad).
    pub fn true_q(&self) -> JointVector {
        self.plant.state().q
    }

    fn motor_angle(&self, joint: usize) -> f64 {
        self.io.joint[joint].gear_ratio * self.plant.state().rotor_q[joint]
    }

    /// True encoder count of the motor angle, counted from joint angle zero.
    pub fn true_counts(&self, joint: usize) -> i64 {
        let j = &self.io.joint[joint];
        let per_rev = (j.encoder_lines * 4) as f64;
        (j.encoder_sign as f64 * self.motor_angle(joint) * per_rev / std::f64::consts::TAU).floor()
            as i64
    }

    /// The offsets a perfect calibration would find for an encoder bank whose extended counts are
    /// `extended_now` at this instant: `extended - true counts from zero`.
    pub fn true_offsets(&self, extended_now: &[i64; N_JOINTS]) -> [i64; N_JOINTS] {
        std::array::from_fn(|i| extended_now[i] - self.true_counts(i))
    }

    /// A perfect calibration, as if done right now: an encoder bank started from the current
    /// counters (with the jump threshold of `period_s` ticks) and the true offsets in its frame.
    /// For tests and benchmarks that need calibrated encoders without running the calibration.
    pub fn ideal_calibration(&mut self, period_s: f64) -> (puma_hw::EncoderBank, [i64; N_JOINTS]) {
        let raw: [u32; N_JOINTS] = std::array::from_fn(|i| self.raw_counter(i));
        let bank = puma_hw::EncoderBank::new(
            self.io.counter_bits,
            &raw,
            &self.conversion.max_velocity_rad_s,
            &self.conversion.counts_per_joint_rad,
            period_s,
        );
        let offsets = self.true_offsets(&bank.extended());
        (bank, offsets)
    }

    fn index_slot(&self, joint: usize) -> i64 {
        let phase = self.io.joint[joint].index_phase_motor_deg.to_radians();
        ((self.motor_angle(joint) - phase) / std::f64::consts::TAU).floor() as i64
    }

    fn raw_of_counts(&self, joint: usize, counts: i64) -> u32 {
        let j = &self.joints[joint];
        ((counts - j.counts_at_power_on + j.jump_counts) as u64 & self.counter_mask) as u32
    }

    fn raw_counter(&self, joint: usize) -> u32 {
        match self.joints[joint].stuck_raw {
            Some(raw) => raw,
            None => self.raw_of_counts(joint, self.true_counts(joint)),
        }
    }

    /// Changes the pacing from now on (e.g. calibrate as fast as possible, then run paced),
    /// with the wall clock taken to be at the current simulated time.
    pub fn set_pacing(&mut self, pacing: Pacing) {
        self.pacing = pacing;
        self.wall_start = Instant::now() - Duration::from_nanos(self.time_ns);
    }

    /// Host stalls the plant waited through with [`Pacing::FollowsLoop`]: how many, and their
    /// total length (s).
    pub fn stalls_absorbed(&self) -> (u64, f64) {
        (self.stalls_absorbed, self.stall_absorbed_ns as f64 * 1e-9)
    }

    /// Sets the size of the `collision` fault for this arm: the external torque as a fraction of
    /// the joint's maximum motor torque (the plant file's `collision_torque_fraction`, 0.4 by
    /// default), for collisions applied from now on. A fraction that is not a finite number in
    /// `[0, 10]` is refused and the size kept.
    pub fn set_collision_torque_fraction(&mut self, fraction: f64) -> Result<(), PlantConfigError> {
        if !(fraction.is_finite() && (0.0..=10.0).contains(&fraction)) {
            return Err(PlantConfigError::OutOfRange {
                field: "collision_torque_fraction".into(),
                value: fraction,
                expected: "must be a number between 0 and 10",
            });
        }
        self.config.collision_torque_fraction = fraction;
        Ok(())
    }

    /// The size of the `collision` fault: the fraction of each joint's maximum motor torque.
    pub fn collision_torque_fraction(&self) -> f64 {
        self.config.collision_torque_fraction
    }

    /// Injects a fault now (at the current simulated time), as `--inject` would have at this
    /// time: for tests that need a fault at a moment they only know while running.
    pub fn inject_now(&mut self, kind: FaultKind, joint: Option<usize>) {
        let spec = FaultSpec {
            kind,
            joint: if kind.per_joint() {
                Some(joint.unwrap_or(1))
            } else {
                None
            },
            at_s: self.plant.state().time_s,
        };
        self.faults.push((spec, false));
        self.apply_due_faults();
    }

    fn apply_due_faults(&mut self) {
        let t = self.plant.state().time_s;
        for k in 0..self.faults.len() {
            let (spec, applied) = self.faults[k];
            if applied || spec.at_s > t {
                continue;
            }
            self.faults[k].1 = true;
            let i = spec.joint.map(|j| j - 1).unwrap_or(0);
            match spec.kind {
                FaultKind::EncoderStuck => self.joints[i].stuck_raw = Some(self.raw_counter(i)),
                FaultKind::EncoderJump => {
                    self.joints[i].jump_counts += self.config.encoder_jump_counts
                }
                FaultKind::PotOpen => self.joints[i].pot_open = true,
                FaultKind::AmpFault => self.joints[i].amp_fault = true,
                FaultKind::DacStuck => self.joints[i].dac_stuck = true,
                FaultKind::IndexMissing => self.joints[i].index_missing = true,
                FaultKind::PowerLoss => self.power_on = false,
                FaultKind::Estop => {
                    self.estop = true;
                    self.power_on = false;
                }
                FaultKind::Collision => {
                    self.joints[i].collision_torque_nm = self.config.collision_torque_fraction
                        * self.conversion.max_joint_torque_nm[i];
                    self.joints[i].collision_until_s = t + self.config.collision_duration_s;
                }
                FaultKind::WrenchStale => {
                    if let Some(sensor) = self.wrench_sensor.as_mut() {
                        sensor.set_stale(true);
                    }
                }
                FaultKind::WrenchError => {
                    if let Some(sensor) = self.wrench_sensor.as_mut() {
                        sensor.set_device_error(true);
                    }
                }
                FaultKind::WrenchKnock => {
                    if let Some(sensor) = self.wrench_sensor.as_mut() {
                        // Axis 2 (Fz) exists and the step is finite: validated config.
                        let _ = sensor.add_offset(2, self.config.wrench_knock_n);
                    }
                }
            }
        }
    }

    /// Advances the plant by one sub-step.
    pub fn substep(&mut self) {
        self.apply_due_faults();
        let t = self.plant.state().time_s;
        let mut drive = Drive {
            current_command_a: [0.0; N_JOINTS],
            amplifier_on: [false; N_JOINTS],
            brakes_applied: !(self.brakes_released && self.power_on),
            external_torque_nm: [0.0; N_JOINTS],
            obstacle_nm: [0.0; N_JOINTS],
        };
        for i in 0..N_JOINTS {
            let j = &self.joints[i];
            drive.current_command_a[i] = self.conversion.dac_to_amps(i, j.dac_code);
            drive.amplifier_on[i] = self.amplifiers_enabled && self.power_on && !j.amp_fault;
            if t < j.collision_until_s {
                // An obstacle resists the link's motion and holds it up to its torque; it never
                // drives the link back (a constant torque would fling a brakeless wrist once
                // the amplifiers are off).
                drive.obstacle_nm[i] = j.collision_torque_nm;
            }
        }
        self.plant.step(&drive);
        self.time_ns += self.substep_ns;
        self.sample_wrench();
        // Index pulses: the card latches the counter at the first index edge after a clear.
        for i in 0..N_JOINTS {
            let slot = self.index_slot(i);
            let last = self.joints[i].index_slot;
            if slot != last {
                self.joints[i].index_slot = slot;
                let j = &self.joints[i];
                if !j.latched && j.stuck_raw.is_none() && !j.index_missing {
                    let j = &self.io.joint[i];
                    let edge = j.index_phase_motor_deg.to_radians()
                        + std::f64::consts::TAU * slot.max(last) as f64;
                    let per_rev = (j.encoder_lines * 4) as f64;
                    let counts = (j.encoder_sign as f64 * edge * per_rev / std::f64::consts::TAU)
                        .floor() as i64;
                    self.joints[i].latched = true;
                    self.joints[i].latch_raw = self.raw_of_counts(i, counts);
                }
            }
        }
    }

    /// Advances simulated time by `dt_s` (whole sub-steps).
    pub fn advance(&mut self, dt_s: f64) {
        let deadline = self.time_ns + (dt_s * 1e9).round() as u64;
        self.integrate_to(deadline);
    }

    fn integrate_to(&mut self, deadline_ns: u64) {
        while self.time_ns < deadline_ns {
            self.substep();
        }
        if let Some(tap) = &mut self.truth_tap {
            // A full tap (its reader stalled) loses samples, never the loop's time.
            let _ = tap.push(TruthSample {
                t_s: self.time_ns as f64 * 1e-9,
                q: self.plant.state().q.into(),
            });
        }
    }

    /// A tap on the plant's true joint angles: one sample each time the plant reaches the
    /// loop's deadline (every tick), into a lock-free ring of `capacity` samples (a sample
    /// that finds it full is lost). What a simulated camera needs to picture the real arm;
    /// nothing the controllers may read. Replaces any earlier tap.
    pub fn tap_truth(&mut self, capacity: usize) -> rtrb::Consumer<TruthSample> {
        let (producer, consumer) = rtrb::RingBuffer::new(capacity.max(1));
        self.truth_tap = Some(producer);
        consumer
    }

    fn gaussian(&mut self) -> f64 {
        // Box-Muller.
        let u1: f64 = self.rng.gen_range(f64::EPSILON..1.0);
        let u2: f64 = self.rng.gen();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

impl ArmIo for SimulatedArm {
    fn read_inputs(&mut self) -> Result<RawInputs, IoError> {
        let mut inputs = RawInputs {
            timestamp_ns: self.time_ns,
            arm_power_on: self.power_on,
            estop_pressed: self.estop,
            ..RawInputs::default()
        };
        let q = self.plant.state().q;
        for i in 0..N_JOINTS {
            inputs.encoder_counts[i] = self.raw_counter(i);
            inputs.index_latched[i] = self.joints[i].latched;
            inputs.index_latch_counts[i] = self.joints[i].latch_raw;
            inputs.amplifier_fault[i] = self.joints[i].amp_fault;
            inputs.pot_adc[i] = if self.joints[i].pot_open {
                u16::MAX >> (16 - self.io.adc_bits)
            } else {
                let span = self.upper[i] - self.lower[i];
                let shape = (std::f64::consts::TAU * (q[i] - self.lower[i]) / span).sin();
                let volts = self.conversion.rad_to_pot_volts(i, q[i])
                    + self.config.pot_nonlinearity_v * shape;
                let noise_v =
                    self.gaussian() * self.config.pot_noise_codes_rms * self.io.adc_reference_v
                        / (1u32 << self.io.adc_bits) as f64;
                self.conversion.volts_to_adc(volts + noise_v)
            };
        }
        if let Some(sensor) = self.wrench_sensor.as_mut() {
            match sensor.read_wrench() {
                Ok(raw) => inputs.wrench = Some(raw),
                Err(_) => inputs.wrench_device_error = true,
            }
        }
        Ok(inputs)
    }

    fn write_outputs(&mut self, outputs: &RawOutputs) -> Result<(), IoError> {
        for i in 0..N_JOINTS {
            if !self.joints[i].dac_stuck {
                self.joints[i].dac_code = outputs.dac_codes[i];
            }
            if outputs.clear_index_latch[i] {
                self.joints[i].latched = false;
            }
        }
        self.amplifiers_enabled = outputs.amplifiers_enabled;
        self.brakes_released = outputs.brakes_released;
        Ok(())
    }
}

/// One sample of the plant's truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSample {
    /// The arm's time (s).
    pub t_s: f64,
    /// The true joint angles (rad).
    pub q: [f64; N_JOINTS],
}

impl CycleClock for SimulatedArm {
    fn now_ns(&self) -> u64 {
        self.time_ns
    }

    fn wait_until(&mut self, deadline_ns: u64) {
        let period_ns = deadline_ns.saturating_sub(self.last_deadline_ns);
        self.last_deadline_ns = deadline_ns;
        self.integrate_to(deadline_ns);
        if let Some(mut target) = self.wall_instant(deadline_ns) {
            let now = Instant::now();
            if self.pacing == Pacing::FollowsLoop && now > target + Duration::from_nanos(period_ns)
            {
                // A stall: the plant waited with the loop; the schedule goes on from here.
                let behind = now - target;
                self.wall_start += behind;
                self.stalls_absorbed += 1;
                self.stall_absorbed_ns += behind.as_nanos() as u64;
                target = now;
            }
            // Spin at most a fifth of the period (150 us at 1 kHz, 20 us at 10 kHz).
            let spin = puma_hw::io::SPIN_MARGIN.min(Duration::from_nanos(period_ns / 5));
            puma_hw::sleep_until(target, spin);
        }
    }

    fn plant_waits_for_loop(&self) -> bool {
        self.pacing != Pacing::WallClock
    }

    fn wall_instant(&self, deadline_ns: u64) -> Option<Instant> {
        match self.pacing {
            Pacing::WallClock | Pacing::FollowsLoop => {
                Some(self.wall_start + Duration::from_nanos(deadline_ns))
            }
            Pacing::AsFastAsPossible => None,
        }
    }
}
