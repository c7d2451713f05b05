//! The record one tick writes: plain data, copied into the ring without allocating. Its field
//! names and types are the log's schema: the MCAP schema, the CSV header and the readers all
//! derive from this struct's `Serialize` implementation (see `columns`), so a field added here
//! appears everywhere.

use puma_hw::N_JOINTS;
use serde::Serialize;

/// One tick, as logged. Plain data: pushing it never allocates.
/// `Default` (zeros, empty names) is the sample the schema is derived from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct TickRecord {
    /// Tick number since the loop started.
    pub tick: u64,
    /// Arm clock time (s).
    pub t_s: f64,
    /// Servo state name.
    pub state: &'static str,
    /// Controller name.
    pub controller: &'static str,
    /// Desired joint angles (rad).
    pub q_des: [f64; N_JOINTS],
    /// Desired joint velocities (rad/s).
    pub qd_des: [f64; N_JOINTS],
    /// Desired joint accelerations (rad/s^2).
    pub qdd_des: [f64; N_JOINTS],
    /// Measured joint angles (rad).
    pub q: [f64; N_JOINTS],
    /// Measured joint velocities (rad/s).
    pub qd: [f64; N_JOINTS],
    /// Measured joint accelerations: the filtered velocity differenced over the tick (rad/s^2).
    pub qdd: [f64; N_JOINTS],
    /// Tracking error q_des - q (rad).
    pub error: [f64; N_JOINTS],
    /// Commanded joint torque after the supervisor's clipping (N m).
    pub tau: [f64; N_JOINTS],
    /// DAC codes written.
    pub dac: [i16; N_JOINTS],
    /// External joint torque estimated by the momentum observer (N m).
    pub external_nm: [f64; N_JOINTS],
    /// Start lateness of this tick (us).
    pub lateness_us: f64,
    /// Compute time of the previous tick (us).
    pub compute_us: f64,
    /// Fault reason when in a fault or stopping for one, else empty.
    pub fault: &'static str,
    /// Every kind of violation the supervisor found this tick, one bit per
    /// `FaultReason::code` (`puma_servo::ViolationSet::bits`; 0: none): the cause and all that
    /// followed it are in the log, tick by tick.
    pub violations: u32,
    /// The wrist sensor's reading in its own frame, before the tare (Fx, Fy, Fz in N; Tx, Ty,
    /// Tz in N m; zeros without a sensor).
    pub wrench_reading: [f64; 6],
    /// The wrench the tool applies to the world: tared, the tool's weight removed, base-frame
    /// axes, moment about the tool centre point (N, N m; zeros without a sensor).
    pub wrench_applied: [f64; 6],
    /// A force target is set (the motion is force-controlled).
    pub force_controlled: bool,
    /// The tool is in contact in a contact phase (a guarded move or a force-controlled phase:
    /// the normal force, low-passed over `puma_servo::CONTACT_FILTER_S`, at or above
    /// `puma_servo::CONTACT_THRESHOLD_N`); a force-controlled phase's losses of contact are
    /// its falls from 1 to 0.
    pub in_contact: bool,
}
