//! `puma inputs`: the arm's inputs read at 1 kHz with its outputs held safe (amplifiers off,
//! brakes on: nothing can move it), printed five times a second. The commissioning tool of a
//! card (`docs/hardware.md`): turn each joint by hand with the brake release and see its
//! counter and potentiometer move, and in which direction; press the e-stop, switch arm power,
//! see the lines change.

use anyhow::bail;
use puma_experiment::arm::{Arm, IoSelection};
use puma_experiment::setup as arm_setup;
use puma_hw::{ArmIo, Conversion, CounterExtender, CycleClock, RawInputs, RawOutputs, N_JOINTS};
use puma_model::{ArmParams, Model};
use puma_sim::{FaultSpec, Pacing, SimOptions};
use serde::Serialize;
use serde_json::json;

/// The command's options.
#[derive(Debug, Clone, clap::Args)]
pub struct InputsArgs {
    /// The arm: `sim`, `mesa:ADDRESS[,wiring=FILE]` or `mesa-emulator[,wiring=FILE]` (as on
    /// every command that drives the arm).
    #[arg(long, default_value = "sim", value_parser = crate::parse_io)]
    pub io: IoSelection,
    /// How long to read (s).
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Seed of the simulated arm's power-on state.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Inject a simulator fault, `<fault>[:<joint>][@<seconds>]` (the simulated arm only).
    #[arg(long, value_name = "FAULT", value_parser = crate::parse_fault)]
    pub inject: Vec<FaultSpec>,
    /// Print one JSON object at the end instead of the lines.
    #[arg(long)]
    pub json: bool,
}

/// One printed sample.
#[derive(Debug, Clone, Serialize)]
struct Sample {
    t_s: f64,
    /// Counts since the start, extended past the counters' wrap.
    counts: [i64; N_JOINTS],
    pot_v: [f64; N_JOINTS],
    /// The joint angle the potentiometer's fit gives (deg).
    pot_deg: [f64; N_JOINTS],
    index_latched: [bool; N_JOINTS],
    amplifier_fault: [bool; N_JOINTS],
    arm_power_on: bool,
    estop_pressed: bool,
    card_watchdog_bitten: bool,
}

/// Reads for `args.seconds`; returns whether every read succeeded.
pub fn inputs(model: &Model, plant: &ArmParams, args: &InputsArgs) -> anyhow::Result<bool> {
    if !(args.seconds.is_finite() && args.seconds > 0.0 && args.seconds <= 3600.0) {
        bail!("--seconds {}: must be in (0, 3600]", args.seconds);
    }
    let io = arm_setup::loop_io(model)?;
    let conversion = Conversion::new(&io);
    let mut arm = Arm::open(
        &args.io,
        plant,
        SimOptions {
            seed: args.seed,
            // The simulated arm in wall time, as a card's.
            pacing: Pacing::WallClock,
            faults: args.inject.clone(),
            ..SimOptions::default()
        },
        &io,
    )?;
    let period_ns = 1_000_000u64;
    let ticks = (args.seconds * 1e3).round() as u64;
    let mut extenders: Option<[CounterExtender; N_JOINTS]> = None;
    let mut start_counts = [0i64; N_JOINTS];
    let mut samples = Vec::new();
    let mut errors = Vec::new();
    let mut deadline = arm.now_ns();
    let origin = deadline;
    let mut last: Option<RawInputs> = None;
    for tick in 0..ticks {
        match arm.read_inputs() {
            Ok(inputs) => {
                let ext = extenders.get_or_insert_with(|| {
                    std::array::from_fn(|j| {
                        CounterExtender::new(io.counter_bits, inputs.encoder_counts[j])
                    })
                });
                let mut counts = [0i64; N_JOINTS];
                for j in 0..N_JOINTS {
                    counts[j] = ext[j].update(inputs.encoder_counts[j]);
                }
                if last.is_none() {
                    start_counts = counts;
                }
                last = Some(inputs);
                if tick % 200 == 0 || tick + 1 == ticks {
                    let t_s = (arm.now_ns() - origin) as f64 * 1e-9;
                    let s = Sample {
                        t_s,
                        counts: std::array::from_fn(|j| counts[j] - start_counts[j]),
                        pot_v: std::array::from_fn(|j| conversion.adc_to_volts(inputs.pot_adc[j])),
                        pot_deg: std::array::from_fn(|j| {
                            conversion.pot_to_rad(j, inputs.pot_adc[j]).to_degrees()
                        }),
                        index_latched: inputs.index_latched,
                        amplifier_fault: inputs.amplifier_fault,
                        arm_power_on: inputs.arm_power_on,
                        estop_pressed: inputs.estop_pressed,
                        card_watchdog_bitten: inputs.card_watchdog_bitten,
                    };
                    if !args.json {
                        print_sample(&s);
                    }
                    samples.push(s);
                }
            }
            Err(e) => {
                let line = format!("t = {:.3} s: {e}", (arm.now_ns() - origin) as f64 * 1e-9);
                if !args.json {
                    eprintln!("puma inputs: {line}");
                }
                errors.push(line);
            }
        }
        // Safe outputs every tick: amplifiers off, brakes on (and the card's watchdog petted).
        if let Err(e) = arm.write_outputs(&RawOutputs::SAFE) {
            errors.push(format!("write: {e}"));
        }
        deadline += period_ns;
        arm.wait_until(deadline);
    }
    let ok = errors.is_empty();
    if args.json {
        // Each joint's travel over the run, in counts and in pot degrees.
        let travel = |f: &dyn Fn(&Sample, usize) -> f64| -> Vec<f64> {
            (0..N_JOINTS)
                .map(|j| {
                    let v: Vec<f64> = samples.iter().map(|s| f(s, j)).collect();
                    v.iter().cloned().fold(f64::MIN, f64::max)
                        - v.iter().cloned().fold(f64::MAX, f64::min)
                })
                .collect()
        };
        let io_report = arm.mesa().map(|m| {
            json!({
                "emulated": m.emulator().is_some(),
                "link": m.driver().link_stats(),
                "remote_failures": m.driver().remote_failures(),
            })
        });
        println!(
            "{}",
            json!({
                "ok": ok,
                "samples": samples,
                "travel_counts": travel(&|s, j| s.counts[j] as f64),
                "travel_pot_deg": travel(&|s, j| s.pot_deg[j]),
                "errors": errors,
                "io": io_report,
            })
        );
    }
    Ok(ok)
}

fn print_sample(s: &Sample) {
    let flags = |v: &[bool; N_JOINTS]| {
        v.iter()
            .map(|&b| if b { '1' } else { '0' })
            .collect::<String>()
    };
    println!(
        "t {:7.2} s  counts {}  pot deg {}  index {}  amp-fault {}  power {}  e-stop {}{}",
        s.t_s,
        s.counts
            .iter()
            .map(|c| format!("{c:7}"))
            .collect::<Vec<_>>()
            .join(" "),
        s.pot_deg
            .iter()
            .map(|d| format!("{d:7.2}"))
            .collect::<Vec<_>>()
            .join(" "),
        flags(&s.index_latched),
        flags(&s.amplifier_fault),
        if s.arm_power_on { "on" } else { "off" },
        if s.estop_pressed {
            "pressed"
        } else {
            "released"
        },
        if s.card_watchdog_bitten {
            "  CARD WATCHDOG BITTEN"
        } else {
            ""
        },
    );
}
