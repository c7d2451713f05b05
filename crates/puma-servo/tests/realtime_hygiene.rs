//! The tick never touches the heap: a counting allocator (counting only on this thread)
//! watches ticks of holding, moving and teleoperation streaming, with logging on.

mod common;

use common::*;
use puma_model::JointVector;
use puma_servo::{Command, ServoConfig, ServoState};
use puma_traj::JointMove;

#[global_allocator]
static ALLOCATOR: puma_testkit::CountingAllocator = puma_testkit::CountingAllocator;

use puma_testkit::heap_operations_during;

#[test]
fn ticks_do_not_allocate_or_free() {
    let dir = std::env::temp_dir().join(format!("puma-rt-hygiene-{}", std::process::id()));
    let config = ServoConfig {
        log: puma_servo::LogFiles {
            mcap: Some(dir.join("run.mcap")),
            csv: None,
            ..Default::default()
        },
        ..ServoConfig::default()
    };
    let mut s = calibrated(21, &[], config);
    let mut h = s.take_handle().unwrap();
    s.run_ticks(10);
    assert!(heap_operations_during(|| drop(std::hint::black_box(vec![0u8; 8]))) > 0);

    // Ticks and the simulated arm's integration between them.
    let holding = heap_operations_during(|| s.run_ticks(500));
    assert_eq!(holding, 0, "holding ticks touched the heap {holding} times");

    let start = JointVector::from(s.status().q_des);
    let goal = start + JointVector::new(0.2, 0.1, -0.1, 0.2, 0.1, -0.2);
    // Built and sent outside the measured ticks, as a real client would.
    h.send(Command::Move(Box::new(JointMove::with_duration(
        start, goal, 1.0,
    ))))
    .ok()
    .unwrap();
    let moving = heap_operations_during(|| s.run_ticks(500));
    assert_eq!(moving, 0, "moving ticks touched the heap {moving} times");
    assert_eq!(s.state(), ServoState::Moving);
    // Finish the move: the loop retires the trajectory to the handle, which frees it here.
    s.run_for(1.0);
    h.collect_garbage();
    assert_eq!(s.state(), ServoState::Holding);

    // Teleoperation: the inverse Jacobian (a fixed-size SVD), the limit shaping and the
    // dead-man, tick by tick; the status snapshot a publisher copies out each tick.
    h.stream([0.02, 0.0, 0.0, 0.0, 0.0, 0.0]);
    h.send(Command::StartStream).ok().unwrap();
    s.run_ticks(1);
    assert_eq!(s.state(), ServoState::Streaming);
    let streaming = heap_operations_during(|| {
        for _ in 0..50 {
            s.run_ticks(10);
            std::hint::black_box(s.status());
        }
    });
    assert_eq!(
        streaming, 0,
        "streaming ticks touched the heap {streaming} times"
    );
    std::fs::remove_dir_all(&dir).ok();
}
