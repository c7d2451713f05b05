//! `puma calibrate`: the VAL-II power-on calibration of the arm (`--io`: the simulated one by
//! default), run in the servo loop under the safety supervisor (as every motion of the arm).

use puma_control::AnyController;
use puma_experiment::arm::{Arm, IoSelection};
use puma_hw::{ArmIo, CalibrationError, CalibrationOptions, Conversion, N_JOINTS};
use puma_model::{ArmParams, JointVector, Model};
use puma_servo::{ServoConfig, ServoLoop};
use puma_sim::{FaultSpec, Pacing, SimOptions};
use serde_json::{json, Value};

use puma_experiment::setup as arm_setup;

/// What `puma calibrate` was asked to do.
pub struct CalibrateArgs {
    /// Power-on state seed.
    pub seed: u64,
    /// Faults to inject.
    pub faults: Vec<FaultSpec>,
    /// One joint at a time.
    pub sequential: bool,
    /// Joints to calibrate (1-based); empty = all.
    pub joints: Vec<usize>,
    /// Pace the simulation to the wall clock.
    pub realtime: bool,
    /// Which arm (`--io`).
    pub io: IoSelection,
    /// JSON output.
    pub json: bool,
}

/// Runs the calibration of `model`'s loop on the arm `--io` names (`plant` where simulated); returns whether every
/// selected joint was calibrated.
pub fn run(model: &Model, plant: &ArmParams, args: &CalibrateArgs) -> anyhow::Result<bool> {
    let loop_io = arm_setup::loop_io(model)?;
    let arm = Arm::open(
        &args.io,
        plant,
        SimOptions {
            seed: args.seed,
            pacing: if args.realtime {
                Pacing::FollowsLoop
            } else {
                Pacing::AsFastAsPossible
            },
            faults: args.faults.clone(),
            ..SimOptions::default()
        },
        &loop_io,
    )?;
    // Where the loop's joint zeros are on the plant, in the plant's joint angles: the offsets a
    // perfect calibration finds are the plant's own (counts at its zeros) moved by the counts
    // of these angles.
    let plant_model = Model::from_params(plant.clone())?;
    let loop_zero_on_plant = plant_model.from_reference(&model.to_reference(&JointVector::zeros()));
    let mut options = CalibrationOptions {
        sequential: args.sequential,
        ..CalibrationOptions::default()
    };
    if !args.joints.is_empty() {
        options.joints = [false; N_JOINTS];
        for &j in &args.joints {
            if !(1..=N_JOINTS).contains(&j) {
                anyhow::bail!("--joints: joint {j} is not in 1..6");
            }
            options.joints[j - 1] = true;
        }
    }
    // The controller takes over only once calibrated; the calibration's own servo (the paper's
    // PD gains) moves the arm until then.
    let mut servo = ServoLoop::new(
        arm,
        model.clone(),
        &loop_io,
        AnyController::by_name("pd-gravity").expect("built-in controller"),
        ServoConfig {
            realtime: args.realtime,
            ..ServoConfig::default()
        },
    )?;
    let outcome = servo.calibrate(options);
    // After a fault the loop follows the arm to rest before the run ends.
    servo.run_until_settled(10.0);
    let (mut arm, _, _) = servo.finish()?;

    let mut rows: Vec<Value> = Vec::new();
    let ok;
    match outcome {
        Ok(report) => {
            // The arm is at rest: its counters now and its truth (behind an emulated card, as of
            // the card's sample for this read) describe the same instant.
            let inputs = arm.read_inputs()?;
            let mut bank = report.encoders.clone();
            let counts_per_rad =
                Conversion::new(&arm_setup::loop_io(&plant_model)?).counts_per_joint_rad;
            let truth = match (bank.update(&inputs.encoder_counts, 1.0), arm.true_counts()) {
                (Ok(ext), Some(true_counts)) => {
                    Some(std::array::from_fn::<i64, N_JOINTS, _>(|i| {
                        // The offset a perfect calibration finds at the plant's zeros, moved to the
                        // loop's.
                        ext[i] - true_counts[i]
                            + (loop_zero_on_plant[i] * counts_per_rad[i]).round() as i64
                    }))
                }
                // A real card: nothing to compare with.
                _ => None,
            };
            ok = report.all_ok();
            for (i, result) in report.joints.iter().enumerate() {
                let Some(result) = result else { continue };
                rows.push(match result {
                    Ok(c) => json!({
                        "joint": i + 1,
                        "pot_estimate_rad": c.pot_estimate_rad,
                        "index": c.index,
                        "offset_counts": c.offset_counts,
                        "error_counts": truth.map(|t| c.offset_counts - t[i]),
                        "time_s": c.time_s,
                        "error": Value::Null,
                    }),
                    Err(e) => refused(i + 1, e),
                });
            }
        }
        Err(e) => {
            ok = false;
            for (i, selected) in options.joints.iter().enumerate() {
                if *selected {
                    rows.push(refused(i + 1, &e));
                }
            }
        }
    }

    if args.json {
        println!("{}", json!({ "ok": ok, "joints": rows }));
        return Ok(ok);
    }
    println!(
        "calibration of {} (seed {}{})",
        match &args.io {
            IoSelection::Sim => "the simulated arm".to_string(),
            IoSelection::MesaEmulator { .. } =>
                "the simulated arm through the emulated 7I97T".into(),
            IoSelection::Mesa { address, .. } => format!("the arm on the 7I97T at {address}"),
        },
        args.seed,
        if args.faults.is_empty() {
            String::new()
        } else {
            format!(
                ", faults: {}",
                args.faults
                    .iter()
                    .map(|f| f.to_string())
                    .collect::<Vec<_>>()
                    .join(" ")
            )
        }
    );
    println!(
        "{:<5} {:>14} {:>6} {:>14} {:>12} {:>8}  result",
        "joint", "pot est [deg]", "index", "offset [cnt]", "error [cnt]", "time [s]"
    );
    for r in &rows {
        let num = |k: &str| r[k].as_f64();
        println!(
            "{:<5} {:>14} {:>6} {:>14} {:>12} {:>8}  {}",
            r["joint"],
            num("pot_estimate_rad").map_or("-".into(), |v| format!("{:.3}", v.to_degrees())),
            r["index"].as_i64().map_or("-".into(), |v| v.to_string()),
            r["offset_counts"]
                .as_i64()
                .map_or("-".into(), |v| v.to_string()),
            r["error_counts"]
                .as_i64()
                .map_or("-".into(), |v| v.to_string()),
            num("time_s").map_or("-".into(), |v| format!("{v:.2}")),
            r["error"].as_str().unwrap_or("calibrated"),
        );
    }
    Ok(ok)
}

fn refused(joint: usize, e: &CalibrationError) -> Value {
    json!({
        "joint": joint,
        "pot_estimate_rad": Value::Null,
        "index": Value::Null,
        "offset_counts": Value::Null,
        "error_counts": Value::Null,
        "time_s": Value::Null,
        "error": e.to_string(),
    })
}
