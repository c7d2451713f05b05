//! An arm's I/O card and a wrist force/torque sensor read as one device: what a lab with a
//! real card and a real sensor (two drivers, two devices) hands the servo loop.
//!
//! The loop reads everything in one [`ArmIo::read_inputs`] per tick; [`WithWrenchSensor`]
//! reads the card, then the sensor, and puts the sensor's sample into
//! [`RawInputs::wrench`]. A sensor error is not an arm I/O failure: it is reported in
//! [`RawInputs::wrench_device_error`] for the supervisor to judge (a force-controlled motion
//! stops, a position-controlled one goes on).

use crate::io::{ArmIo, CycleClock, IoError, RawInputs, RawOutputs};
use crate::wrench::WrenchSensor;

/// An arm's I/O and a wrist sensor, read as one device.
#[derive(Debug)]
pub struct WithWrenchSensor<A, S> {
    /// The arm's I/O card.
    pub arm: A,
    /// The wrist sensor.
    pub sensor: S,
}

impl<A, S> WithWrenchSensor<A, S> {
    /// The arm's card and the sensor together.
    pub fn new(arm: A, sensor: S) -> Self {
        Self { arm, sensor }
    }
}

impl<A: ArmIo, S: WrenchSensor> ArmIo for WithWrenchSensor<A, S> {
    fn read_inputs(&mut self) -> Result<RawInputs, IoError> {
        let mut inputs = self.arm.read_inputs()?;
        match self.sensor.read_wrench() {
            Ok(raw) => {
                inputs.wrench = Some(raw);
                inputs.wrench_device_error = false;
            }
            Err(_) => {
                inputs.wrench = None;
                inputs.wrench_device_error = true;
            }
        }
        Ok(inputs)
    }

    fn write_outputs(&mut self, outputs: &RawOutputs) -> Result<(), IoError> {
        self.arm.write_outputs(outputs)
    }

    fn reset_fault(&mut self) -> Result<(), IoError> {
        self.arm.reset_fault()
    }
}

impl<A: CycleClock, S> CycleClock for WithWrenchSensor<A, S> {
    fn now_ns(&self) -> u64 {
        self.arm.now_ns()
    }

    fn wait_until(&mut self, deadline_ns: u64) {
        self.arm.wait_until(deadline_ns)
    }

    fn wall_instant(&self, deadline_ns: u64) -> Option<std::time::Instant> {
        self.arm.wall_instant(deadline_ns)
    }

    fn plant_waits_for_loop(&self) -> bool {
        self.arm.plant_waits_for_loop()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wrench::RawWrench;

    struct Card(u64);
    impl ArmIo for Card {
        fn read_inputs(&mut self) -> Result<RawInputs, IoError> {
            self.0 += 1;
            Ok(RawInputs {
                timestamp_ns: self.0,
                ..RawInputs::default()
            })
        }
        fn write_outputs(&mut self, _: &RawOutputs) -> Result<(), IoError> {
            Ok(())
        }
    }

    struct Gauge(Option<RawWrench>);
    impl WrenchSensor for Gauge {
        fn read_wrench(&mut self) -> Result<RawWrench, IoError> {
            self.0.ok_or(IoError::Device("gauge".into()))
        }
    }

    #[test]
    fn the_sample_rides_with_the_card_inputs_and_an_error_is_flagged() {
        let sample = RawWrench {
            timestamp_ns: 7,
            sequence: 3,
            counts: [1, 2, 3, 4, 5, 6],
            saturated: [false; 6],
        };
        let mut rig = WithWrenchSensor::new(Card(0), Gauge(Some(sample)));
        let inputs = rig.read_inputs().unwrap();
        assert_eq!(inputs.timestamp_ns, 1);
        assert_eq!(inputs.wrench, Some(sample));
        assert!(!inputs.wrench_device_error);
        rig.sensor.0 = None;
        let inputs = rig.read_inputs().unwrap();
        assert_eq!(inputs.wrench, None);
        assert!(inputs.wrench_device_error);
    }
}
