//! `puma hold`, `puma jog` and `puma servo-stats`: the servo loop on the arm `--io` names (the
//! simulated arm by default, a Mesa 7I97T card or its emulator), from power-on (calibration
//! first), enough to drive and inspect the loop by hand.

use std::path::PathBuf;

use anyhow::{bail, Context};
use puma_control::AnyController;
use puma_experiment::arm::{Arm, IoSelection};
use puma_hw::CalibrationOptions;
use puma_model::{ArmParams, JointVector, Model, Pose};
use puma_servo::{Command, FaultRecord, LogFiles, LogSummary, ServoConfig, ServoLoop, ServoState};
use puma_sim::{FaultSpec, Pacing, SimOptions};
use puma_traj::JointMove;
use serde_json::json;

use puma_experiment::setup as arm_setup;

/// Options every command that moves the arm takes.
#[derive(Debug, Clone, clap::Args)]
pub struct ArmArgs {
    #[arg(long, default_value = "sim", value_parser = crate::parse_io, help = crate::IO_HELP)]
    pub io: IoSelection,
    /// Seed of the simulated arm's power-on state.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Inject a simulator fault, `<fault>[:<joint>][@<seconds>]` (seconds of simulated time since
    /// power-on; calibration takes about 2 s). Repeatable.
    #[arg(long, value_name = "FAULT", value_parser = crate::parse_fault)]
    pub inject: Vec<FaultSpec>,
    /// Controller: pd, pd-gravity, ct, ct-full, ct-observer, ct-integral, impedance, hybrid, hybrid-osc (the last three at the tool centre point; force control needs a force target).
    #[arg(long, default_value = "pd-gravity")]
    pub controller: String,
    /// Servo rate (Hz).
    #[arg(long, default_value_t = 1000.0)]
    pub rate: f64,
    /// Pace the loop to the wall clock (SCHED_FIFO and memory locking are requested).
    #[arg(long)]
    pub realtime: bool,
    /// With --realtime: let the simulated arm follow the wall clock even through host stalls
    /// (the arm moves on uncontrolled while the loop is stalled, and the watchdog guards it, as
    /// with real I/O). By default the simulated plant waits for the loop's ticks.
    #[arg(long, requires = "realtime")]
    pub wall_clock_plant: bool,
    /// Run the servo loop on this CPU only, every other thread of the process off it.
    #[arg(long, value_name = "N")]
    pub cpu: Option<usize>,
    /// The watchdog trips after the loop has missed its deadlines for this long in a row (ms).
    #[arg(long, default_value_t = 20.0)]
    pub watchdog_ms: f64,
    /// Write the tick log into this folder: run-000001.mcap, ... (compressed, rotating) and
    /// run.csv.
    #[arg(long, value_name = "DIR")]
    pub log: Option<PathBuf>,
    #[command(flatten)]
    pub log_options: crate::log_cmd::LogOptions,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// SCHED_FIFO priority of the loop with `--realtime`: cyclictest's customary 80, above the
/// kernel's threaded interrupt handlers (50), below its migration and watchdog threads (99).
pub const REALTIME_PRIORITY: i32 = 80;

/// A calibrated loop of `model` on the simulated arm `plant`.
fn start(model: &Model, plant: &ArmParams, args: &ArmArgs) -> anyhow::Result<ServoLoop<Arm>> {
    if !(args.rate.is_finite() && (50.0..=20_000.0).contains(&args.rate)) {
        bail!("--rate {}: must be between 50 and 20000 Hz", args.rate);
    }
    let controller = AnyController::by_name(&args.controller)
        .map_err(|e| anyhow::anyhow!("--controller: {e}"))?;
    let arm = Arm::open(
        &args.io,
        plant,
        SimOptions {
            seed: args.seed,
            pacing: plant_pacing(args.realtime, args.wall_clock_plant),
            faults: args.inject.clone(),
            ..SimOptions::default()
        },
        &arm_setup::loop_io(model)?,
    )?;
    let config = ServoConfig {
        rate_hz: args.rate,
        realtime: args.realtime,
        log: match &args.log {
            Some(dir) => args.log_options.files(dir, true)?,
            None => LogFiles::default(),
        },
        ..ServoConfig::default()
    };
    let mut servo = new_loop(model, arm, controller, config)?;
    let mut limits = *servo.limits();
    limits.watchdog_s = args.watchdog_ms * 1e-3;
    servo.set_limits(limits);
    // The loop runs on this thread: set it up once the log drain runs (started by
    // `ServoLoop::new` at normal priority), so that it is moved off the loop's CPU rather than
    // spawned onto it; calibration then already runs as the loop will.
    if args.realtime || args.cpu.is_some() {
        let report = puma_servo::rt::setup_loop_thread(&puma_servo::rt::LoopThreadOptions {
            fifo_priority: args.realtime.then_some(REALTIME_PRIORITY),
            cpu: args.cpu,
        })?;
        for m in &report.messages {
            eprintln!("puma: {m}");
        }
    }
    servo
        .calibrate(CalibrationOptions::default())
        .context("calibration")?;
    Ok(servo)
}

/// The servo loop on `arm` with `controller` and `config`, not yet calibrated.
fn new_loop(
    model: &Model,
    arm: Arm,
    controller: AnyController,
    config: ServoConfig,
) -> anyhow::Result<ServoLoop<Arm>> {
    ServoLoop::new(
        arm,
        model.clone(),
        &arm_setup::loop_io(model)?,
        controller,
        config,
    )
    .context("starting the servo loop")
}

/// The card's link, when there is a card: what was lost on the way (the wire's own account of
/// the run); `null` for the simulated arm.
fn io_report(arm: &Arm) -> serde_json::Value {
    match arm.mesa() {
        Some(m) => json!({
            "card": "7I97T",
            "emulated": m.emulator().is_some(),
            "link": m.driver().link_stats(),
            "remote_failures": m.driver().remote_failures(),
            "watchdog_bites": m.emulator().map(|e| e.status().bites),
        }),
        None => serde_json::Value::Null,
    }
}

/// Longest the loop follows the arm after a fault before the run ends regardless (s).
const SETTLE_TIMEOUT_S: f64 = 15.0;

/// How the simulated plant advances: with the loop's ticks when the loop runs in real time
/// (a host stall delays the simulation instead of faulting it), with the wall clock on request
/// (`--wall-clock-plant`, to study what a stall does to the arm), as fast as it can otherwise.
pub(crate) fn plant_pacing(realtime: bool, wall_clock_plant: bool) -> Pacing {
    if wall_clock_plant {
        Pacing::WallClock
    } else {
        Pacing::for_loop(realtime)
    }
}

/// The end of a run's human output: what followed a fault, and where the log went.
fn print_run_end(record: Option<&FaultRecord>, log: &LogSummary) {
    if let Some(r) = record {
        print_fault_record(r);
    }
    if let Some(line) = crate::log_cmd::describe(log) {
        println!("{line}");
    }
}

/// Prints what became of the arm after a fault: per joint, stopping time and distance.
fn print_fault_record(record: &FaultRecord) {
    println!(
        "after the fault ({} at t = {:.3} s, {}): {}",
        record.reason.name(),
        record.t_s,
        if record.at_rest {
            "followed until at rest"
        } else {
            "not at rest before the timeout"
        },
        record.violations.names().collect::<Vec<_>>().join(", ")
    );
    println!(
        "stopping time     [s]: {}",
        record
            .stopping_time_s
            .iter()
            .map(|v| format!("{v:8.3}"))
            .collect::<Vec<_>>()
            .join(" ")
    );
    println!(
        "stopping distance [deg]: {}",
        record
            .stopping_distance_rad
            .iter()
            .map(|v| format!("{:8.3}", v.to_degrees()))
            .collect::<Vec<_>>()
            .join(" ")
    );
}

/// Prints the outcome and returns whether the run ended without a fault.
fn finish(
    mut servo: ServoLoop<Arm>,
    args: &ArmArgs,
    extra: serde_json::Value,
) -> anyhow::Result<bool> {
    // After a fault the loop keeps reading and logging until the arm is at rest.
    servo.run_until_settled(SETTLE_TIMEOUT_S);
    let record = servo.last_fault().copied();
    let state = servo.state();
    let status = servo.status();
    let rate = args.rate;
    let (arm, log, timing) = servo.finish()?;
    let io = io_report(&arm);
    let timing = timing.summary(rate);
    let fault = match state {
        ServoState::Fault { reason } => Some(reason),
        _ => None,
    };
    let ok = !matches!(state, ServoState::Fault { .. } | ServoState::EmergencyStop);
    if args.json {
        let mut v = json!({
            "ok": ok,
            "state": state.name(),
            "fault": fault.map(|f| json!({"name": f.name(), "message": f.to_string(), "detail": f})),
            "q": status.q,
            "q_des": status.q_des,
            "controller": status.controller,
            "timing": timing,
            "log": log,
            "last_fault": record,
            "io": io,
        });
        if let (Some(v), Some(extra)) = (v.as_object_mut(), extra.as_object()) {
            for (k, x) in extra {
                v.insert(k.clone(), x.clone());
            }
        }
        println!("{v}");
    } else {
        println!("state: {}", state.name());
        if let Some(f) = fault {
            println!("fault: {} ({f})", f.name());
        } else if state == ServoState::EmergencyStop {
            println!("fault: emergency-stop (emergency stop pressed)");
        }
        println!(
            "q     [deg]: {}",
            status
                .q
                .iter()
                .map(|v| format!("{:8.3}", v.to_degrees()))
                .collect::<Vec<_>>()
                .join(" ")
        );
        println!(
            "error [deg]: {}",
            (0..6)
                .map(|i| format!("{:8.4}", (status.q_des[i] - status.q[i]).to_degrees()))
                .collect::<Vec<_>>()
                .join(" ")
        );
        println!(
            "ticks {} at {} Hz, deadline misses {}, lateness p50 {:.1} us p99 {:.1} us max {:.1} us, compute p99 {:.1} us",
            timing.ticks, timing.rate_hz, timing.deadline_misses, timing.lateness_p50_us,
            timing.lateness_p99_us, timing.lateness_max_us, timing.compute_p99_us
        );
        print_run_end(record.as_ref(), &log);
    }
    crate::log_cmd::warn(&log);
    Ok(ok)
}

/// `puma hold`: calibrate, then hold the arm where it is.
pub fn hold(
    model: &Model,
    plant: &ArmParams,
    args: &ArmArgs,
    seconds: f64,
) -> anyhow::Result<bool> {
    check_seconds(seconds)?;
    let mut servo = start(model, plant, args)?;
    servo.reset_timing();
    servo.run_for(seconds);
    finish(servo, args, json!({}))
}

/// What to jog.
pub enum Jog {
    /// A joint by an angle (rad).
    Joint {
        /// 1-based.
        joint: usize,
        /// Step (rad).
        step_rad: f64,
    },
    /// The flange along/about an axis of the reference base frame (m or rad): the same
    /// physical direction whatever the parameter set.
    Cartesian {
        /// 0..2 translation x y z, 3..5 rotation about x y z.
        axis: usize,
        /// Step (m or rad).
        step: f64,
    },
}

/// `puma jog`: calibrate, then one step within limits, then hold.
pub fn jog(
    model: &Model,
    plant: &ArmParams,
    args: &ArmArgs,
    jog: Jog,
    speed_fraction: f64,
) -> anyhow::Result<bool> {
    if !(speed_fraction.is_finite() && speed_fraction > 0.0 && speed_fraction <= 1.0) {
        bail!("--speed {speed_fraction}: must be in (0, 1]");
    }
    let mut servo = start(model, plant, args)?;
    let mut handle = servo.take_handle().expect("handle");
    servo.reset_timing();
    let here = JointVector::from(servo.status().q_des);
    let goal = match jog {
        Jog::Joint { joint, step_rad } => {
            if !(1..=6).contains(&joint) {
                bail!("--joint {joint}: must be 1..6");
            }
            let mut g = here;
            g[joint - 1] += step_rad;
            g
        }
        Jog::Cartesian { axis, step } => {
            // The step is along/about the reference base axes: in the reference frames, then
            // back into the model's.
            let pose = model.pose_to_reference(&model.fk(&here));
            let target = if axis < 3 {
                let mut t = nalgebra::Vector3::zeros();
                t[axis] = step;
                Pose::from_parts(
                    nalgebra::Translation3::from(t),
                    nalgebra::Rotation3::identity(),
                ) * pose
            } else {
                let mut w = nalgebra::Vector3::zeros();
                w[axis - 3] = step;
                // Rotate about the base axis through the flange origin.
                let r = nalgebra::Rotation3::new(w);
                Pose::from_parts(pose.translation, r * pose.rotation)
            };
            model
                .ik_nearest(&model.pose_from_reference(&target), &here)
                .map_err(|e| anyhow::anyhow!("jog target: {e}"))?
                .q
        }
    };
    for i in 0..6 {
        let (lo, hi) = (model.lower_limits()[i], model.upper_limits()[i]);
        if goal[i] < lo || goal[i] > hi {
            bail!(
                "jog target: joint {} = {:.2} deg outside its limits [{:.1}, {:.1}] deg",
                i + 1,
                goal[i].to_degrees(),
                lo.to_degrees(),
                hi.to_degrees()
            );
        }
    }
    let limits = *servo.limits();
    let vmax = JointVector::from(limits.max_velocity_rad_s) * (0.5 * speed_fraction);
    let amax = JointVector::from(limits.max_acceleration_rad_s2) * (0.5 * speed_fraction);
    let motion = JointMove::within_limits(here, goal, &vmax, &amax, 0.2)
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let duration = puma_traj::Trajectory::duration_s(&motion);
    if handle.send(Command::Move(Box::new(motion))).is_err() {
        bail!("command queue full");
    }
    servo.run_until(duration + 5.0, |s| {
        s.state() == ServoState::Holding && s.status().q_des == <[f64; 6]>::from(goal)
            || matches!(
                s.state(),
                ServoState::Fault { .. } | ServoState::EmergencyStop
            )
    });
    servo.run_for(0.5);
    handle.collect_garbage();
    finish(
        servo,
        args,
        json!({"goal": <[f64; 6]>::from(goal), "move_duration_s": duration}),
    )
}

/// `puma servo-stats`: run the loop (holding, or a repeated test motion) and report timing.
pub fn servo_stats(
    model: &Model,
    plant: &ArmParams,
    args: &ArmArgs,
    seconds: f64,
    motion: bool,
) -> anyhow::Result<bool> {
    check_seconds(seconds)?;
    let mut servo = start(model, plant, args)?;
    let mut handle = servo.take_handle().expect("handle");
    servo.reset_timing();
    let home = JointVector::from(servo.status().q_des);
    let away = home + JointVector::new(0.3, -0.2, 0.25, 0.3, -0.3, 0.3);
    let ticks = (seconds * args.rate).round() as u64;
    let mut done = 0;
    let mut outbound = true;
    while done < ticks {
        if motion && servo.state() == ServoState::Holding {
            let (from, to) = if outbound { (home, away) } else { (away, home) };
            let here = JointVector::from(servo.status().q_des);
            if (here - from).amax() < 1e-9 {
                let m = JointMove::with_duration(from, to, 1.0);
                let _ = handle.send(Command::Move(Box::new(m)));
                outbound = !outbound;
            }
        }
        if matches!(
            servo.state(),
            ServoState::Fault { .. } | ServoState::EmergencyStop
        ) {
            break;
        }
        let chunk = (ticks - done).min(100);
        servo.run_ticks(chunk);
        done += chunk;
        handle.collect_garbage();
    }
    // After a fault the loop keeps reading and logging until the arm is at rest.
    servo.run_until_settled(SETTLE_TIMEOUT_S);
    let record = servo.last_fault().copied();
    let state = servo.state();
    let rate = args.rate;
    let status = servo.status();
    let (arm, log, timing) = servo.finish()?;
    let io = io_report(&arm);
    let t = timing.summary(rate);
    let ok = !matches!(state, ServoState::Fault { .. } | ServoState::EmergencyStop);
    let fault = match state {
        ServoState::Fault { reason } => Some(reason),
        _ => None,
    };
    if args.json {
        println!(
            "{}",
            json!({
                "fault": fault.map(|f| json!({"name": f.name(), "message": f.to_string(), "detail": f})),
                "rate_hz": t.rate_hz,
                "ticks": t.ticks,
                "deadline_misses": t.deadline_misses,
                "lateness_p50_us": t.lateness_p50_us,
                "lateness_p99_us": t.lateness_p99_us,
                "lateness_max_us": t.lateness_max_us,
                "compute_p99_us": t.compute_p99_us,
                "compute_max_us": t.compute_max_us,
                "max_consecutive_misses": t.max_consecutive_misses,
                "skipped_deadlines": t.skipped_deadlines,
                "realtime": args.realtime,
                "cpu": args.cpu,
                "controller": status.controller,
                "motion": motion,
                "state": state.name(),
                "log_dropped": log.dropped,
                "last_fault": record,
                "log": log,
                "io": io,
            })
        );
    } else {
        println!(
            "{} ticks at {} Hz ({}, {}): deadline misses (> 200 us late) {}, lateness p50 {:.1} us, p99 {:.1} us, max {:.1} us; compute p99 {:.1} us, max {:.1} us; state {}",
            t.ticks,
            t.rate_hz,
            if args.realtime || args.io != IoSelection::Sim { "wall clock" } else { "simulated time" },
            status.controller,
            t.deadline_misses,
            t.lateness_p50_us,
            t.lateness_p99_us,
            t.lateness_max_us,
            t.compute_p99_us,
            t.compute_max_us,
            state.name()
        );
        if let Some(f) = fault {
            println!("fault: {} ({f})", f.name());
        }
        print_run_end(record.as_ref(), &log);
    }
    crate::log_cmd::warn(&log);
    Ok(ok)
}

fn check_seconds(seconds: f64) -> anyhow::Result<()> {
    if !(seconds.is_finite() && seconds > 0.0 && seconds <= 3600.0) {
        bail!("--seconds {seconds}: must be in (0, 3600]");
    }
    Ok(())
}
