//! What happens when vision fails mid-servo: the target occluded, the camera frozen on one
//! frame, the camera silent. Each time the visual servo must stop the arm through a controlled
//! stop and never command motion from data older than 100 ms (the controller's limit); the
//! arm ends holding, at rest, a short way from where the loss was declared.

use puma_experiment::experiment::ExperimentOptions;
use puma_experiment::vision_bench::CameraFault;
use puma_experiment::visual::{self, desired_camera_from_tag};
use puma_vision::{
    InteractionChoice, Interval, VisualLaw, VisualServoController, VisualServoSettings,
};

#[test]
fn a_lost_target_a_frozen_camera_and_a_silent_one_each_stop_the_arm() {
    let options = ExperimentOptions::new(std::env::temp_dir().join("puma-vision-faults"));
    let mut setup = visual::set_up(&options, None).unwrap();
    let q_start = visual::start_joints(&setup, &setup.nominal_mount.clone()).unwrap();
    let nominal = setup.bench.camera.spec().camera;
    let mount = setup.nominal_mount;
    for fault in ["target-occluded", "camera-freeze", "camera-drop"] {
        let bench = &mut setup.bench;
        bench.move_to(q_start, 2.5).unwrap();
        bench.idle(0.3).unwrap();
        let at = bench.now_s() + 1.0;
        match fault {
            "target-occluded" => bench.scene.occlusions.push(Interval {
                from_s: at,
                until_s: at + 5.0,
            }),
            "camera-freeze" => bench.camera_fault = Some(CameraFault::Freeze { from_s: at }),
            _ => bench.camera_fault = Some(CameraFault::Drop { from_s: at }),
        }
        let controller = VisualServoController::new(
            nominal,
            &bench.tag.clone(),
            desired_camera_from_tag(),
            VisualLaw::Ibvs(InteractionChoice::Mean),
            mount,
            VisualServoSettings::default(),
        )
        .unwrap();
        let start = bench.now_s();
        let run = visual::servo_run(bench, fault, controller, 10.0).unwrap();
        let m = &run.metrics;
        println!(
            "{fault}: ended {}, lost {:?} s after the fault, data at most {:.3} s old, moved {:?} m after, {}",
            m.ended,
            m.lost_at_s.map(|t| t - (at - start)),
            m.max_data_age_s,
            m.travel_after_lost_m,
            m.final_state
        );
        assert_eq!(m.ended, "target-lost", "{fault}: {m:?}");
        let after = m.lost_at_s.unwrap() - (at - start);
        // The last fresh frame was exposed just before the fault: the loss is declared when
        // its data turns 100 ms old, less than 100 ms after the fault (frames 33 ms apart).
        assert!(
            (0.0..=0.1).contains(&after),
            "{fault}: lost {after} s after the fault"
        );
        assert!(
            m.max_data_age_s <= 0.1,
            "{fault}: streamed on {} s old data",
            m.max_data_age_s
        );
        assert_eq!(m.final_state, "holding", "{fault}");
        // Stopping from at most the controller's 0.15 m/s under the stream's deceleration.
        let travel = m.travel_after_lost_m.unwrap();
        assert!(travel < 0.03, "{fault}: {travel} m after the loss");
        assert!(!m.converged);
        // Clear the fault for the next case.
        bench.scene.occlusions.clear();
        bench.camera_fault = None;
    }
}
