//! Full computed torque with a momentum-based disturbance observer.

use puma_model::{JointVector, Model};

use crate::friction::FrictionFeedForward;
use crate::momentum::{MomentumObserver, MomentumSample};
use crate::{clamp_torque, ControlInput, Controller, OuterLoopGains};

/// What the controller remembers of its previous output: the output, whether each joint
/// saturated, and the torque that was applied minus the friction feed-forward (N m), which is
/// what the observer's model sees over the next tick.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Previous {
    output: JointVector,
    saturated: [bool; 6],
    torque: JointVector,
}

/// Full computed torque with friction feed-forward plus a disturbance observer that estimates,
/// and adds, the joint torque the model does not explain:
///
/// ```text
/// v     = qdd_des + a1 e + a2 e_dot
/// tau   = M(q) v + C(q, qd) qd + g(q) + f(qd_des) + d_hat
/// d_hat : first-order estimate (bandwidth L) of  d = tau_applied - (M qdd + C qd + g + f(qd_des))
/// ```
///
/// With `d_hat = d` the outer loop sees `qdd = v` exactly, whatever the mismatch: heavier links,
/// a payload, friction unlike the model's, gravity error. The estimate is the generalised-momentum
/// observer ([`MomentumObserver`], the one the supervisor's collision check runs) at bandwidth
/// `L`: `d_hat = -r`, the torque the arm needs beyond the model is the opposite of the external
/// torque the observer sees. It needs velocity increments only (no acceleration signal), so its
/// noise is `L M` times the velocity noise, the same kind as the derivative term's `a2 M`.
///
/// # Why this controller
///
/// On the simulated arm (test motion of `tests/integration/closed_loop.rs`: six joints, 25-35 deg in 1.5 s,
/// true motor-side state measured, 1 kHz) full computed torque leaves 0.46, 0.06, 0.22 mrad RMS
/// on joints 1-3 and, on an arm with 10 % heavier links, 0.60, 1.02, 0.87 mrad RMS and a
/// 1.4 mrad steady gravity error on joint 2. Everything that is left is a torque disturbance
/// the model does not predict (inertia and gravity mismatch, friction beyond the feed-forward,
/// the current loops' lag); an observer estimates it at once whatever its source, so it improves
/// dynamic tracking (0.12, 0.03, 0.08 mrad RMS nominal; 0.12, 0.04, 0.09 perturbed) as well as
/// the steady state (largest error 1-2.5 s after the motion: 0.24, 0.10, 0.22 mrad against
/// 0.27, 0.13, 0.24 nominal, and 0.26, 0.12, 0.23 against 0.31, 1.38, 1.02 perturbed; what is
/// left is where static friction holds the joint). An integral on the position error (the
/// measured runner-up, [`crate::ComputedTorqueIntegral`]) removes only the constant part,
/// slowly (its pole must stay below the PD pair), and leaves dynamic tracking where full
/// computed torque has it (0.51, 0.08, 0.26 mrad RMS); a passivity-based (Slotine-Li)
/// controller has the same feedback stiffness as computed torque and no estimate of what the
/// model misses, so it would leave the same steady error (not measured here).
///
/// # Stiction and saturation
///
/// * **Held while stuck near the target.** A joint held by static friction does not move
///   whatever the torque, so the observer reads the friction's reaction as a disturbance and
///   integrates the feedback torque until the joint breaks away, overshoots, sticks, and so on
///   (stick-slip hunting of 0.3-0.7 mrad on the simulator). While the desired velocity is zero,
///   the measured speed is below [`ComputedTorqueObserver::stick_velocity_rad_s`] and the error
///   is below [`ComputedTorqueObserver::stick_window_rad`] (1 mrad), the estimate is held: the
///   joint rests where the feedback leaves it, with the gravity mismatch learned during the
///   motion still compensated. A joint stuck farther away keeps the observer working, which
///   breaks it free (full computed torque alone can stay stuck 20 mrad off on joint 1, where
///   `M_11 a1 e` is still inside the static friction).
/// * **Conditional update, clamped estimate.** The observer sees the torque actually applied
///   (the output clamped to `torque_limit_nm`); while a joint's output is saturated the
///   estimate does not move in the direction that deepens the saturation, and it is clamped to
///   [`ComputedTorqueObserver::estimate_fraction`] of each joint's limit. On the arm held by
///   its brakes for 2.5 s (`tests/integration/anti_windup.rs`) the estimate stays at that clamp, and after
///   the release the arm is within 25 mrad in 0.24 s (full computed torque: 0.18 s) with a
///   34 mrad overshoot and within 2 mrad in 0.9 s.
///
/// # Bandwidth
///
/// Default `L` = 50 rad/s (8 Hz, 2.5 times the outer loop's 20 rad/s). Faster is better with
/// clean velocities (true state: 200 rad/s gives 0.05, 0.01, 0.04 mrad RMS) but the torque
/// noise grows with `L`: with encoder-differenced velocities (whole counts, 100 Hz filter) the
/// tick-to-tick torque change on joint 1 over an 8 s run is 0.65 N m RMS for full computed
/// torque, 2.3 N m at 50 rad/s, 3.8 N m at 100 rad/s and 7 N m at 200 rad/s; at 400 rad/s the
/// loop degrades (1.1 mrad RMS on joint 1). With those encoders the default still halves full
/// computed torque's dynamic error (0.25 against 0.52 mrad RMS on joints 1-3).
///
/// [`Controller::reset`] clears the estimate and the history.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ComputedTorqueObserver {
    gains: OuterLoopGains,
    friction: FrictionFeedForward,
    /// Observer bandwidth `L` (rad/s).
    pub bandwidth_rad_s: f64,
    /// The estimate is clamped to this fraction of each joint's torque limit (0..1). Default
    /// 0.5, as the integral controller's: several times what the simulator's mismatch and
    /// breakaway need (at most 5 N m, 9 % of joint 1's limit), and a bound on what a wrong
    /// estimate can do.
    pub estimate_fraction: f64,
    /// Below this measured speed (rad/s), with zero desired velocity and an error below
    /// [`ComputedTorqueObserver::stick_window_rad`], a joint counts as stuck and its estimate
    /// is held. Default 1e-3 rad/s (a hundredth of one encoder count per tick on joint 1).
    pub stick_velocity_rad_s: f64,
    /// Error below which a stuck joint's estimate is held (rad). Default 1 mrad.
    pub stick_window_rad: f64,
    observer: MomentumObserver,
    previous: Option<Previous>,
}

impl ComputedTorqueObserver {
    /// Default observer bandwidth (rad/s).
    pub const DEFAULT_BANDWIDTH_RAD_S: f64 = 50.0;

    /// The paper's outer loop (`a1 = 400`, `a2 = 20`), full friction feed-forward, observer at
    /// [`ComputedTorqueObserver::DEFAULT_BANDWIDTH_RAD_S`].
    pub fn paper() -> Self {
        Self::new(OuterLoopGains::PAPER, Self::DEFAULT_BANDWIDTH_RAD_S)
    }

    /// Explicit outer-loop gains and observer bandwidth (rad/s).
    pub fn new(gains: OuterLoopGains, bandwidth_rad_s: f64) -> Self {
        Self {
            gains,
            friction: FrictionFeedForward::new(),
            bandwidth_rad_s,
            estimate_fraction: 0.5,
            stick_velocity_rad_s: 1e-3,
            stick_window_rad: 1e-3,
            observer: MomentumObserver::new(),
            previous: None,
        }
    }

    /// Outer loop `a1 = wn^2`, `a2 = 2 zeta wn` (wn in rad/s), default observer.
    pub fn from_natural_frequency(wn_rad_s: f64, zeta: f64) -> Self {
        Self::new(
            OuterLoopGains::from_natural_frequency(wn_rad_s, zeta),
            Self::DEFAULT_BANDWIDTH_RAD_S,
        )
    }

    /// The same with another friction feed-forward.
    pub fn with_friction(mut self, friction: FrictionFeedForward) -> Self {
        self.friction = friction;
        self
    }

    /// The outer-loop gains.
    pub fn gains(&self) -> &OuterLoopGains {
        &self.gains
    }

    /// The current disturbance estimate `d_hat`, added to the output (N m).
    pub fn estimate(&self) -> JointVector {
        -self.observer.estimate_nm()
    }
}

impl Default for ComputedTorqueObserver {
    fn default() -> Self {
        Self::paper()
    }
}

impl Controller for ComputedTorqueObserver {
    fn name(&self) -> &'static str {
        "ct-observer"
    }

    fn compute(
        &mut self,
        model: &Model,
        input: &ControlInput,
        torque_limit_nm: &JointVector,
    ) -> JointVector {
        let sample = MomentumSample::of(model, &input.q, &input.qd);
        let f = self.friction.torque(model, &input.qd_des);
        let e = input.position_error();
        match self.previous {
            Some(p) => {
                let (stick_velocity, stick_window) =
                    (self.stick_velocity_rad_s, self.stick_window_rad);
                self.observer.update(
                    sample,
                    &p.torque,
                    input.dt_s,
                    self.bandwidth_rad_s,
                    |i, external_step| {
                        let stuck = input.qd_des[i] == 0.0
                            && input.qd[i].abs() < stick_velocity
                            && e[i].abs() < stick_window;
                        // Conditional update: `d_hat = -r` must not move deeper into the
                        // saturation of the last output.
                        let winding = p.saturated[i] && -external_step * p.output[i] > 0.0;
                        stuck || winding
                    },
                );
                self.observer
                    .clamp(&(torque_limit_nm.abs() * self.estimate_fraction));
            }
            // The first tick only records the state.
            None => {
                self.observer
                    .update(sample, &JointVector::zeros(), 0.0, 0.0, |_, _| true);
            }
        }
        let tau = sample.inertia * self.gains.acceleration(input) + sample.bias_nm + f
            - self.observer.estimate_nm();
        let (applied, saturated) = clamp_torque(&tau, torque_limit_nm);
        // The observer's model includes the friction feed-forward: it sees the applied torque
        // minus that.
        self.previous = Some(Previous {
            output: tau,
            saturated,
            torque: applied - f,
        });
        tau
    }

    fn reset(&mut self) {
        self.observer.reset();
        self.previous = None;
    }
}
