//! The real driver (`puma_mesa::driver::MesaArm`) against the emulated card over real UDP on
//! loopback: discovery, every signal both ways, the index latch, the watchdog's bite and its
//! reset, lost and reordered packets, firmware that lacks what the arm needs.

use puma_hw::{ArmIo, IoConfig, IoError, RawOutputs};
use puma_mesa::driver::{MesaArm, StartError};
use puma_mesa::hostmot2::gtag;
use puma_mesa::idrom::{DiscoveryError, Idrom};
use puma_mesa::wiring::Wiring;
use puma_mesa_emu::{Emulator, LinkFaults};
use puma_sim::{FaultKind, SimOptions, SimulatedArm};
use std::time::{Duration, Instant};

fn arm() -> SimulatedArm {
    SimulatedArm::new(SimOptions {
        seed: 7,
        initial_q: Some([0.1, -0.6, 0.4, 0.2, -0.3, 0.5].into()),
        ..SimOptions::default()
    })
}

/// The sample wiring with a watchdog and reply timeout that a test machine's stalls (tests run
/// in parallel on shared cores) do not reach: behaviour is tested here, timing in the benchmark.
fn wiring() -> Wiring {
    let mut w = Wiring::sample();
    w.card.watchdog_timeout_ms = 100.0;
    w.card.reply_timeout_us = 20_000;
    w
}

fn start(faults: LinkFaults) -> (Emulator, MesaArm) {
    let emulator =
        Emulator::start("127.0.0.1:0".parse().unwrap(), arm(), wiring(), faults).unwrap();
    let driver = MesaArm::connect(emulator.address(), wiring(), &IoConfig::puma560()).unwrap();
    (emulator, driver)
}

/// Ticks at about 1 kHz for `seconds`: read, then write `outputs`.
fn run(
    driver: &mut MesaArm,
    outputs: &RawOutputs,
    seconds: f64,
) -> Vec<Result<puma_hw::RawInputs, IoError>> {
    let start = Instant::now();
    let mut results = Vec::new();
    let mut next = start;
    while start.elapsed().as_secs_f64() < seconds {
        results.push(driver.read_inputs());
        driver.write_outputs(outputs).unwrap();
        next += Duration::from_millis(1);
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    results
}

fn wait_for(
    emulator: &Emulator,
    what: &str,
    mut done: impl FnMut(&puma_mesa_emu::EmulatorStatus) -> bool,
) {
    let deadline = Instant::now() + Duration::from_secs(10);
    while !done(&emulator.status()) {
        assert!(
            Instant::now() < deadline,
            "{what}: not within 10 s: {:?}",
            emulator.status()
        );
        std::thread::sleep(Duration::from_millis(2));
    }
}

#[test]
fn the_driver_finds_the_card_and_reads_every_signal_the_arm_gives() {
    let (emulator, mut driver) = start(LinkFaults::default());
    let layout = *driver.layout();
    assert_eq!(
        (
            layout.encoders.instances,
            layout.pwmgen.instances,
            layout.ssr_outputs
        ),
        (6, 6, 6)
    );
    assert_eq!(driver.remote_serial(), puma_mesa_emu::remote::SERIAL);
    let inputs = run(&mut driver, &RawOutputs::SAFE, 0.05)
        .pop()
        .unwrap()
        .unwrap();
    let truth = emulator.status().arm_inputs;
    let io = puma_hw::Conversion::new(&IoConfig::puma560());
    for j in 0..6 {
        // The counters are the arm's, bit for bit (the arm is at rest, brakes on).
        assert_eq!(
            inputs.encoder_counts[j],
            truth.encoder_counts[j],
            "joint {}",
            j + 1
        );
        // The pots through the divider and the 7I73's 12 bits: within 2 mV (3.3 V / 4095 / 0.32 =
        // 2.5 mV per 7I73 code, against the arm's ADC of 2.44 mV per code).
        let (got, want) = (
            io.adc_to_volts(inputs.pot_adc[j]),
            io.adc_to_volts(truth.pot_adc[j]),
        );
        assert!(
            (got - want).abs() <= 0.0051,
            "joint {} pot {got} V, the arm's {want} V",
            j + 1
        );
        assert!(!inputs.amplifier_fault[j]);
    }
    assert!(inputs.arm_power_on && !inputs.estop_pressed);
    let stats = driver.link_stats();
    assert_eq!(
        (stats.lost_replies, stats.lost_writes, stats.bad_replies),
        (0, 0, 0),
        "{stats:?}"
    );
    assert_eq!(emulator.status().malformed, 0);
}

#[test]
fn analog_outputs_enables_and_relays_reach_the_arm_exactly() {
    let (emulator, mut driver) = start(LinkFaults::default());
    let outputs = RawOutputs {
        dac_codes: [-2048, -1, 0, 1, 777, 2047],
        amplifiers_enabled: true,
        brakes_released: false,
        clear_index_latch: [false; 6],
    };
    run(&mut driver, &outputs, 0.02);
    wait_for(&emulator, "the codes at the arm", |s| {
        s.arm_outputs.dac_codes == outputs.dac_codes
    });
    let s = emulator.status();
    assert!(s.arm_outputs.amplifiers_enabled && !s.arm_outputs.brakes_released);
    assert_eq!(s.pins.enabled, [true; 6]);
    assert_eq!(s.pins.analog_v[4], 777.0 / 204.8);
    // Amplifiers off: the enables drop and the supply relay opens; brakes released alone.
    let off = RawOutputs {
        brakes_released: true,
        ..RawOutputs::SAFE
    };
    run(&mut driver, &off, 0.02);
    wait_for(&emulator, "the enables off", |s| {
        !s.arm_outputs.amplifiers_enabled && s.arm_outputs.brakes_released
    });
    let s = emulator.status();
    assert_eq!(s.pins.enabled, [false; 6]);
    assert!(s.pins.relays[0] && !s.pins.relays[1]);
}

#[test]
fn the_card_watchdog_bites_when_the_loop_stalls_and_only_a_reset_clears_it() {
    let (emulator, mut driver) = start(LinkFaults::default());
    let on = RawOutputs {
        amplifiers_enabled: true,
        brakes_released: true,
        ..RawOutputs::SAFE
    };
    for r in run(&mut driver, &on, 0.05) {
        r.unwrap();
    }
    assert!(emulator.status().arm_outputs.amplifiers_enabled);
    // The loop stalls: 400 ms without a packet, four times the timeout.
    std::thread::sleep(Duration::from_millis(400));
    let s = emulator.status();
    assert!(s.pins.watchdog_bitten && s.bites == 1, "{s:?}");
    assert!(
        !s.arm_outputs.amplifiers_enabled && !s.arm_outputs.brakes_released,
        "the card dropped the enables: {s:?}"
    );
    // Every read says so until the reset (the inputs themselves still read); writes change
    // nothing at the pins.
    assert!(driver.read_inputs().unwrap().card_watchdog_bitten);
    driver.write_outputs(&on).unwrap();
    let inputs = driver.read_inputs().unwrap();
    assert!(inputs.card_watchdog_bitten && inputs.arm_power_on);
    std::thread::sleep(Duration::from_millis(5));
    assert!(!emulator.status().arm_outputs.amplifiers_enabled);
    driver.reset_fault().unwrap();
    for r in run(&mut driver, &on, 0.05) {
        r.unwrap();
    }
    wait_for(&emulator, "the enables back", |s| {
        s.arm_outputs.amplifiers_enabled
    });
    assert_eq!(emulator.status().bites, 1);
}

#[test]
fn an_index_pulse_is_latched_once_and_rearmed_on_request() {
    let (emulator, mut driver) = start(LinkFaults::default());
    // Joint 6 driven slowly with the brakes off until its index passes (the wrist's index
    // spacing is a few degrees).
    let drive = RawOutputs {
        dac_codes: [0, 0, 0, 0, 0, 150],
        amplifiers_enabled: true,
        brakes_released: true,
        clear_index_latch: [true; 6],
    };
    run(&mut driver, &drive, 0.003);
    let drive = RawOutputs {
        clear_index_latch: [false; 6],
        ..drive
    };
    let start = Instant::now();
    let latched = loop {
        let inputs = run(&mut driver, &drive, 0.01).pop().unwrap().unwrap();
        if inputs.index_latched[5] {
            break inputs;
        }
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "no index on joint 6"
        );
    };
    // The driver's latch is the arm's: same count.
    wait_for(&emulator, "the arm's latch", |s| {
        s.arm_inputs.index_latched[5]
    });
    assert_eq!(
        latched.index_latch_counts[5] & 0xFFFF,
        emulator.status().arm_inputs.index_latch_counts[5] & 0xFFFF
    );
    // It stays latched, the same count, until cleared.
    let later = run(&mut driver, &RawOutputs::SAFE, 0.02)
        .pop()
        .unwrap()
        .unwrap();
    assert!(later.index_latched[5]);
    assert_eq!(later.index_latch_counts[5], latched.index_latch_counts[5]);
    let clear = RawOutputs {
        clear_index_latch: [false, false, false, false, false, true],
        ..RawOutputs::SAFE
    };
    run(&mut driver, &clear, 0.002);
    let after = run(&mut driver, &RawOutputs::SAFE, 0.02)
        .pop()
        .unwrap()
        .unwrap();
    assert!(
        !after.index_latched[5],
        "re-armed, the arm at rest: no new index"
    );
}

#[test]
fn lost_and_reordered_packets_are_counted_and_consecutive_losses_are_a_named_fault() {
    // Every third reply lost, every fifth held back behind the next: never three in a row.
    let (emulator, mut driver) = start(LinkFaults::default());
    emulator.set_link_faults(LinkFaults {
        drop_reply_every: Some(3),
        swap_reply_every: Some(5),
        ..LinkFaults::default()
    });
    let results: Vec<_> = (0..150)
        .map(|_| {
            let r = driver.read_inputs();
            driver.write_outputs(&RawOutputs::SAFE).unwrap();
            r
        })
        .collect();
    assert!(
        results.iter().all(|r| r.is_ok()),
        "{:?}",
        results.iter().find(|r| r.is_err())
    );
    let stats = driver.link_stats();
    let s = emulator.status();
    // Every lost reply was counted lost (a held one too: it comes after its tick gave up).
    assert!(
        s.replies_dropped >= 40 && stats.lost_replies >= s.replies_dropped,
        "{stats:?} {s:?}"
    );
    assert!(
        stats.stale_replies > 0,
        "reordered replies discarded: {stats:?}"
    );
    drop(driver);
    drop(emulator);

    // Every request lost from some point on: the third tick in a row is io-link-lost.
    let (emulator, mut driver) = start(LinkFaults::default());
    emulator.set_link_faults(LinkFaults {
        drop_request_every: Some(1),
        ..LinkFaults::default()
    });
    std::thread::sleep(Duration::from_millis(5));
    let results: Vec<_> = (0..3).map(|_| driver.read_inputs()).collect();
    assert!(results[0].is_ok() && results[1].is_ok(), "{results:?}");
    assert_eq!(
        results[2],
        Err(IoError::LinkLost {
            consecutive: 3,
            limit: 3
        })
    );
    assert_eq!(
        results[2].clone().unwrap_err().to_string(),
        "I/O link lost: 3 consecutive ticks without the card's answer (limit 3)"
    );
    drop(emulator);
}

#[test]
fn faults_of_the_arm_come_through_the_card() {
    let mut a = arm();
    a.inject_now(FaultKind::AmpFault, Some(3));
    a.inject_now(FaultKind::Estop, None);
    let emulator = Emulator::start(
        "127.0.0.1:0".parse().unwrap(),
        a,
        wiring(),
        LinkFaults::default(),
    )
    .unwrap();
    let mut driver = MesaArm::connect(emulator.address(), wiring(), &IoConfig::puma560()).unwrap();
    let inputs = run(&mut driver, &RawOutputs::SAFE, 0.02)
        .pop()
        .unwrap()
        .unwrap();
    assert_eq!(
        inputs.amplifier_fault,
        [false, false, true, false, false, false]
    );
    assert!(inputs.estop_pressed);
}

#[test]
fn a_card_without_what_the_arm_needs_is_refused_at_start_with_the_reason() {
    let serve = |idrom: Idrom| {
        let e = Emulator::start_with(
            "127.0.0.1:0".parse().unwrap(),
            arm(),
            wiring(),
            LinkFaults::default(),
            Some(idrom),
        )
        .unwrap();
        let r = MesaArm::connect(e.address(), wiring(), &IoConfig::puma560());
        drop(e);
        r.err().expect("refused")
    };
    let mut four = Idrom::stock_7i97t();
    four.modules
        .iter_mut()
        .find(|m| m.gtag == gtag::PWMGEN)
        .unwrap()
        .instances = 4;
    let e = serve(four);
    assert!(
        matches!(
            e,
            StartError::Discovery {
                reason: DiscoveryError::Missing {
                    function: "pwmgen",
                    needed: 6,
                    found: 4
                },
                ..
            }
        ),
        "{e}"
    );
    assert!(
        e.to_string()
            .ends_with("the firmware has 4 pwmgen instance(s), the arm needs 6"),
        "{e}"
    );
    let mut no_watchdog = Idrom::stock_7i97t();
    no_watchdog.modules.retain(|m| m.gtag != gtag::WATCHDOG);
    assert!(serve(no_watchdog)
        .to_string()
        .contains("0 watchdog instance(s)"));
    let mut bad_type = Idrom::stock_7i97t();
    bad_type.header.idrom_type = 9;
    assert!(serve(bad_type).to_string().contains("IDROM type 9"));
    // Nobody there at all.
    let nobody = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let address = nobody.local_addr().unwrap();
    drop(nobody);
    let e = MesaArm::connect(address, wiring(), &IoConfig::puma560())
        .err()
        .unwrap();
    assert!(e.to_string().contains("did not answer"), "{e}");
}
