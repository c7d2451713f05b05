//! One tick's I/O through the card over loopback UDP: `read_inputs` (the read datagram and its
//! reply) plus `write_outputs` (the write datagram), the driver against the emulator, timed one
//! by one: p50, p99 and max over 20 000 ticks at 1 kHz (a benchmark, not a test:
//! `cargo bench -p puma-mesa-emu --bench round_trip`). Pin it with `taskset` for the figure a
//! loop on its own core would see.

use puma_hw::{ArmIo, IoConfig, RawOutputs};
use puma_mesa::driver::MesaArm;
use puma_mesa::wiring::Wiring;
use puma_mesa_emu::{Emulator, LinkFaults};
use puma_sim::{SimOptions, SimulatedArm};
use std::time::{Duration, Instant};

fn main() {
    let ticks: usize = std::env::var("TICKS")
        .ok()
        .and_then(|t| t.parse().ok())
        .unwrap_or(20_000);
    let arm = SimulatedArm::new(SimOptions::default());
    let emulator = Emulator::start(
        "127.0.0.1:0".parse().unwrap(),
        arm,
        Wiring::sample(),
        LinkFaults::default(),
    )
    .expect("the emulator starts");
    let mut driver = MesaArm::connect(emulator.address(), Wiring::sample(), &IoConfig::puma560())
        .expect("the driver connects");
    let outputs = RawOutputs::SAFE;
    let mut us = Vec::with_capacity(ticks);
    let start = Instant::now();
    for k in 0..ticks {
        let t = Instant::now();
        driver.read_inputs().expect("a reply");
        driver.write_outputs(&outputs).expect("sent");
        us.push(t.elapsed().as_secs_f64() * 1e6);
        let next = start + Duration::from_millis(k as u64 + 1);
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    us.sort_by(f64::total_cmp);
    let at = |q: f64| us[((us.len() - 1) as f64 * q) as usize];
    let stats = driver.link_stats();
    println!(
        "{{\"ticks\": {ticks}, \"round_trip_p50_us\": {:.1}, \"round_trip_p99_us\": {:.1}, \"round_trip_max_us\": {:.1}, \"lost_replies\": {}, \"stale_replies\": {}, \"lost_writes\": {}}}",
        at(0.5),
        at(0.99),
        us[us.len() - 1],
        stats.lost_replies,
        stats.stale_replies,
        stats.lost_writes
    );
}
