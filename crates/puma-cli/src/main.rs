//! # puma: the openpuma command line
//!
//! The top of the seed paper's Figure 2 stack as a user sees it: one binary whose subcommands
//! query the model (`puma model`, `puma poses`), calibrate and drive the simulated arm
//! (`puma calibrate`, `hold`, `jog`, `servo-stats`), plan and run the paper's experiment
//! (`puma plan`, `experiment`), serve the arm on the network (`puma serve`, `puma node
//! control|planner|task`) and time it all (`puma bench`).

use std::io::{self, IsTerminal};
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context};
use clap::{Parser, Subcommand};
use puma_experiment::experiment;
use puma_model::{ArmParams, Model};

mod bench;
mod bridges;
mod calibrate_cmd;
mod camera_node;
mod export_cmd;
mod history_cmd;
mod inputs_cmd;
mod log_cmd;
mod model_cmd;
mod plant_args;
mod poses_cmd;
mod serve_cmd;
mod servo_cmd;
mod web_cmd;

#[derive(Parser, Debug)]
#[command(
    name = "puma",
    version,
    about = "openpuma: an open control architecture for the PUMA 560"
)]
struct Cli {
    /// The controllers' (and the servo loop's) model: `puma560` (standard DH, the reference
    /// set, default), `akb` (Armstrong-Khatib-Burdick 1986, modified DH, the seed paper's) or
    /// the path of a TOML file with the same schema. Joint angles in and out are in its
    /// convention; Cartesian poses given to move the arm are in the reference set's frames.
    #[arg(
        long,
        global = true,
        default_value = "puma560",
        value_name = "NAME|FILE"
    )]
    params: String,

    /// The simulated arm (the plant) of the commands that run it: a parameter set as for
    /// --params, default the reference set `puma560`. With --params akb, the paper's model
    /// runs on an arm that is not exactly AKB, as the paper's did.
    #[arg(
        long,
        global = true,
        default_value = "puma560",
        value_name = "NAME|FILE"
    )]
    plant_params: String,

    /// Leave the motor rotor inertia Jm*G^2 out of inertia, rnea and fdyn.
    #[arg(long, global = true)]
    no_motor_inertia: bool,

    #[command(subcommand)]
    command: Command,
}

/// A scenario's result: its metrics as one JSON object with `--json`, else its table and
/// where its files went.
fn report(
    json: bool,
    metrics: &impl serde::Serialize,
    markdown: &str,
    files: &[PathBuf],
    out: &std::path::Path,
    started: std::time::Instant,
) -> anyhow::Result<()> {
    if json {
        println!("{}", serde_json::to_string(metrics)?);
    } else {
        print!("{markdown}");
        println!(
            "\n{} files in {} ({:.1} s)",
            files.len(),
            out.display(),
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// The scenarios of `puma experiment`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Scenario {
    /// The seed paper's Table 2 with every controller.
    Paper,
    /// Force control on the pad and the hard table.
    Force,
    /// Vision: hand-eye calibration, IBVS and PBVS, tracking a moving tag.
    VisualServo,
    /// The coordinator learning which controller and speed meet a requirement, against fixed
    /// choices and an oracle from exhaustive trials.
    Learn,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Answer model queries: JSON lines on stdin, one JSON line per input line on stdout.
    Model {
        /// What to compute for each input line.
        #[arg(value_enum)]
        query: model_cmd::Query,
    },
    /// Write the model (`--params`) as URDF or MJCF, generated from the parameter set: links
    /// with their inertia, joints `joint1`..`joint6` with limits, damping and friction, simple
    /// shapes, the `flange` frame (URDF link, MJCF site).
    Export {
        /// `urdf` or `mjcf`.
        #[arg(value_enum)]
        format: export_cmd::Format,
        /// Write into this file instead of stdout.
        #[arg(long, value_name = "FILE")]
        out: Option<PathBuf>,
    },
    /// Forward and inverse kinematics and gravity torques of the named poses (qr, qz, qn, qs).
    Poses {
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Run the VAL-II power-on calibration (potentiometers and index pulses) on the arm (`--io`;
    /// the simulated one by default).
    Calibrate {
        /// Seed of the simulated arm's power-on state.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Inject a simulator fault: `<fault>[:<joint>][@<seconds>]`, e.g. pot-open:2 or
        /// estop@1.5. Faults: encoder-stuck, encoder-jump, pot-open, amp-fault, dac-stuck,
        /// power-loss, estop, collision, index-missing. Repeatable.
        #[arg(long, value_name = "FAULT", value_parser = parse_fault)]
        inject: Vec<puma_sim::FaultSpec>,
        /// Calibrate one joint at a time instead of all together.
        #[arg(long)]
        sequential: bool,
        /// Joints to calibrate, e.g. 1,2,3 (default all).
        #[arg(long, value_delimiter = ',')]
        joints: Vec<usize>,
        /// Pace the simulation to the wall clock.
        #[arg(long)]
        realtime: bool,
        #[arg(long, default_value = "sim", value_parser = parse_io, help = IO_HELP)]
        io: puma_experiment::arm::IoSelection,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// The seed paper's experiment on the simulated arm: Table 2 with every controller, figures
    /// in the paper's format, logs, and metrics (metrics.json, metrics.md).
    Experiment {
        /// `paper` (default): Table 2 with every controller; `force`: force control with the
        /// probe on the wrist sensor, impedance and hybrid control on the rubber pad and the
        /// hard table (guarded approach, press, slide, hold, retract), at 1 kHz; `visual-servo`:
        /// hand-eye calibration, IBVS, PBVS and tracking with the flange camera; `learn`: moves
        /// to seeded random goals with a requirement, the coordinator choosing controller and
        /// speed, against every alternative's exhaustive trials (the fixed choices and the
        /// oracle), at 1 kHz, the history in DIR/history.sqlite.
        #[arg(long, value_enum, default_value = "paper")]
        scenario: Scenario,
        /// Tasks of each run of `--scenario learn`.
        #[arg(long, value_name = "N", default_value_t = puma_experiment::learn::DEFAULT_TRIALS,
              value_parser = clap::value_parser!(usize))]
        trials: usize,
        /// Knot file (TOML or JSON); default the paper's Table 2.
        #[arg(long, value_name = "FILE")]
        knots: Option<PathBuf>,
        /// Servo rate (Hz); the paper's 200 by default.
        #[arg(long, default_value_t = 200.0)]
        rate: f64,
        /// Output folder.
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Power-on seed of the simulated arm.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Scale every mass and inertia of the simulated arm (model mismatch), e.g. 1.1.
        #[arg(long, default_value_t = 1.0)]
        inertia_scale: f64,
        /// Scale every joint friction of the simulated arm (viscous, Coulomb and static alike),
        /// not the controllers' model (model mismatch), e.g. 1.2; between 0.1 and 10.
        #[arg(long, value_name = "S", default_value_t = 1.0,
              value_parser = plant_args::parse_friction_scale)]
        friction_scale: f64,
        /// A payload at the flange of the simulated arm, not in the controllers' model (model
        /// mismatch): its mass (0-10 kg) and optionally its centre of mass in the flange frame
        /// (m, each coordinate within 0.5; default the flange's origin), e.g. 1 or 1@0,0,0.1.
        // `--payload-kg KG`, its former name, still works (hidden): a point mass at the origin.
        #[arg(long, value_name = "KG[@X,Y,Z]", alias = "payload-kg",
              value_parser = plant_args::parse_payload)]
        payload: Option<puma_model::Payload>,
        /// Controllers to run (comma-separated); default all, the paper's pd and ct first.
        #[arg(long, value_delimiter = ',')]
        controllers: Vec<String>,
        /// Inject a simulator fault into every controller's run,
        /// `<fault>[:<joint>][@<seconds>]` (seconds of simulated time since power-on; with seed
        /// 1 at 200 Hz calibration ends at 2.2 s and Table 2 runs from 7.6 to 18.6 s); see
        /// `puma calibrate --help`.
        /// A run that faults is named in the output and metrics, the others still run, and
        /// the exit status is 1. With `--scenario visual-servo` also the vision faults
        /// `camera-freeze@T`, `camera-drop@T`, `target-occluded@T[:D]` (D s, default 1).
        /// Repeatable.
        #[arg(long, value_name = "FAULT", value_parser = parse_injection)]
        inject: Vec<Injection>,
        /// Skip the figures.
        #[arg(long)]
        no_figures: bool,
        /// Print metrics.json on stdout instead of the table.
        #[arg(long)]
        json: bool,
        /// The arm each run drives: `sim` (the simulated arm, in simulated time),
        /// `mesa-emulator[,wiring=FILE]` (the Mesa 7I97T emulated on loopback with the simulated
        /// arm behind it: the real driver over UDP, in wall time) or `mesa:ADDRESS[,wiring=FILE]`
        /// (a card). The paper's scenario only.
        #[arg(long, default_value = "sim", value_parser = parse_io)]
        io: puma_experiment::arm::IoSelection,
    },
    /// Plan and validate a knot file (TOML or JSON), print it in joint space and write the
    /// desired-trajectory figure.
    Plan {
        /// The knot file.
        file: PathBuf,
        /// Folder for the figure.
        #[arg(long, value_name = "DIR", default_value = "out/plan")]
        out: PathBuf,
        /// Print one JSON object.
        #[arg(long)]
        json: bool,
    },
    /// Read the arm's inputs with its outputs held safe (amplifiers off, brakes on) and print
    /// them five times a second: counters, potentiometers, index latches, amplifier faults,
    /// arm power, e-stop. For commissioning a card (docs/hardware.md).
    Inputs {
        #[command(flatten)]
        args: inputs_cmd::InputsArgs,
    },
    /// Calibrate the arm (`--io`: the simulated one by default), then hold it where it is.
    Hold {
        #[command(flatten)]
        arm: servo_cmd::ArmArgs,
        /// How long to hold (s).
        #[arg(long, default_value_t = 2.0)]
        seconds: f64,
    },
    /// Calibrate the arm (`--io`), then step one joint or the flange, within limits.
    Jog {
        #[command(flatten)]
        arm: servo_cmd::ArmArgs,
        /// Joint to step (1..6), with --step in degrees.
        #[arg(long, conflicts_with = "axis")]
        joint: Option<usize>,
        /// Flange axis to step in the base frame (the reference set's, whatever --params): x,
        /// y, z (with --step in mm) or rx, ry, rz (with --step in degrees).
        #[arg(long)]
        axis: Option<String>,
        /// Step size (degrees for joints and rotations, mm for translations).
        #[arg(long, allow_hyphen_values = true)]
        step: f64,
        /// Fraction of the half speed and acceleration limits to move at.
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
    },
    /// Run the servo loop on the arm (`--io`) and report its timing.
    ServoStats {
        #[command(flatten)]
        arm: servo_cmd::ArmArgs,
        /// How long to run after calibration (s).
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
        /// Follow a repeated test motion instead of holding.
        #[arg(long)]
        motion: bool,
    },
    /// Serve the arm on the network: the control, planning and task nodes in one process on the
    /// simulated arm (peer-to-peer, no router), listening on tcp/127.0.0.1:7447 by default.
    Serve {
        #[command(flatten)]
        net: serve_cmd::NetArgs,
        // Boxed: the arm's options are most of the command's size.
        #[command(flatten)]
        control: Box<serve_cmd::ControlArgs>,
        #[command(flatten)]
        bridges: bridges::BridgeArgs,
        #[command(flatten)]
        web: web_cmd::ServeWebArgs,
        #[command(flatten)]
        history: history_cmd::HistoryArgs,
    },
    /// The evaluation history the task node keeps: every finished task, filtered by task,
    /// controller, time and success, as a table, JSON lines or CSV.
    History {
        #[command(flatten)]
        query: history_cmd::HistoryQuery,
    },
    /// Run one network node on its own (for a network of PCs).
    Node {
        #[command(subcommand)]
        node: NodeCommand,
    },
    /// Time the model routines in-process (median ns per call over random inputs).
    Bench {
        /// Print one JSON object `{"fk_ns": ..., ...}` instead of a table.
        #[arg(long)]
        json: bool,
        /// A few calls per routine only (checks that the command works; the figures mean
        /// little).
        #[arg(long)]
        quick: bool,
    },
    /// Read tick logs back: export to CSV, or summarise (records, missing ticks, bytes).
    Log {
        #[command(subcommand)]
        command: log_cmd::LogCommand,
    },
}

#[derive(Subcommand, Debug)]
enum NodeCommand {
    /// The control node: servo loop, safety supervisor and the (simulated) arm; publishes
    /// state and events, answers `puma/<arm>/control`, follows `puma/<arm>/teleop`.
    Control {
        #[command(flatten)]
        net: serve_cmd::NetArgs,
        // Boxed: the arm's options are most of the command's size.
        #[command(flatten)]
        control: Box<serve_cmd::ControlArgs>,
    },
    /// The planning node: answers `puma/<arm>/task/plan`.
    Planner {
        #[command(flatten)]
        net: serve_cmd::NetArgs,
    },
    /// The task node: answers `puma/<arm>/task/<name>`, commanding a control node over the
    /// network.
    Task {
        #[command(flatten)]
        net: serve_cmd::NetArgs,
        /// Also answer task/plan (when no planning node runs).
        #[arg(long)]
        serve_plan: bool,
        /// The tool on the control node's arm (`probe` or a tool file), as its `--tool`: the
        /// contact tasks plan at its tool centre point and `identify-tool` needs its sensor.
        #[arg(long, value_name = "NAME|FILE")]
        tool: Option<String>,
        #[command(flatten)]
        history: history_cmd::HistoryArgs,
    },
    /// A camera node ("sensor PC"): simulated cameras picturing the arm from its published
    /// state, or the detector on a folder of image files; publishes detections every frame on
    /// `puma/<arm>/sensors/camera/<name>/detections` and images on `.../image`.
    Camera {
        #[command(flatten)]
        net: serve_cmd::NetArgs,
        #[command(flatten)]
        camera: serve_cmd::CameraArgs,
    },
    /// The bridges on a PC of their own: ROS 2 (`--ros2`), Foxglove (`--foxglove`); each a
    /// Zenoh client of the arm's nodes like any other.
    Bridge {
        #[command(flatten)]
        net: serve_cmd::NetArgs,
        #[command(flatten)]
        bridges: bridges::BridgeArgs,
    },
    /// The operator's web page on a PC of its own: a Zenoh client of the arm's nodes (its own
    /// credentials in --zenoh-config), serving http://ADDR/.
    Web {
        #[command(flatten)]
        net: serve_cmd::NetArgs,
        #[command(flatten)]
        web: web_cmd::WebNodeArgs,
    },
}

fn load_model(cli: &Cli) -> anyhow::Result<Model> {
    let params = puma_experiment::setup::load_params(&cli.params, "--params")?;
    let mut model =
        Model::from_params(params).with_context(|| format!("--params {}", cli.params))?;
    model.set_motor_inertia(!cli.no_motor_inertia);
    Ok(model)
}

/// The plant's parameter set, checked as a model (a PUMA-class arm) before anything runs.
fn load_plant(cli: &Cli) -> anyhow::Result<ArmParams> {
    let params = puma_experiment::setup::load_params(&cli.plant_params, "--plant-params")?;
    Model::from_params(params.clone())
        .with_context(|| format!("--plant-params {}", cli.plant_params))?;
    Ok(params)
}

fn run(cli: Cli) -> anyhow::Result<ExitCode> {
    let model = load_model(&cli)?;
    let plant = load_plant(&cli)?;
    match cli.command {
        Command::Model { query } => {
            let stdin = io::stdin();
            if stdin.is_terminal() && query != model_cmd::Query::Params {
                eprintln!("puma model: reading JSON lines from stdin (Ctrl-D to end)");
            }
            let failures = model_cmd::run(&model, query, stdin.lock(), io::stdout().lock())?;
            if failures > 0 {
                eprintln!("puma model: {failures} line(s) failed");
                return Ok(ExitCode::from(1));
            }
        }
        // The files hold the whole model whatever --no-motor-inertia says: the rotor armature
        // is its own element in MJCF and has none in URDF.
        Command::Export { format, out } => export_cmd::run(&model, format, out.as_deref())?,
        Command::Poses { json } => poses_cmd::run(&model, json)?,
        Command::Calibrate {
            seed,
            inject,
            sequential,
            joints,
            realtime,
            io,
            json,
        } => {
            let ok = calibrate_cmd::run(
                &model,
                &plant,
                &calibrate_cmd::CalibrateArgs {
                    seed,
                    faults: inject,
                    sequential,
                    joints,
                    realtime,
                    io,
                    json,
                },
            )?;
            if !ok {
                return Ok(ExitCode::from(1));
            }
        }
        Command::Experiment {
            scenario,
            trials,
            knots,
            rate,
            out,
            seed,
            inertia_scale,
            friction_scale,
            payload,
            controllers,
            inject,
            no_figures,
            json,
            io: io_selection,
        } => {
            if !(inertia_scale.is_finite() && inertia_scale > 0.1 && inertia_scale < 10.0) {
                bail!("--inertia-scale {inertia_scale}: must be between 0.1 and 10");
            }
            let options = experiment::ExperimentOptions {
                rate_hz: rate,
                knots,
                out: out.unwrap_or_else(experiment::default_out),
                seed,
                inertia_scale,
                friction_scale,
                // A massless payload is none.
                payload: payload.filter(|p| p.mass_kg > 0.0),
                plant: plant.clone(),
                controllers: if controllers.is_empty() {
                    experiment::CONTROLLERS
                        .iter()
                        .map(|s| s.to_string())
                        .collect()
                } else {
                    controllers
                },
                faults: split_injections(&inject).0,
                vision_faults: split_injections(&inject).1,
                figures: !no_figures,
                progress: !json && io::stderr().is_terminal(),
                io: io_selection,
            };
            if scenario != Scenario::Paper && options.io != puma_experiment::arm::IoSelection::Sim {
                bail!("--io {:?}: only the paper's scenario runs on another arm than the simulated one", options.io);
            }
            if scenario != Scenario::VisualServo && !options.vision_faults.is_empty() {
                bail!(
                    "--inject {:?}: only --scenario visual-servo has cameras",
                    options.vision_faults[0]
                );
            }
            let started = std::time::Instant::now();
            if scenario == Scenario::VisualServo {
                let run = puma_experiment::visual::run(&options)?;
                let files =
                    puma_experiment::visual::write_files(&options.out, &run, options.figures)?;
                report(
                    json,
                    &run.metrics,
                    &puma_experiment::visual::markdown(&run.metrics),
                    &files,
                    &options.out,
                    started,
                )?;
                let m = &run.metrics;
                if !(m.ibvs.converged && m.pbvs.converged) {
                    eprintln!("puma experiment: a visual-servo run did not converge");
                    return Ok(ExitCode::from(1));
                }
                return Ok(ExitCode::SUCCESS);
            }
            if scenario != Scenario::Learn && trials != puma_experiment::learn::DEFAULT_TRIALS {
                bail!("--trials {trials}: only --scenario learn has trials");
            }
            if scenario == Scenario::Learn {
                if !(1..=10_000).contains(&trials) {
                    bail!("--trials {trials}: must be between 1 and 10000");
                }
                let (metrics, files) = puma_experiment::learn::run(&model, &options, trials)?;
                report(
                    json,
                    &metrics,
                    &puma_experiment::learn::markdown(&metrics),
                    &files,
                    &options.out,
                    started,
                )?;
                return Ok(ExitCode::SUCCESS);
            }
            if scenario == Scenario::Force {
                let (metrics, files) = puma_experiment::force::run(&model, &options)?;
                report(
                    json,
                    &metrics,
                    &puma_experiment::force::markdown(&metrics),
                    &files,
                    &options.out,
                    started,
                )?;
                let failed = metrics.failed();
                if !failed.is_empty() {
                    eprintln!(
                        "puma experiment: {} of {} force runs did not finish holding: {}",
                        failed.len(),
                        metrics.runs.len(),
                        failed.join(", ")
                    );
                    return Ok(ExitCode::from(1));
                }
                return Ok(ExitCode::SUCCESS);
            }
            let (metrics, files) =
                experiment::run::<puma_control::AnyController>(&model, &options)?;
            report(
                json,
                &metrics,
                &experiment::markdown(&metrics),
                &files,
                &options.out,
                started,
            )?;
            let faulted = metrics.faulted();
            if !faulted.is_empty() {
                eprintln!(
                    "puma experiment: {} of {} runs faulted: {}",
                    faulted.len(),
                    metrics.controllers.len(),
                    faulted.join(", ")
                );
                return Ok(ExitCode::from(1));
            }
        }
        Command::Plan { file, out, json } => {
            if !experiment::plan_only(&model, &file, &out, json)? {
                return Ok(ExitCode::from(1));
            }
        }
        Command::Inputs { args } => {
            if !inputs_cmd::inputs(&model, &plant, &args)? {
                return Ok(ExitCode::from(1));
            }
        }
        Command::Hold { arm, seconds } => {
            if !servo_cmd::hold(&model, &plant, &arm, seconds)? {
                return Ok(ExitCode::from(1));
            }
        }
        Command::Jog {
            arm,
            joint,
            axis,
            step,
            speed,
        } => {
            let jog = match (joint, axis.as_deref()) {
                (Some(j), None) => servo_cmd::Jog::Joint {
                    joint: j,
                    step_rad: step.to_radians(),
                },
                (None, Some(a)) => {
                    let (axis, value) = match a {
                        "x" => (0, step * 1e-3),
                        "y" => (1, step * 1e-3),
                        "z" => (2, step * 1e-3),
                        "rx" => (3, step.to_radians()),
                        "ry" => (4, step.to_radians()),
                        "rz" => (5, step.to_radians()),
                        other => bail!("--axis {other}: expected x, y, z, rx, ry or rz"),
                    };
                    servo_cmd::Jog::Cartesian { axis, step: value }
                }
                _ => bail!("give exactly one of --joint N or --axis x|y|z|rx|ry|rz"),
            };
            if !step.is_finite() {
                bail!("--step {step}: must be a finite number");
            }
            if !servo_cmd::jog(&model, &plant, &arm, jog, speed)? {
                return Ok(ExitCode::from(1));
            }
        }
        Command::ServoStats {
            arm,
            seconds,
            motion,
        } => {
            if !servo_cmd::servo_stats(&model, &plant, &arm, seconds, motion)? {
                return Ok(ExitCode::from(1));
            }
        }
        Command::Serve {
            net,
            control,
            bridges,
            web,
            history,
        } => serve_cmd::serve(&model, &plant, &net, &control, &bridges, &web, &history)?,
        Command::History { query } => history_cmd::run(&query)?,
        Command::Node { node } => match node {
            NodeCommand::Control { net, control } => {
                serve_cmd::control_node(&model, &plant, &net, &control)?
            }
            NodeCommand::Planner { net } => serve_cmd::planner_node(&model, &net)?,
            NodeCommand::Task {
                net,
                serve_plan,
                tool,
                history,
            } => serve_cmd::task_node(&model, &net, serve_plan, tool.as_deref(), &history)?,
            NodeCommand::Camera { net, camera } => serve_cmd::camera_node(&plant, &net, &camera)?,
            NodeCommand::Bridge { net, bridges } => serve_cmd::bridge_node(&model, &net, &bridges)?,
            NodeCommand::Web { net, web } => serve_cmd::web_node(&model, &net, &web)?,
        },
        Command::Bench { json, quick } => {
            let effort = if quick {
                bench::Effort::QUICK
            } else {
                bench::Effort::FULL
            };
            let timings = bench::run(&model, &plant, effort);
            if json {
                println!("{}", bench::to_json(&timings));
            } else {
                print!("{}", bench::to_table(&timings));
            }
        }
        Command::Log { command } => log_cmd::run(&command)?,
    }
    Ok(ExitCode::SUCCESS)
}

/// `--io`'s help, on every command that drives the arm.
pub(crate) const IO_HELP: &str = "Which arm: `sim` (the simulated arm, default), `mesa:ADDRESS[,wiring=FILE]` (a Mesa 7I97T at that IP address, wired as the file says; the sample wiring without one) or `mesa-emulator[,wiring=FILE]` (the card emulated on loopback with the simulated arm behind it: the real driver over UDP)";

pub(crate) fn parse_io(text: &str) -> Result<puma_experiment::arm::IoSelection, String> {
    text.parse()
}

pub(crate) fn parse_fault(text: &str) -> Result<puma_sim::FaultSpec, String> {
    text.parse()
        .map_err(|e: puma_sim::FaultParseError| e.to_string())
}

/// A fault to inject on a command that runs vision too: the arm's, or the cameras' and the
/// scene's.
#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Injection {
    /// Into the simulated arm.
    Arm(puma_sim::FaultSpec),
    /// Into the simulated cameras or the scene.
    Vision(puma_vision::VisionFault),
}

/// `--inject` of the commands with cameras: a vision fault by its name, else an arm fault.
pub(crate) fn parse_injection(text: &str) -> Result<Injection, String> {
    match puma_vision::parse_vision_fault(text) {
        Some(parsed) => parsed.map(Injection::Vision),
        None => parse_fault(text).map(Injection::Arm),
    }
}

/// The arm's faults and the vision faults of `injections`.
pub(crate) fn split_injections(
    injections: &[Injection],
) -> (Vec<puma_sim::FaultSpec>, Vec<puma_vision::VisionFault>) {
    let mut arm = Vec::new();
    let mut vision = Vec::new();
    for i in injections {
        match i {
            Injection::Arm(f) => arm.push(*f),
            Injection::Vision(f) => vision.push(*f),
        }
    }
    (arm, vision)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("puma: error: {e:#}");
            ExitCode::from(2)
        }
    }
}
