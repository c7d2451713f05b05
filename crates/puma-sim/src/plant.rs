//! The physical arm: rigid-body dynamics of the model's "true" parameters, joint friction with
//! stiction (Karnopp), gear backlash with a separate rotor body, the analog current servos
//! (first-order lag, current and voltage limits, back-EMF), brakes and hard stops.
//!
//! # Integrator
//!
//! Fixed sub-steps (default 10 kHz, at least 5 kHz) of semi-implicit Euler: velocities first
//! from the accelerations at the start of the step, positions from the new velocities. It is
//! symplectic for separable systems and keeps the energy error bounded and small for the arm
//! (the `free_fall_energy` test measures it); friction and the stick/slip switching are handled
//! exactly per step, where an explicit higher-order method would smear them.
//!
//! # Stick/slip (Karnopp)
//!
//! A joint slower than `stick_velocity_rad_s` sticks if the friction needed to keep it still is
//! within its static (breakaway) level; the needed friction comes from the coupled equations
//! `M q_ddot = tau - b - f` with the stuck joints' accelerations set to zero, solved again after
//! any joint breaks away. Sliding joints feel viscous plus Coulomb friction of the reference
//! model. For joints with backlash the friction acts on the rotor side (the reference friction is
//! a motor/gearbox quantity).

use nalgebra::{Cholesky, Matrix6, Point3, U6};
use puma_hw::{IoConfig, JointIoConfig, N_JOINTS};
use puma_model::{JointVector, Model, Wrench};

use crate::config::PlantConfig;
use crate::contact::{scene_contact, ContactSample};
use crate::scene::{Primitive, Scene};

/// Everything that moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantState {
    /// Link angles (rad).
    pub q: JointVector,
    /// Link velocities (rad/s).
    pub qd: JointVector,
    /// Rotor angles divided by the gear ratio: joint-side rotor position (rad). Equal to `q` for
    /// joints without backlash.
    pub rotor_q: JointVector,
    /// Rotor velocities, joint side (rad/s).
    pub rotor_qd: JointVector,
    /// Motor currents (A).
    pub current_a: [f64; N_JOINTS],
    /// Simulated time (s).
    pub time_s: f64,
}

/// Inputs the plant sees during a sub-step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drive {
    /// Current commanded to each amplifier (A); ignored when it is off.
    pub current_command_a: [f64; N_JOINTS],
    /// Each amplifier powered and enabled (and not faulted).
    pub amplifier_on: [bool; N_JOINTS],
    /// Brakes applied (joints without brakes ignore it).
    pub brakes_applied: bool,
    /// External torque on each joint (N m).
    pub external_torque_nm: [f64; N_JOINTS],
    /// An obstacle against each joint (N m): it resists the joint's motion with this torque
    /// and holds it still up to it, like a brake (a collision; never drives the joint back).
    pub obstacle_nm: [f64; N_JOINTS],
}

/// Per-joint constants of the plant, from the three configuration files.
#[derive(Debug, Clone, Copy, PartialEq)]
struct JointConstants {
    gear_ratio: f64,
    torque_constant: f64,
    current_limit: f64,
    resistance: f64,
    supply_v: f64,
    /// Fraction of the gap to the commanded current closed per sub-step, `1 - exp(-dt/tau)`.
    current_step_fraction: f64,
    has_brake: bool,
    backlash_half_rad: f64,
    gear_stiffness: f64,
    gear_damping: f64,
    rotor_inertia_joint: f64,
    viscous: f64,
    coulomb_pos: f64,
    coulomb_neg: f64,
    static_pos: f64,
    static_neg: f64,
    stop_lower: f64,
    stop_upper: f64,
}

/// The simulated arm's physics.
#[derive(Debug, Clone)]
pub struct Plant {
    model: Model,
    joints: [JointConstants; N_JOINTS],
    config: PlantConfig,
    state: PlantState,
    inertia: Matrix6<f64>,
    /// Cholesky factor of `inertia`, refreshed with it.
    inertia_factor: Option<Cholesky<f64, U6>>,
    substeps_since_refresh: usize,
    backlash: [bool; N_JOINTS],
    /// The solids the tool's tip can touch, in the frame `fk` answers in.
    scene: Vec<Primitive>,
    /// The contact of the last sub-step.
    contact: ContactSample,
    /// The joint torques the contact applied in the last sub-step (N m).
    contact_torque_nm: JointVector,
    /// Link accelerations of the last sub-step (rad/s^2).
    last_qdd: JointVector,
}

/// Why a scene could not be placed in the plant's world.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlacementError {
    /// The plant's parameter set sees the reference base frame rotated by other than quarter
    /// turns, which would tilt the scene's axis-aligned boxes.
    #[error("scene {0}: the parameter set's base frame is rotated by other than quarter turns from the reference base frame, so its boxes would not stay axis-aligned")]
    NotAxisAligned(String),
}

fn friction_level(velocity: f64, viscous: f64, pos: f64, neg: f64) -> f64 {
    viscous * velocity
        + if velocity > 0.0 {
            pos
        } else if velocity < 0.0 {
            neg
        } else {
            0.0
        }
}

impl Plant {
    /// A plant from the "true" arm model (any payload or perturbation already applied), its I/O
    /// constants and the simulator constants, at rest at `q0`.
    pub fn new(mut model: Model, io: &IoConfig, config: PlantConfig, q0: JointVector) -> Self {
        let (cp, cn) = model.coulomb_friction();
        let (sp, sn) = model.static_friction();
        let (cp, cn, sp, sn) = (*cp, *cn, *sp, *sn);
        let viscous = *model.viscous_friction();
        let rotor = *model.rotor_armature();
        let mut backlash = [false; N_JOINTS];
        let mut armature = rotor;
        let margin = config.hard_stop_margin_deg.to_radians();
        let joints: [JointConstants; N_JOINTS] = std::array::from_fn(|i| {
            let j: &JointIoConfig = &io.joint[i];
            let half = 0.5 * config.backlash_deg[i].to_radians();
            if half > 0.0 {
                backlash[i] = true;
                armature[i] = 0.0;
            }
            JointConstants {
                gear_ratio: j.gear_ratio,
                torque_constant: j.torque_constant_nm_per_a,
                current_limit: j.current_limit_a,
                resistance: j.armature_resistance_ohm,
                supply_v: j.supply_voltage_v,
                current_step_fraction: 1.0
                    - (-std::f64::consts::TAU * j.current_loop_bandwidth_hz
                        / config.substep_rate_hz)
                        .exp(),
                has_brake: j.brake,
                backlash_half_rad: half,
                gear_stiffness: config.gear_stiffness_nm_per_rad[i],
                gear_damping: config.gear_damping_nm_s_per_rad[i],
                rotor_inertia_joint: rotor[i],
                viscous: viscous[i],
                coulomb_pos: cp[i],
                coulomb_neg: cn[i],
                static_pos: sp[i],
                static_neg: sn[i],
                stop_lower: model.lower_limits()[i] - margin,
                stop_upper: model.upper_limits()[i] + margin,
            }
        });
        // Rotors behind a backlash gear are their own bodies; the others turn with the link.
        model.set_armature(armature);
        let inertia = model.inertia(&q0);
        Self {
            model,
            joints,
            config,
            inertia_factor: Cholesky::new(inertia),
            state: PlantState {
                q: q0,
                qd: JointVector::zeros(),
                rotor_q: q0,
                rotor_qd: JointVector::zeros(),
                current_a: [0.0; N_JOINTS],
                time_s: 0.0,
            },
            inertia,
            substeps_since_refresh: 0,
            backlash,
            scene: Vec::new(),
            contact: ContactSample::default(),
            contact_torque_nm: JointVector::zeros(),
            last_qdd: JointVector::zeros(),
        }
    }

    /// Places `scene` (written in the reference set's base frame) in the plant's world. Only a
    /// tool mounted on the plant's model ([`Model::mount_tool`]) touches it, through its tip.
    pub fn set_scene(&mut self, scene: &Scene) -> Result<(), PlacementError> {
        let placed = scene
            .transformed(&self.model.reference_base())
            .ok_or_else(|| PlacementError::NotAxisAligned(scene.name.clone()))?;
        self.scene = placed.primitives;
        Ok(())
    }

    /// The solids of the scene, in the frame [`Model::fk`] answers in.
    pub fn scene(&self) -> &[Primitive] {
        &self.scene
    }

    /// The tip's contact with the scene in the last sub-step.
    pub fn contact(&self) -> &ContactSample {
        &self.contact
    }

    /// The joint torques the contact applied in the last sub-step (N m).
    pub fn contact_torque_nm(&self) -> &JointVector {
        &self.contact_torque_nm
    }

    /// Link accelerations of the last sub-step (rad/s^2).
    pub fn last_qdd(&self) -> &JointVector {
        &self.last_qdd
    }

    /// The contact of the tool's tip with the scene at state `(q, qd)`, and the joint torques
    /// it applies: `tau = J^T [f; m]` with the Jacobian at the tip's centre (the tool centre
    /// point) and the moment about it. Zero without a mounted tool or a scene.
    fn tip_contact(&self, q: &JointVector, qd: &JointVector) -> (ContactSample, JointVector) {
        let Some(tool) = self.model.mounted_tool() else {
            return (ContactSample::default(), JointVector::zeros());
        };
        if self.scene.is_empty() {
            return (ContactSample::default(), JointVector::zeros());
        }
        let centre = Point3::from(self.model.fk(q).translation.vector);
        let radius = tool.tip_radius_m;
        // Broad phase on position alone: most sub-steps touch nothing and need no Jacobian.
        let touches = self
            .scene
            .iter()
            .any(|p| crate::contact::sphere_touch(&p.shape, &centre, radius).is_some());
        if !touches {
            return (ContactSample::default(), JointVector::zeros());
        }
        let jacobian = self.model.jacobian(q);
        let twist = jacobian * qd;
        let velocity = twist.fixed_rows::<3>(0).into_owned();
        let angular = twist.fixed_rows::<3>(3).into_owned();
        let sample = scene_contact(&self.scene, &centre, radius, &velocity, &angular);
        let wrench = Wrench {
            force_n: sample.force_n,
            torque_nm: sample.torque_about_centre_nm,
        };
        (sample, jacobian.transpose() * wrench.to_vector())
    }

    /// What the wrist sensor's gauges bear now, in its measuring frame about its origin: the
    /// contact on the tip plus the carried body's weight, less the force that accelerates the
    /// carried body (`f = f_contact + m g - m a_com`, moments likewise, with `I alpha + w x I w`).
    /// Zero without a mounted tool.
    pub fn sensor_load(&self) -> Wrench {
        let Some(tool) = self.model.mounted_tool() else {
            return Wrench::ZERO;
        };
        let s = &self.state;
        let world_from_tcp = self.model.fk(&s.q);
        let world_from_sensor = world_from_tcp * tool.tcp_from_sensor();
        let centre = world_from_tcp.translation.vector;
        let sensor_origin = world_from_sensor.translation.vector;
        // The carried body's motion: the tool centre point's acceleration, carried to its
        // centre of mass through the rigid body's rotation.
        let jacobian = self.model.jacobian(&s.q);
        let twist = jacobian * s.qd;
        let accel = jacobian * self.last_qdd + self.model.jdot_qdot(&s.q, &s.qd);
        let omega = twist.fixed_rows::<3>(3).into_owned();
        let alpha = accel.fixed_rows::<3>(3).into_owned();
        let com = (world_from_sensor * Point3::from(tool.carried.com_m)).coords;
        let r = com - centre;
        let a_com =
            accel.fixed_rows::<3>(0).into_owned() + alpha.cross(&r) + omega.cross(&omega.cross(&r));
        let rotation = world_from_sensor.rotation;
        let inertia_world =
            rotation.matrix() * tool.carried.inertia_com_kg_m2 * rotation.matrix().transpose();
        let m = tool.carried.mass_kg;
        let gravity = self.model.gravity_acceleration();
        // Everything in world axes about the sensor's origin, then into the sensor's axes.
        let contact = Wrench {
            force_n: self.contact.force_n,
            torque_nm: self.contact.torque_about_centre_nm,
        }
        .about(&(sensor_origin - centre));
        let body_force = (gravity - a_com) * m;
        let body = Wrench {
            force_n: body_force,
            torque_nm: (com - sensor_origin).cross(&body_force)
                - (inertia_world * alpha + omega.cross(&(inertia_world * omega))),
        };
        (contact + body).rotated(&rotation.inverse())
    }

    /// The current state.
    pub fn state(&self) -> &PlantState {
        &self.state
    }

    /// The rigid-body model the plant integrates (armature of backlash joints removed).
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Sub-step length (s).
    pub fn substep_s(&self) -> f64 {
        1.0 / self.config.substep_rate_hz
    }

    /// Sets the state directly (tests, and starting from a given pose).
    pub fn set_state(&mut self, state: PlantState) {
        self.state = state;
        self.inertia = self.model.inertia(&state.q);
        self.inertia_factor = Cholesky::new(self.inertia);
        self.substeps_since_refresh = 0;
    }

    /// Total mechanical energy: link and rotor kinetic energy, potential energy, and energy
    /// stored in the gear meshes (J). Motor electrical energy is not included.
    pub fn mechanical_energy(&self) -> f64 {
        let s = &self.state;
        let mut e = self.model.kinetic_energy(&s.q, &s.qd) + self.model.potential_energy(&s.q);
        for i in 0..N_JOINTS {
            if self.backlash[i] {
                let j = &self.joints[i];
                e += 0.5 * j.rotor_inertia_joint * s.rotor_qd[i] * s.rotor_qd[i];
                let d = s.rotor_q[i] - s.q[i];
                let pen = (d.abs() - j.backlash_half_rad).max(0.0);
                e += 0.5 * j.gear_stiffness * pen * pen;
            }
        }
        e
    }

    /// Advances one sub-step.
    pub fn step(&mut self, drive: &Drive) {
        let dt = self.substep_s();
        let s = self.state;
        let mut current = s.current_a;

        // Current servos: first-order lag to the command, bounded by the amplifier's current
        // limit and by the voltage left after the back-EMF.
        let mut motor_torque = [0.0; N_JOINTS];
        for i in 0..N_JOINTS {
            let j = &self.joints[i];
            let motor_speed = j.gear_ratio * s.rotor_qd[i];
            let back_emf = j.torque_constant * motor_speed;
            let target = if drive.amplifier_on[i] {
                let hi = ((j.supply_v - back_emf) / j.resistance).min(j.current_limit);
                let lo = ((-j.supply_v - back_emf) / j.resistance).max(-j.current_limit);
                drive.current_command_a[i].clamp(lo.min(hi), hi.max(lo))
            } else {
                0.0
            };
            current[i] += (target - current[i]) * j.current_step_fraction;
            motor_torque[i] = j.gear_ratio * j.torque_constant * current[i];
        }

        // The world on the tool's tip.
        let (contact, contact_torque) = self.tip_contact(&s.q, &s.qd);
        self.contact = contact;
        self.contact_torque_nm = contact_torque;

        // Torques on the links.
        let mut link_torque = [0.0; N_JOINTS];
        let mut gear_torque = [0.0; N_JOINTS];
        for i in 0..N_JOINTS {
            let j = &self.joints[i];
            let mut t = drive.external_torque_nm[i] + contact_torque[i];
            if s.q[i] < j.stop_lower || s.q[i] > j.stop_upper {
                // Spring-damper scaled by the joint's inertia: rings at the configured frequency.
                let w = std::f64::consts::TAU * self.config.hard_stop_frequency_hz;
                let m = self.inertia[(i, i)];
                let (k, c) = (m * w * w, 2.0 * self.config.hard_stop_damping_ratio * m * w);
                t += if s.q[i] < j.stop_lower {
                    k * (j.stop_lower - s.q[i]) - c * s.qd[i].min(0.0)
                } else {
                    -k * (s.q[i] - j.stop_upper) - c * s.qd[i].max(0.0)
                };
            }
            if self.backlash[i] {
                let d = s.rotor_q[i] - s.q[i];
                let h = j.backlash_half_rad;
                let rel_v = s.rotor_qd[i] - s.qd[i];
                gear_torque[i] = if d > h {
                    j.gear_stiffness * (d - h) + j.gear_damping * rel_v
                } else if d < -h {
                    j.gear_stiffness * (d + h) + j.gear_damping * rel_v
                } else {
                    0.0
                };
                t += gear_torque[i];
            } else {
                t += motor_torque[i];
            }
            link_torque[i] = t;
        }

        // Friction levels (brakes raise them on braked joints).
        let brake = |i: usize| drive.brakes_applied && self.joints[i].has_brake;
        let levels = |i: usize| {
            let j = &self.joints[i];
            let o = drive.obstacle_nm[i];
            if brake(i) {
                (
                    j.static_pos + self.config.brake_static_nm + o,
                    j.static_neg - self.config.brake_static_nm - o,
                    j.coulomb_pos + self.config.brake_sliding_nm + o,
                    j.coulomb_neg - self.config.brake_sliding_nm - o,
                )
            } else {
                (
                    j.static_pos + o,
                    j.static_neg - o,
                    j.coulomb_pos + o,
                    j.coulomb_neg - o,
                )
            }
        };

        // Rigid-body accelerations with Karnopp stiction on joints without backlash.
        if self.substeps_since_refresh >= self.config.inertia_refresh_substeps {
            self.inertia = self.model.inertia(&s.q);
            self.inertia_factor = Cholesky::new(self.inertia);
            self.substeps_since_refresh = 0;
        }
        self.substeps_since_refresh += 1;
        let bias = self.model.rnea(&s.q, &s.qd, &JointVector::zeros());
        let mut drive_torque = JointVector::zeros();
        let mut stuck = [false; N_JOINTS];
        let mut friction = JointVector::zeros();
        for i in 0..N_JOINTS {
            drive_torque[i] = link_torque[i] - bias[i];
            if self.backlash[i] {
                continue;
            }
            let (_, _, cp, cn) = levels(i);
            if s.qd[i].abs() < self.config.stick_velocity_rad_s {
                stuck[i] = true;
            } else {
                friction[i] = friction_level(s.qd[i], self.joints[i].viscous, cp, cn);
            }
        }
        let qdd = self.solve_with_stiction(&drive_torque, &mut friction, &mut stuck, &levels);

        // Rotor bodies behind backlash gears: scalar Karnopp.
        let mut rotor_qdd = [0.0; N_JOINTS];
        let mut rotor_stuck = [false; N_JOINTS];
        for i in 0..N_JOINTS {
            if !self.backlash[i] {
                continue;
            }
            let j = &self.joints[i];
            let (sp, sn, cp, cn) = levels(i);
            let net = motor_torque[i] - gear_torque[i];
            let v = s.rotor_qd[i];
            if v.abs() < self.config.stick_velocity_rad_s && net <= sp && net >= sn {
                rotor_stuck[i] = true;
            } else {
                let f = if v.abs() < self.config.stick_velocity_rad_s {
                    // Breaking away: kinetic friction opposes the net torque.
                    if net > 0.0 {
                        cp
                    } else {
                        cn
                    }
                } else {
                    friction_level(v, j.viscous, cp, cn)
                };
                rotor_qdd[i] = (net - f) / j.rotor_inertia_joint;
            }
        }

        // Semi-implicit Euler, written straight into the state.
        let next = &mut self.state;
        for i in 0..N_JOINTS {
            next.qd[i] = if stuck[i] { 0.0 } else { s.qd[i] + qdd[i] * dt };
            next.q[i] = s.q[i] + next.qd[i] * dt;
            if self.backlash[i] {
                next.rotor_qd[i] = if rotor_stuck[i] {
                    0.0
                } else {
                    s.rotor_qd[i] + rotor_qdd[i] * dt
                };
                next.rotor_q[i] = s.rotor_q[i] + next.rotor_qd[i] * dt;
            } else {
                next.rotor_q[i] = next.q[i];
                next.rotor_qd[i] = next.qd[i];
            }
        }
        next.current_a = current;
        next.time_s = s.time_s + dt;
        self.last_qdd = JointVector::from_fn(|i, _| if stuck[i] { 0.0 } else { qdd[i] });
    }

    /// Solves `M qdd = drive - friction` with the joints flagged `stuck` held (their friction
    /// whatever keeps them still, up to the static level); joints whose needed friction exceeds
    /// it break away with kinetic friction and the system is solved again.
    fn solve_with_stiction(
        &self,
        drive: &JointVector,
        friction: &mut JointVector,
        stuck: &mut [bool; N_JOINTS],
        levels: &dyn Fn(usize) -> (f64, f64, f64, f64),
    ) -> JointVector {
        let mut qdd = JointVector::zeros();
        for _ in 0..=N_JOINTS {
            let any_stuck = stuck.iter().any(|&s| s);
            let rhs = drive - *friction;
            qdd = if any_stuck {
                let mut m = self.inertia;
                let mut r = rhs;
                for i in 0..N_JOINTS {
                    if stuck[i] {
                        for k in 0..N_JOINTS {
                            m[(i, k)] = 0.0;
                            m[(k, i)] = 0.0;
                        }
                        m[(i, i)] = 1.0;
                        r[i] = 0.0;
                    }
                }
                solve_spd(&m, &r)
            } else {
                match &self.inertia_factor {
                    Some(factor) => factor.solve(&rhs),
                    None => JointVector::zeros(),
                }
            };
            if !any_stuck {
                break;
            }
            // Friction each stuck joint needs: f = drive - (M qdd) at that joint.
            let needed = drive - self.inertia * qdd;
            let mut changed = false;
            for i in 0..N_JOINTS {
                if !stuck[i] {
                    continue;
                }
                let (sp, sn, cp, cn) = levels(i);
                if needed[i] > sp || needed[i] < sn {
                    stuck[i] = false;
                    friction[i] = if needed[i] > 0.0 { cp } else { cn };
                    changed = true;
                } else {
                    friction[i] = needed[i];
                }
            }
            if !changed {
                break;
            }
        }
        qdd
    }
}

fn solve_spd(m: &Matrix6<f64>, rhs: &JointVector) -> JointVector {
    // A non-positive-definite inertia would be a model error; keep the arm still rather than
    // produce NaN.
    puma_model::ldlt::solve(m, rhs).unwrap_or_else(JointVector::zeros)
}
