//! The contact tasks: `guarded-move`, `press`, `slide`, `retract` and `identify-tool`.
//!
//! Each reaches the arm through the loop's commands only (a guarded path, a force target, a
//! path under it, a tool load, a tare), so the supervisor watches every newton; what a task
//! reports of the contact are the loop's own per-tick figures ([`puma_servo::ContactStats`]),
//! never this thread's samples of them.

use std::time::{Duration, Instant};

use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use puma_control::ForceTarget;
use puma_model::{JointVector, Wrench};
use puma_servo::{ContactGuard, CONTACT_THRESHOLD_N};
use puma_traj::line::straight_line;
use puma_traj::Trajectory;

use super::{Worker, POLL};
use crate::error::TaskError;
use crate::executor::TaskOutcome;
use crate::identification::{identify_load, RestReading, ToolIdentification};
use crate::planning::validate_path;
use crate::requests::{GuardedMove, IdentifyTool, Press, Retract, Slide};
use crate::wire::{ArmState, ControlRequest, ForceTargetSpec, PathSpec};

/// Ramp time of the straight lines (s): 20 mm/s is reached over 0.5 s (largest acceleration
/// 0.063 m/s^2), 50 mm/s the same (0.16 m/s^2). A slide starts against the joints' stiction:
/// the gentler the ramp, the smaller the jolt in the normal force when they break away (on the
/// pad at 10 N, 0.2 s ramps gave a 19 N peak, 0.5 s ones 17 N and 1.5 N RMS instead of 1.7).
const LINE_RAMP_S: f64 = 0.5;
/// Sample period of the straight lines (s): between samples the Hermite stays within a few
/// micrometres of the line.
const LINE_SAMPLE_S: f64 = 0.01;

/// The force target pressing with `force_n` along `direction` (unit, base axes): the task
/// frame's z axis points against the push (out of the surface), force-controlled; the other
/// directions stay position-controlled.
pub fn press_along(direction: &[f64; 3], force_n: f64) -> ForceTarget {
    let out_of_surface = -Vector3::from(*direction);
    let base_from_task = UnitQuaternion::rotation_between(&Vector3::z(), &out_of_surface)
        // Pressing straight up: the z axis turned over.
        .unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        });
    ForceTarget {
        base_from_task,
        force_axes: [false, false, true, false, false, false],
        wrench: Wrench {
            force_n: Vector3::new(0.0, 0.0, -force_n),
            torque_nm: Vector3::zeros(),
        },
    }
}

impl Worker {
    /// The state, refused unless the arm is holding.
    fn holding(&mut self, task: &str) -> Result<ArmState, TaskError> {
        let s = self.link.state()?;
        if s.state != "holding" {
            return Err(TaskError::rejected(format!(
                "the arm is {}: {task} starts from holding",
                s.state
            )));
        }
        Ok(s)
    }

    /// Drops the force target if one is set: position control again where the arm is.
    pub(super) fn release_force(&mut self) -> Result<(), TaskError> {
        if self.link.state()?.force_controlled {
            self.link
                .request(&ControlRequest::ForceTarget { target: None })?;
        }
        Ok(())
    }

    /// Waits `seconds` of arm time; a cancel, or the arm leaving `holding`, ends it early
    /// with the reason.
    fn hold_for(&mut self, seconds: f64) -> Result<ArmState, TaskError> {
        let start = self.link.state()?.t_s;
        // Arm time may run faster or slower than the wall clock; give it ample wall time.
        let limit = Instant::now() + Duration::from_secs_f64(seconds * 4.0 + 30.0);
        loop {
            self.drain();
            if let Some(why) = &self.cancel_current {
                return Err(TaskError::cancelled(why.clone()));
            }
            let s = self.link.state()?;
            if s.state != "holding" {
                let why = s.fault_detail.clone().unwrap_or_else(|| s.state.clone());
                return Err(TaskError::fault(format!("the arm stopped holding: {why}")));
            }
            if s.t_s - start >= seconds {
                return Ok(s);
            }
            if Instant::now() > limit {
                return Err(TaskError::link(format!(
                    "{seconds} s of arm time did not pass in {:.0} s",
                    seconds * 4.0 + 30.0
                )));
            }
            std::thread::sleep(POLL);
        }
    }

    /// The straight line of the tool point from the loop's setpoint by `displacement_m`, checked
    /// against every limit.
    fn line_from_setpoint(
        &mut self,
        displacement_m: Vector3<f64>,
        speed_m_s: f64,
    ) -> Result<(PathSpec, f64, JointVector), TaskError> {
        let start = JointVector::from(self.link.state()?.q_des_rad);
        let (path, profile) = straight_line(
            &self.model,
            &start,
            &displacement_m,
            speed_m_s,
            LINE_RAMP_S,
            LINE_SAMPLE_S,
        )
        .map_err(|e| TaskError::infeasible(e.to_string()))?;
        let duration = profile.duration_s();
        let goal = path.sample(duration).q;
        let spec = PathSpec::from_hermite(&path);
        validate_path(&self.model, &spec.to_path()?, &[0.0, duration])?;
        Ok((spec, duration, goal))
    }

    pub(super) fn guarded_move(
        &mut self,
        id: u64,
        name: &str,
        g: &GuardedMove,
    ) -> Result<TaskOutcome, TaskError> {
        self.holding(name)?;
        self.release_force()?;
        let guard = ContactGuard::new(g.direction, g.force_threshold_n)
            .ok_or_else(|| TaskError::invalid("direction", "not a usable direction"))?;
        let (spec, duration, _) =
            self.line_from_setpoint(Vector3::from(g.direction) * g.max_distance_m, g.speed_m_s)?;
        let (evaluation, ended) = self.execute_request(
            ControlRequest::FollowUntilContact { path: spec, guard },
            duration,
            None,
        )?;
        let touched = ended.motion.stop_cause.is_some_and(|c| c == "contact");
        let mut o = self.motion_outcome(id, name, evaluation);
        if o.ok && touched {
            // The impact rings down while the arm holds where it touched.
            match self.hold_for(g.settle_s) {
                Ok(s) => o.contact = Some(s.contact),
                Err(e) => {
                    o.ok = false;
                    o.error = Some(e);
                }
            }
        } else {
            o.contact = Some(self.link.state()?.contact);
            if o.ok {
                o.ok = false;
                o.error = Some(TaskError::infeasible(format!(
                    "no contact within {} m",
                    g.max_distance_m
                )));
            }
        }
        Ok(o)
    }

    pub(super) fn press(
        &mut self,
        id: u64,
        name: &str,
        p: &Press,
    ) -> Result<TaskOutcome, TaskError> {
        let s = self.holding(name)?;
        let Some(wrench) = s.wrench else {
            return Err(TaskError::rejected(
                "no wrist force/torque sensor is fitted",
            ));
        };
        let along = Vector3::from(p.direction);
        let applied = Vector3::new(
            wrench.applied_base[0],
            wrench.applied_base[1],
            wrench.applied_base[2],
        );
        // A press after a press or a slide continues one (the hold after a slide): the force
        // loop, not this check, finds the surface again if a bounce left it.
        if !s.force_controlled && applied.dot(&along) < CONTACT_THRESHOLD_N {
            return Err(TaskError::rejected(format!(
                "the tool is not in contact ({:.2} N along the direction, at least \
                 {CONTACT_THRESHOLD_N} N): run guarded-move first",
                applied.dot(&along)
            )));
        }
        let target = ForceTargetSpec::from_target(&press_along(&p.direction, p.force_n));
        self.link.request(&ControlRequest::ForceTarget {
            target: Some(target),
        })?;
        let mut o = TaskOutcome::new(id, name);
        match self.hold_for(p.duration_s) {
            Ok(s) => o.contact = Some(s.contact),
            Err(e) => {
                if e.code == "cancelled" {
                    // A cancelled press lets go where the arm is.
                    let _ = self.release_force();
                }
                o = TaskOutcome::failed(id, name, e);
                o.contact = self.link.state().ok().map(|s| s.contact);
            }
        }
        Ok(o)
    }

    pub(super) fn slide(
        &mut self,
        id: u64,
        name: &str,
        sl: &Slide,
    ) -> Result<TaskOutcome, TaskError> {
        let s = self.holding(name)?;
        if !s.force_controlled {
            return Err(TaskError::rejected(
                "no force target is set: press before sliding",
            ));
        }
        let (spec, duration, goal) =
            self.line_from_setpoint(Vector3::from(sl.displacement_m), sl.speed_m_s)?;
        let (evaluation, ended) =
            self.execute_request(ControlRequest::Follow { path: spec }, duration, Some(&goal))?;
        let mut o = self.motion_outcome(id, name, evaluation);
        // The figures of the slide's own phase, as the motion ended.
        o.contact = Some(ended.contact);
        Ok(o)
    }

    pub(super) fn retract(
        &mut self,
        id: u64,
        name: &str,
        r: &Retract,
    ) -> Result<TaskOutcome, TaskError> {
        self.holding(name)?;
        self.release_force()?;
        let (spec, duration, goal) =
            self.line_from_setpoint(Vector3::new(0.0, 0.0, r.distance_m), r.speed_m_s)?;
        let evaluation = self.execute_path(spec, duration, &goal)?;
        Ok(self.motion_outcome(id, name, evaluation))
    }

    /// Averages `samples` fresh readings of the wrist sensor (each a different tick), with the
    /// sensor frame's orientation from the measured angles.
    fn rest_reading(&mut self, samples: u32) -> Result<RestReading, TaskError> {
        let tool =
            self.model.mounted_tool().cloned().ok_or_else(|| {
                TaskError::rejected("no tool is mounted on the task layer's model")
            })?;
        let mut sum = [0.0; 6];
        let mut taken = 0u32;
        let mut last_t = f64::NEG_INFINITY;
        let mut q_sum = JointVector::zeros();
        let limit = Instant::now() + Duration::from_secs(30 + samples as u64 / 10);
        while taken < samples {
            let s = self.link.state()?;
            if s.state != "holding" {
                return Err(TaskError::fault(format!(
                    "the arm stopped holding while the sensor was read: {}",
                    s.state
                )));
            }
            let Some(w) = s.wrench.filter(|w| w.fresh) else {
                if Instant::now() > limit {
                    return Err(TaskError::link("no fresh wrist-sensor samples"));
                }
                std::thread::sleep(Duration::from_micros(300));
                continue;
            };
            if s.t_s > last_t {
                last_t = s.t_s;
                for k in 0..6 {
                    sum[k] += w.reading[k];
                }
                q_sum += JointVector::from(s.q_rad);
                taken += 1;
            }
            if Instant::now() > limit {
                return Err(TaskError::link(format!(
                    "{taken} of {samples} wrist-sensor samples arrived"
                )));
            }
            std::thread::sleep(Duration::from_micros(300));
        }
        let n = samples as f64;
        let q = q_sum / n;
        let world_from_sensor: Rotation3<f64> =
            (self.model.fk(&q) * tool.tcp_from_sensor()).rotation;
        Ok(RestReading {
            world_from_sensor,
            reading: sum.map(|v| v / n),
        })
    }

    pub(super) fn identify_tool(
        &mut self,
        id: u64,
        name: &str,
        t: &IdentifyTool,
    ) -> Result<TaskOutcome, TaskError> {
        let s = self.holding(name)?;
        if s.wrench.is_none() {
            return Err(TaskError::rejected(
                "no wrist force/torque sensor is fitted",
            ));
        }
        if s.force_controlled {
            return Err(TaskError::rejected(
                "a force target is set: retract before identifying the tool",
            ));
        }
        let home = JointVector::from(s.q_des_rad);
        // Tilts of joint 5 and turns of joint 6 about the present pose: six gravity directions
        // in the sensor frame, well spread whatever the present one.
        let turn = std::f64::consts::FRAC_PI_2;
        let offsets = [
            (0.0, 0.0),
            (t.tilt_rad, 0.0),
            (-t.tilt_rad, 0.0),
            (t.tilt_rad, turn),
            (-t.tilt_rad, turn),
            (0.0, turn),
        ];
        let mut readings = Vec::with_capacity(offsets.len());
        for (tilt, spin) in offsets {
            let goal = home + JointVector::new(0.0, 0.0, 0.0, 0.0, tilt, spin);
            let moved = self.move_to(id, name, goal, None, 0.3)?;
            if !moved.ok {
                return Ok(moved);
            }
            self.settle()?;
            readings.push(self.rest_reading(t.samples)?);
        }
        let back = self.move_to(id, name, home, None, 0.3)?;
        if !back.ok {
            return Ok(back);
        }
        let found = identify_load(&readings, &self.model.gravity_acceleration())?;
        let mounted = self.model.mounted_tool();
        let mut identification = ToolIdentification {
            found,
            file_mass_kg: mounted.map(|m| m.carried.mass_kg),
            file_com_in_sensor_m: mounted.map(|m| m.carried.com_m.into()),
            applied: false,
            tare: None,
        };
        if t.apply {
            self.link.request(&ControlRequest::ToolLoad {
                mass_kg: found.mass_kg,
                com_in_sensor_m: found.com_in_sensor_m,
            })?;
            let com = Vector3::from(found.com_in_sensor_m);
            // The task layer's model follows the loop's: the next identification and every
            // reading of this one's figures use the load found.
            let _ = self.model.set_carried_load(found.mass_kg, com);
            self.settle()?;
            let ack = self
                .link
                .request(&ControlRequest::Tare { samples: t.samples })?;
            identification.applied = true;
            identification.tare = ack.tare;
        }
        let mut o = TaskOutcome::new(id, name);
        o.tool = Some(identification);
        Ok(o)
    }
}
