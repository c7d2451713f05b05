//! Teleoperation streaming (dead-man, limits, singularity), the commanding node's heartbeat,
//! calibration by command, the per-motion figures against the log, and the loop on its own
//! thread with its status published through the triple buffer.

#![allow(clippy::needless_range_loop)]

use crate::common;
use common::*;
use puma_hw::N_JOINTS;
use puma_model::{JointVector, Model};
use puma_servo::{
    Command, LogFiles, Rejection, ServoConfig, ServoState, ServoThread, StopCause, StreamVelocity,
    ThreadOptions,
};
use puma_traj::JointMove;

#[test]
fn a_stream_moves_the_tool_as_commanded_and_the_dead_man_stops_it() {
    let mut s = calibrated(11, &[], ServoConfig::default());
    let mut h = s.take_handle().unwrap();
    let model = Model::puma560();
    // First to a well-conditioned pose (elbow bent, wrist away from its singularity).
    let q0 = JointVector::from(s.status().q_des);
    let good = JointVector::new(0.1, 0.9, -2.6, 0.2, 0.8, 0.1);
    h.send(Command::Move(Box::new(JointMove::with_duration(
        q0, good, 2.0,
    ))))
    .ok()
    .unwrap();
    assert!(s.run_until(4.0, |s| s.status().state == ServoState::Holding));
    let start_q = JointVector::from(s.status().q_des);
    let twist_x = nalgebra::Vector6::new(0.05, 0.0, 0.0, 0.0, 0.0, 0.0);
    let conditioning = model.joint_velocities(
        &start_q,
        &twist_x,
        puma_model::TwistFrame::Base,
        Default::default(),
    );
    assert!(conditioning.sigma_min > 0.1, "{conditioning:?}");
    let start_p = model.fk(&start_q).translation.vector;
    // 5 cm/s along +x in base axes, for 1 s, a fresh command every 10 ms.
    let twist = [0.05, 0.0, 0.0, 0.0, 0.0, 0.0];
    h.stream(twist);
    h.send(Command::StartStream).ok().unwrap();
    for _ in 0..100 {
        h.stream(twist);
        s.run_for(0.01);
        assert_eq!(s.status().state, ServoState::Streaming);
    }
    let moved_q = JointVector::from(s.status().q_des);
    let moved = model.fk(&moved_q).translation.vector - start_p;
    // The setpoint ramps up at the stream's acceleration limit, so a little under 5 cm.
    assert!(moved.x > 0.04 && moved.x < 0.0501, "x moved {}", moved.x);
    assert!(
        moved.y.abs() < 1e-3 && moved.z.abs() < 1e-3,
        "off axis {moved:?}"
    );
    // No fresh command: the dead-man stops the arm within its time plus the deceleration.
    let silent_from = s.status().t_s;
    let stopped = s.run_until(2.0, |s| s.status().state == ServoState::Holding);
    assert!(stopped, "the dead-man did not stop the stream");
    let st = s.status();
    assert!(
        st.t_s - silent_from < 0.1 + 0.5,
        "stopped after {} s",
        st.t_s - silent_from
    );
    assert_eq!(
        st.stop_cause,
        Some(StopCause::DeadmanTimeout { timeout_s: 0.1 })
    );
    assert_eq!(st.motion.stop_cause.unwrap(), "deadman-timeout");
    assert!(!st.motion.active);
    assert!(st.motion.ticks > 1000);
}

#[test]
fn a_joint_jog_moves_that_joint_alone_capped_at_the_stream_speed_and_parks_short_of_its_limit() {
    let config = ServoConfig::default();
    let mut s = calibrated(13, &[], config.clone());
    let mut h = s.take_handle().unwrap();
    s.run_for(0.2);
    let start = s.status().q_des;
    let upper = s.limits().upper_rad;
    let vmax = s.limits().max_velocity_rad_s[1] * config.stream_speed_fraction;
    // Joint 2 asked for 10 rad/s (far over its limit): it runs at the stream's cap, the other
    // joints' setpoints stay where they were.
    let asked = [0.0, 10.0, 0.0, 0.0, 0.0, 0.0];
    h.stream_velocity(StreamVelocity::Joint(asked));
    h.send(Command::StartStream).ok().unwrap();
    let mut peak: f64 = 0.0;
    let mut parked = false;
    let mut previous = start[1];
    for _ in 0..2000 {
        h.stream_velocity(StreamVelocity::Joint(asked));
        s.run_for(0.01);
        let st = s.status();
        // The setpoint's speed over the last 10 ms.
        peak = peak.max((st.q_des[1] - previous).abs() / 0.01);
        previous = st.q_des[1];
        assert_eq!(st.state, ServoState::Streaming, "{:?}", st.state);
        for i in [0, 2, 3, 4, 5] {
            assert_eq!(st.q_des[i], start[i], "joint {} moved", i + 1);
        }
        assert!(st.q_des[1] <= upper[1] - config.stream_limit_margin_rad + 1e-9);
        if (upper[1] - config.stream_limit_margin_rad - st.q_des[1]).abs() < 1e-3 {
            parked = true;
            break;
        }
    }
    assert!(parked, "joint 2 never reached its limit less the margin");
    // The setpoint's speed reached the cap and never exceeded it.
    assert!(
        peak > 0.99 * vmax && peak < vmax * (1.0 + 1e-6),
        "peak {peak}, cap {vmax}"
    );
    // Released: the dead-man ends it, holding.
    assert!(s.run_until(2.0, |s| s.status().state == ServoState::Holding));
    assert_eq!(
        s.status().stop_cause,
        Some(StopCause::DeadmanTimeout {
            timeout_s: config.deadman_s
        })
    );
}

#[test]
fn a_stream_into_a_joint_limit_parks_short_of_it_within_the_speed_limits() {
    let mut s = calibrated(12, &[], ServoConfig::default());
    let mut h = s.take_handle().unwrap();
    s.run_for(0.2);
    let upper = s.limits().upper_rad;
    let lower = s.limits().lower_rad;
    // Turn the whole arm rigidly about base z at 0.5 rad/s (v = w x p at the tool point): joint
    // 1 runs into its upper limit after about 5.4 s; the setpoint must park short of it, and
    // never be non-finite or over speed.
    let model = Model::puma560();
    let rigid_turn = |q: [f64; 6]| {
        let p = model.fk(&JointVector::from(q)).translation.vector;
        [-0.5 * p.y, 0.5 * p.x, 0.0, 0.0, 0.0, 0.5]
    };
    h.stream(rigid_turn(s.status().q_des));
    h.send(Command::StartStream).ok().unwrap();
    let vmax = s.limits().max_velocity_rad_s;
    for _ in 0..700 {
        h.stream(rigid_turn(s.status().q_des));
        s.run_for(0.01);
        let st = s.status();
        assert_eq!(st.state, ServoState::Streaming, "{:?}", st.state);
        for i in 0..N_JOINTS {
            assert!(st.q_des[i].is_finite());
            assert!(
                st.q_des[i] <= upper[i] - 0.05 + 1e-9 && st.q_des[i] >= lower[i] + 0.05 - 1e-9,
                "joint {} at {} outside [{}, {}] less the margin",
                i + 1,
                st.q_des[i],
                lower[i],
                upper[i]
            );
        }
        let qd = JointVector::from(st.qd);
        for i in 0..N_JOINTS {
            assert!(qd[i].abs() < vmax[i], "joint {} speed {}", i + 1, qd[i]);
        }
    }
    let st = s.status();
    // Joint 1 ends parked the margin (0.05 rad) inside its upper limit, at rest.
    let j1 = st.q_des[0];
    assert!(
        (upper[0] - 0.05 - j1).abs() < 1e-3,
        "joint 1 at {j1}, upper limit {}",
        upper[0]
    );
    assert!(st.qd[0].abs() < 0.01);
    h.send(Command::Stop).ok().unwrap();
    assert!(s.run_until(2.0, |s| s.status().state == ServoState::Holding));
    assert_eq!(s.status().stop_cause, Some(StopCause::Requested));
    assert_eq!(s.status().motion.stop_cause.unwrap(), "requested");
}

#[test]
fn a_trajectory_stops_when_the_commanding_node_falls_silent() {
    let config = ServoConfig {
        heartbeat_timeout_s: Some(0.2),
        ..ServoConfig::default()
    };
    let mut s = calibrated(13, &[], config);
    let mut h = s.take_handle().unwrap();
    let beat = h.heartbeat();
    let q0 = JointVector::from(s.status().q_des);
    let goal = q0 + JointVector::new(0.5, 0.0, 0.0, 0.0, 0.0, 0.0);
    h.send(Command::Move(Box::new(JointMove::with_duration(
        q0, goal, 3.0,
    ))))
    .ok()
    .unwrap();
    for _ in 0..50 {
        beat.beat();
        s.run_for(0.02);
    }
    assert_eq!(s.status().state, ServoState::Moving);
    // Silence.
    assert!(s.run_until(2.0, |s| s.status().state == ServoState::Holding));
    let st = s.status();
    assert_eq!(st.motion.stop_cause.unwrap(), "heartbeat-lost");
    match st.stop_cause {
        Some(StopCause::HeartbeatLost { silent_s }) => assert!((0.2..0.21).contains(&silent_s)),
        other => panic!("stop cause {other:?}"),
    }
    // It stopped short of the goal, at rest, still calibrated.
    assert!((goal[0] - st.q_des[0]).abs() > 0.05);
}

#[test]
fn calibration_by_command_and_its_refusals() {
    let mut s = servo(sim(14, &[]), ServoConfig::default());
    let mut h = s.take_handle().unwrap();
    h.send(Command::StartStream).ok().unwrap();
    s.run_ticks(1);
    assert_eq!(s.status().last_rejection, Some(Rejection::NotCalibrated));
    h.send(Command::Calibrate(Box::default())).ok().unwrap();
    // The calibration runs in the loop's ticks, under the supervisor.
    s.run_ticks(1);
    assert_eq!(s.state(), ServoState::Calibrating);
    let mut outcome = None;
    for _ in 0..10_000 {
        s.run_ticks(1);
        if let Some(o) = h.take_calibration() {
            outcome = Some(o);
            break;
        }
    }
    let report = outcome.expect("calibration ran").unwrap();
    assert!(report.all_ok());
    assert_eq!(s.state(), ServoState::Holding);
    // Every joint within a count of the truth.
    let offsets = report.offsets().unwrap();
    let truth = s.arm().true_offsets(&report.encoders.extended());
    for i in 0..N_JOINTS {
        assert!((offsets[i] - truth[i]).abs() <= 1, "joint {}", i + 1);
    }
    let handled = s.status().commands_handled;
    h.send(Command::Calibrate(Box::default())).ok().unwrap();
    s.run_ticks(1);
    let st = s.status();
    assert_eq!(st.commands_handled, handled + 1);
    assert_eq!(st.last_rejection, Some(Rejection::AlreadyCalibrated));
}

#[test]
fn motion_figures_agree_with_the_log() {
    let dir = std::env::temp_dir().join(format!("puma-motion-stats-{}", std::process::id()));
    let config = ServoConfig {
        log: LogFiles {
            mcap: None,
            csv: Some(dir.join("run.csv")),
            ..Default::default()
        },
        ..ServoConfig::default()
    };
    let mut s = calibrated(15, &[], config);
    let mut h = s.take_handle().unwrap();
    s.run_for(0.2);
    let ticks_before = s.status().ticks;
    let q0 = JointVector::from(s.status().q_des);
    let goal = q0 + JointVector::new(0.4, -0.3, 0.3, 0.2, 0.2, -0.2);
    h.send(Command::Move(Box::new(JointMove::with_duration(
        q0, goal, 1.5,
    ))))
    .ok()
    .unwrap();
    assert!(s.run_until(3.0, |s| s.status().state == ServoState::Holding));
    s.run_for(0.1);
    let m = s.status().motion;
    assert_eq!(m.motion_id, 1);
    assert!(!m.active);
    assert_eq!(m.stop_cause, None);
    assert_eq!(s.status().stop_cause, None);
    let limits = *s.limits();
    s.finish().unwrap();
    let rows = puma_servo::log::read_csv_rows(&dir.join("run.csv")).unwrap();
    let header = &rows[0];
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    let (c_state, c_tick) = (col("state"), col("tick"));
    let moving: Vec<&Vec<String>> = rows[1..]
        .iter()
        .filter(|r| r[c_state] == "moving" && r[c_tick].parse::<u64>().unwrap() >= ticks_before)
        .collect();
    assert_eq!(moving.len() as u64, m.ticks);
    let f = |r: &Vec<String>, name: &str| r[col(name)].parse::<f64>().unwrap();
    let dt = 1e-3;
    let mut energy = 0.0;
    for j in 0..N_JOINTS {
        let e = |r: &&Vec<String>| f(r, &format!("error{}", j + 1));
        let t = |r: &&Vec<String>| f(r, &format!("tau{}", j + 1));
        let rms = (moving.iter().map(|r| e(r).powi(2)).sum::<f64>() / moving.len() as f64).sqrt();
        let max = moving.iter().map(|r| e(r).abs()).fold(0.0, f64::max);
        let tmax = moving.iter().map(|r| t(r).abs()).fold(0.0, f64::max);
        assert!(
            (m.rms_error_rad[j] - rms).abs() < 1e-9 * (1.0 + rms),
            "joint {}",
            j + 1
        );
        assert!((m.max_error_rad[j] - max).abs() < 1e-12);
        assert!((m.peak_torque_nm[j] - tmax).abs() < 1e-9);
        let trms = (moving.iter().map(|r| t(r).powi(2)).sum::<f64>() / moving.len() as f64).sqrt();
        assert!((m.rms_torque_nm[j] - trms).abs() < 1e-9 * (1.0 + trms));
        assert!((m.max_torque_fraction[j] - tmax / limits.max_torque_nm[j]).abs() < 1e-9);
        let qmin = moving
            .iter()
            .map(|r| f(r, &format!("q{}", j + 1)))
            .fold(f64::INFINITY, f64::min);
        let qmax = moving
            .iter()
            .map(|r| f(r, &format!("q{}", j + 1)))
            .fold(f64::NEG_INFINITY, f64::max);
        let margin = (qmin - limits.lower_rad[j]).min(limits.upper_rad[j] - qmax);
        assert!((m.min_position_margin_rad.unwrap()[j] - margin).abs() < 1e-9);
    }
    for r in &moving {
        let p: f64 = (0..N_JOINTS)
            .map(|j| f(r, &format!("tau{}", j + 1)) * f(r, &format!("qd{}", j + 1)))
            .sum();
        energy += p.abs() * dt;
    }
    assert!(
        (m.energy_j - energy).abs() < 1e-6 * (1.0 + energy),
        "{} vs {energy}",
        m.energy_j
    );
    assert!(
        m.energy_j > 1.0,
        "a 1.5 s move of the whole arm does work: {}",
        m.energy_j
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_loop_on_its_thread_publishes_status_and_stops_safely_at_shutdown() {
    let s = calibrated(16, &[], ServoConfig::default());
    let (thread, mut h, mut status) = ServoThread::spawn(s, ThreadOptions::default()).unwrap();
    let first = status.read();
    let q0 = JointVector::from(first.q_des);
    let goal = q0 + JointVector::new(0.6, 0.0, 0.0, 0.0, 0.0, 0.0);
    h.send(Command::Move(Box::new(JointMove::with_duration(
        q0, goal, 5.0,
    ))))
    .ok()
    .unwrap();
    let mut last_ticks = 0;
    loop {
        let st = status.read();
        assert!(st.ticks >= last_ticks, "status goes back in time");
        last_ticks = st.ticks;
        if st.state == ServoState::Moving && st.motion.duration_s > 0.5 {
            break;
        }
        std::thread::yield_now();
    }
    let summary = thread.shutdown().unwrap();
    let st = summary.last_status;
    // Shutdown mid-motion: a controlled stop (not a fault), at rest, short of the goal.
    assert_eq!(st.state, ServoState::Holding);
    assert_eq!(st.stop_cause, Some(StopCause::Requested));
    assert_eq!(st.motion.stop_cause.unwrap(), "requested");
    assert!(JointVector::from(st.qd).amax() < 0.05);
    assert!((goal[0] - st.q_des[0]).abs() > 0.05);
    assert_eq!(summary.log.dropped, 0);
}

#[test]
fn a_stream_through_the_wrist_singularity_stays_finite_and_within_limits() {
    let mut s = calibrated(17, &[], ServoConfig::default());
    let mut h = s.take_handle().unwrap();
    let model = Model::puma560();
    let q0 = JointVector::from(s.status().q_des);
    let start = JointVector::new(0.1, 0.9, -2.6, 0.3, 0.25, 0.1);
    h.send(Command::Move(Box::new(JointMove::with_duration(
        q0, start, 2.0,
    ))))
    .ok()
    .unwrap();
    assert!(s.run_until(4.0, |s| s.status().state == ServoState::Holding));
    // The twist that turns joint 5 alone at -0.3 rad/s from here: held fixed, it drives the
    // wrist through q5 = 0, where joints 4 and 6 align and the exact inverse blows up.
    let here = JointVector::from(s.status().q_des);
    let twist = model.jacobian(&here) * JointVector::new(0.0, 0.0, 0.0, 0.0, -0.3, 0.0);
    let twist: [f64; 6] = twist.into();
    h.stream(twist);
    h.send(Command::StartStream).ok().unwrap();
    let vmax = s.limits().max_velocity_rad_s;
    let mut smallest_q5: f64 = 1.0;
    for _ in 0..150 {
        h.stream(twist);
        s.run_for(0.01);
        let st = s.status();
        assert_eq!(st.state, ServoState::Streaming, "{:?}", st.state);
        smallest_q5 = smallest_q5.min(st.q_des[4].abs());
        for i in 0..N_JOINTS {
            assert!(st.q_des[i].is_finite() && st.qd[i].abs() < 0.3 * vmax[i]);
        }
    }
    assert!(
        smallest_q5 < 0.02,
        "the stream did not reach the singularity: {smallest_q5}"
    );
}
