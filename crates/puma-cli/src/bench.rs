//! `puma bench`: in-process timing of the hot routines, so users can compare machines and
//! peers without a Rust toolchain. Each figure is the median over batches of the mean time per
//! call, on random inputs within the joint limits (fixed seed).

use std::hint::black_box;
use std::time::Instant;

use puma_model::{ArmParams, JointVector, Model, NamedPose};
use rand::{Rng, SeedableRng};
use serde_json::{json, Value};

const INPUTS: usize = 512;

/// How long to measure.
#[derive(Debug, Clone, Copy)]
pub struct Effort {
    /// Number of timed batches (the median is taken over these).
    pub batches: usize,
    /// Calls per batch.
    pub calls_per_batch: usize,
}

impl Effort {
    /// The default: 101 batches of 2000 calls (about two seconds in all).
    pub const FULL: Effort = Effort {
        batches: 101,
        calls_per_batch: 2000,
    };
    /// A smoke run for tests: 3 batches of 50 calls.
    pub const QUICK: Effort = Effort {
        batches: 3,
        calls_per_batch: 50,
    };
}

/// One timed routine.
pub struct Timing {
    /// Key in the JSON output, e.g. `fk_ns`.
    pub key: &'static str,
    /// What was timed, for the table.
    pub what: &'static str,
    /// Median nanoseconds per call.
    pub median_ns: f64,
}

fn median_ns_per_call(effort: Effort, mut call: impl FnMut(usize)) -> f64 {
    // Warm up caches and branch predictors.
    for i in 0..effort.calls_per_batch {
        call(i % INPUTS);
    }
    let mut per_call = Vec::with_capacity(effort.batches);
    for _ in 0..effort.batches {
        let start = Instant::now();
        for i in 0..effort.calls_per_batch {
            call(i % INPUTS);
        }
        per_call.push(start.elapsed().as_secs_f64() * 1e9 / effort.calls_per_batch as f64);
    }
    per_call.sort_by(f64::total_cmp);
    per_call[effort.batches / 2]
}

/// Times every model routine.
pub fn run(model: &Model, plant: &ArmParams, effort: Effort) -> Vec<Timing> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(560);
    let q: Vec<JointVector> = (0..INPUTS)
        .map(|_| {
            JointVector::from_fn(|i, _| {
                rng.gen_range(model.lower_limits()[i]..model.upper_limits()[i])
            })
        })
        .collect();
    let qd: Vec<JointVector> = (0..INPUTS)
        .map(|_| JointVector::from_fn(|_, _| rng.gen_range(-2.0..2.0)))
        .collect();
    let qdd: Vec<JointVector> = (0..INPUTS)
        .map(|_| JointVector::from_fn(|_, _| rng.gen_range(-5.0..5.0)))
        .collect();
    let poses: Vec<_> = q.iter().map(|q| model.fk(q)).collect();

    let mut out = Vec::new();
    let mut time = |key, what, f: &mut dyn FnMut(usize)| {
        out.push(Timing {
            key,
            what,
            median_ns: median_ns_per_call(effort, f),
        })
    };
    time("fk_ns", "forward kinematics (flange pose)", &mut |i| {
        black_box(model.fk(black_box(&q[i])));
    });
    time("jacobian_ns", "geometric Jacobian, base frame", &mut |i| {
        black_box(model.jacobian(black_box(&q[i])));
    });
    time("ik_ns", "analytic IK, all 8 branches + limits", &mut |i| {
        let _ = black_box(model.ik(black_box(&poses[i])));
    });
    time("rnea_ns", "inverse dynamics (RNEA)", &mut |i| {
        black_box(model.rnea(black_box(&q[i]), &qd[i], &qdd[i]));
    });
    time("inertia_ns", "inertia matrix (CRBA)", &mut |i| {
        black_box(model.inertia(black_box(&q[i])));
    });
    time("gravity_ns", "gravity vector", &mut |i| {
        black_box(model.gravity(black_box(&q[i])));
    });
    time("coriolis_ns", "Coriolis/centrifugal C(q,qd)qd", &mut |i| {
        black_box(model.coriolis(black_box(&q[i]), &qd[i]));
    });
    time(
        "fdyn_ns",
        "forward dynamics (inertia matrix and bias, LDL^T)",
        &mut |i| {
            let _ = black_box(model.forward_dynamics(black_box(&q[i]), &qd[i], &qdd[i]));
        },
    );
    time(
        "fdyn_aba_ns",
        "forward dynamics (articulated-body algorithm)",
        &mut |i| {
            black_box(model.forward_dynamics_aba(black_box(&q[i]), &qd[i], &qdd[i]));
        },
    );
    for (key, what, name) in [
        ("pd_tick_ns", "servo tick with the paper's PD", "pd"),
        (
            "ct_tick_ns",
            "servo tick with the paper's computed torque",
            "ct",
        ),
        (
            "ct_full_tick_ns",
            "servo tick with full computed torque",
            "ct-full",
        ),
    ] {
        out.push(Timing {
            key,
            what,
            median_ns: servo_tick_ns(model, plant, name, effort, false),
        });
    }
    out.push(Timing {
        key: "stream_tick_ns",
        what: "servo tick teleoperating (inverse Jacobian, limits, dead-man), ct-full",
        median_ns: servo_tick_ns(model, plant, "ct-full", effort, true),
    });
    out.push(Timing {
        key: "state_json_ns",
        what: "one state message for the network: status to JSON",
        median_ns: state_json_ns(model, plant, effort),
    });
    out.push(Timing {
        key: "sim_step_ns",
        what: "plant sub-step (friction, backlash, motors)",
        median_ns: sim_step_ns(plant, effort),
    });
    let (render, detect, capture) = vision_ns(effort);
    out.push(Timing {
        key: "render_ns",
        what: "camera frame 640x480, one tag at 0.4 m",
        median_ns: render,
    });
    out.push(Timing {
        key: "detect_ns",
        what: "AprilTag detection in that frame",
        median_ns: detect,
    });
    out.push(Timing {
        key: "camera_frame_ns",
        what: "the simulated hand camera's whole frame: render, vignetting, noise",
        median_ns: capture,
    });
    out
}

/// Rendering and detecting one frame of the nominal camera with a tag36h11 tag (80 mm) at
/// 0.4 m, turned and tilted, and the simulated hand camera's whole frame (render, vignetting,
/// noise) looking down at the default tag from 0.4 m: medians over frames (each a millisecond
/// or more, so fewer calls than the model routines').
fn vision_ns(effort: Effort) -> (f64, f64, f64) {
    use puma_vision::{
        AprilTag, CameraSpec, GrayImage, PinholeCamera, Renderer, Shading, SimulatedCamera,
        TagDetector, VisualScene,
    };
    let frames = Effort {
        batches: effort.batches.min(21),
        calls_per_batch: (effort.calls_per_batch / 400).max(2),
    };
    let camera = PinholeCamera::nominal();
    let (Ok(renderer), Ok(mut detector), Ok(tag)) = (
        Renderer::new(camera),
        TagDetector::new(camera.width, camera.height),
        AprilTag::tag36h11(7, 0.08),
    ) else {
        return (f64::NAN, f64::NAN, f64::NAN);
    };
    let pose = puma_model::Pose::from_parts(
        nalgebra::Translation3::new(0.03, -0.02, 0.4),
        nalgebra::Rotation3::from_euler_angles(0.2, -0.15, 0.6),
    );
    let mut frame = GrayImage::filled(camera.width, camera.height, 0);
    let shading = Shading::default();
    let render = median_ns_per_call(frames, |_| {
        renderer.render(&tag, &pose, &shading, &mut frame)
    });
    let detect = median_ns_per_call(frames, |_| {
        std::hint::black_box(detector.detect(&frame).map(|d| d.len()).unwrap_or(0));
    });
    let scene = VisualScene::default_table();
    let Ok(mut camera) = SimulatedCamera::new(CameraSpec::hand(1)) else {
        return (render, detect, f64::NAN);
    };
    let look_down = puma_model::Pose::from_parts(
        nalgebra::Translation3::new(0.0, 0.0, 0.4),
        nalgebra::Rotation3::identity(),
    );
    let flange =
        scene.tags[0].base_from_tag * look_down.inverse() * camera.true_mount().pose().inverse();
    let mut k = 0;
    let capture = median_ns_per_call(frames, |_| {
        k += 1;
        std::hint::black_box(
            camera
                .capture(k, &scene, |_| Some(flange))
                .map(|f| f.frame)
                .ok(),
        );
    });
    (render, detect, capture)
}

/// One whole servo tick on a calibrated simulated arm following a slow move: read the I/O,
/// extend the counters, filter velocities, sample the trajectory, run the supervisor (limits,
/// potentiometer cross-check, momentum-observer collision check), the controller, the DAC
/// conversion and the log push. The simulated plant is not advanced between the timed ticks.
/// With `streaming`, the tick follows a teleoperation stream instead (a fresh command written
/// before each tick, as a network node does).
fn servo_tick_ns(
    model: &Model,
    plant: &ArmParams,
    controller: &str,
    effort: Effort,
    streaming: bool,
) -> f64 {
    use puma_servo::{Command, ServoConfig, ServoLoop};
    let nominal = Model::from_params(plant.clone())
        .expect("plant parameters checked at start")
        .named_pose(NamedPose::Nominal);
    let arm = puma_experiment::setup::simulated_arm(
        plant,
        puma_sim::SimOptions {
            initial_q: Some(nominal),
            ..Default::default()
        },
    )
    .expect("plant parameters checked at start");
    let controller = puma_control::AnyController::by_name(controller).expect("known controller");
    let mut servo = ServoLoop::new(
        arm,
        model.clone(),
        &puma_experiment::setup::loop_io(model).expect("the model's own convention"),
        controller,
        ServoConfig::default(),
    )
    .expect("servo loop");
    servo.calibrate(Default::default()).expect("calibration");
    let mut handle = servo.take_handle().expect("handle");
    if streaming {
        let twist = [1e-4, 0.0, 0.0, 0.0, 0.0, 0.0];
        handle.stream(twist);
        let _ = handle.send(Command::StartStream);
        servo.run_ticks(1);
        assert_eq!(servo.state(), puma_servo::ServoState::Streaming);
        return median_ns_per_call(effort, |_| {
            handle.stream(twist);
            servo.tick_only()
        });
    }
    let here = JointVector::from(servo.status().q_des);
    let there = here + JointVector::repeat(0.01);
    let _ = handle.send(Command::Move(Box::new(
        puma_traj::JointMove::with_duration(here, there, 1000.0),
    )));
    servo.run_ticks(1);
    median_ns_per_call(effort, |_| servo.tick_only())
}

/// What the control node does for each state message: the loop's status to the published JSON.
fn state_json_ns(model: &Model, plant: &ArmParams, effort: Effort) -> f64 {
    let arm = puma_experiment::setup::simulated_arm(plant, puma_sim::SimOptions::default())
        .expect("plant parameters checked at start");
    let servo = puma_servo::ServoLoop::new(
        arm,
        model.clone(),
        &puma_experiment::setup::loop_io(model).expect("the model's own convention"),
        puma_control::AnyController::by_name("pd").expect("known"),
        puma_servo::ServoConfig::default(),
    )
    .expect("servo loop");
    let status = servo.status();
    median_ns_per_call(effort, |_| {
        let state = puma_tasks::wire::ArmState::from_status(black_box(&status));
        black_box(serde_json::to_string(&state).expect("serialisable"));
    })
}

/// One plant sub-step of the simulated arm in motion: joints slipping with friction, wrist gears
/// in and out of their backlash, current servos active. The state is reset to a fresh random
/// moving state before each batch (outside the timing) so the arm never settles or hits a stop.
fn sim_step_ns(plant_params: &ArmParams, effort: Effort) -> f64 {
    use puma_sim::{Drive, Plant, PlantConfig, PlantState};
    let model =
        Model::from_params(plant_params.clone()).expect("plant parameters checked at start");
    let io = puma_experiment::setup::loop_io(&model).expect("the plant's own convention");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(561);
    let mut plant = Plant::new(
        model.clone(),
        &io,
        PlantConfig::reference(),
        model.named_pose(NamedPose::Nominal),
    );
    let mut per_call = Vec::with_capacity(effort.batches);
    let fresh = |rng: &mut rand_chacha::ChaCha8Rng, plant: &mut Plant| {
        let q = JointVector::from_fn(|i, _| {
            rng.gen_range(model.lower_limits()[i] + 0.5..model.upper_limits()[i] - 0.5)
        });
        let qd = JointVector::from_fn(|_, _| rng.gen_range(-0.5..0.5));
        plant.set_state(PlantState {
            q,
            qd,
            rotor_q: q,
            rotor_qd: qd,
            current_a: [0.5; 6],
            time_s: 0.0,
        });
        Drive {
            current_command_a: std::array::from_fn(|_| rng.gen_range(-2.0..2.0)),
            amplifier_on: [true; 6],
            brakes_applied: false,
            external_torque_nm: [0.0; 6],
            obstacle_nm: [0.0; 6],
        }
    };
    for batch in 0..effort.batches + 1 {
        let drive = fresh(&mut rng, &mut plant);
        let start = Instant::now();
        for _ in 0..effort.calls_per_batch {
            plant.step(black_box(&drive));
        }
        let ns = start.elapsed().as_secs_f64() * 1e9 / effort.calls_per_batch as f64;
        if batch > 0 {
            per_call.push(ns);
        }
    }
    per_call.sort_by(f64::total_cmp);
    per_call[effort.batches / 2]
}

/// The timings as one JSON object `{"fk_ns": ..., ...}`.
pub fn to_json(timings: &[Timing]) -> Value {
    let mut map = serde_json::Map::new();
    for t in timings {
        map.insert(
            t.key.to_string(),
            json!((t.median_ns * 10.0).round() / 10.0),
        );
    }
    Value::Object(map)
}

/// The timings as an aligned text table.
pub fn to_table(timings: &[Timing]) -> String {
    let mut s = String::from("routine                                      median ns/call\n");
    for t in timings {
        s.push_str(&format!("{:<44} {:>10.1}\n", t.what, t.median_ns));
    }
    s
}
