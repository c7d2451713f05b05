//! The model as the algorithms use it: the parameter file turned into a chain of constant
//! placements and joint rotations, body inertias in joint frames, and joint-side motor and
//! friction constants.
//!
//! Both DH conventions reduce to one form. Write each DH link transform as
//! `Pre_i * Rz(theta_i) * Post_i` (standard DH: `Pre = I`, `Post = Tz(d) Tx(a) Rx(alpha)`; modified
//! DH: `Pre = Rx(alpha_{i-1}) Tx(a_{i-1})`, `Post = Tz(d)`). Then the flange pose is
//!
//! ```text
//! T = K_1 Rz(theta_1) K_2 Rz(theta_2) ... K_6 Rz(theta_6) F,
//!     K_1 = base * Pre_1,  K_i = Post_{i-1} * Pre_i,  F = Post_6 * tool,  theta_i = q_i + offset_i.
//! ```
//!
//! The frame right after `Rz(theta_i)` is *joint frame i*: joint i turns about its z axis, through
//! its origin, whichever convention the file used. All recursive algorithms work in joint frames
//! (as Pinocchio does), and the DH *link frame* i (where the file gives the link inertia) is joint
//! frame i times `Post_i`.

use nalgebra::{Matrix3, Rotation3, Translation3, Vector3};

use crate::params::{ArmParams, DhConvention, ParamError};
use crate::{JointVector, Pose, N_JOINTS};

/// Rigid-body parameters of one body, all in its joint frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyInertia {
    /// Mass (kg).
    pub mass_kg: f64,
    /// Centre of mass in the joint frame (m).
    pub com_m: Vector3<f64>,
    /// Rotational inertia about the centre of mass, joint-frame axes (kg m^2).
    pub inertia_com_kg_m2: Matrix3<f64>,
}

impl BodyInertia {
    /// A body with no mass.
    pub fn zero() -> Self {
        Self {
            mass_kg: 0.0,
            com_m: Vector3::zeros(),
            inertia_com_kg_m2: Matrix3::zeros(),
        }
    }

    /// The same body described in another frame: `frame_from_body` maps body coordinates to the
    /// new frame's coordinates.
    pub fn transformed(&self, frame_from_body: &Pose) -> Self {
        let r = frame_from_body.rotation.matrix();
        Self {
            mass_kg: self.mass_kg,
            com_m: (frame_from_body * nalgebra::Point3::from(self.com_m)).coords,
            inertia_com_kg_m2: r * self.inertia_com_kg_m2 * r.transpose(),
        }
    }

    /// Two bodies rigidly joined, both given in the same frame (parallel-axis theorem).
    pub fn combined(&self, other: &Self) -> Self {
        let mass = self.mass_kg + other.mass_kg;
        if mass <= 0.0 {
            return Self {
                mass_kg: 0.0,
                com_m: Vector3::zeros(),
                inertia_com_kg_m2: self.inertia_com_kg_m2 + other.inertia_com_kg_m2,
            };
        }
        let com = (self.com_m * self.mass_kg + other.com_m * other.mass_kg) / mass;
        let shifted = |b: &Self| {
            let d = b.com_m - com;
            b.inertia_com_kg_m2 + (Matrix3::identity() * d.dot(&d) - d * d.transpose()) * b.mass_kg
        };
        Self {
            mass_kg: mass,
            com_m: com,
            inertia_com_kg_m2: shifted(self) + shifted(other),
        }
    }

    /// First moment of mass `m c` (kg m).
    pub fn first_moment(&self) -> Vector3<f64> {
        self.com_m * self.mass_kg
    }

    /// Rotational inertia about the frame origin (kg m^2).
    pub fn inertia_about_origin(&self) -> Matrix3<f64> {
        let c = self.com_m;
        self.inertia_com_kg_m2
            + (Matrix3::identity() * c.dot(&c) - c * c.transpose()) * self.mass_kg
    }
}

/// A payload rigidly attached to the flange.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Payload {
    /// Mass (kg).
    pub mass_kg: f64,
    /// Centre of mass in the flange frame (m).
    pub com_in_flange_m: Vector3<f64>,
    /// Inertia about its centre of mass, flange-frame axes (kg m^2).
    pub inertia_com_kg_m2: Matrix3<f64>,
}

/// Geometry of the PUMA-class arm that the analytic inverse kinematics needs, derived once from
/// the chain (see `ik.rs` for how each number is used).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct IkGeometry {
    /// Wrist centre in joint frame 3 (m): fixed there, whatever joints 4-6 do.
    pub wrist_in_j3: Vector3<f64>,
    /// Wrist centre in the flange frame (m).
    pub wrist_in_flange: Vector3<f64>,
    /// Angle of the joint-2 axis about joint 1, in joint frame 1 before `Rz(theta_1)`... more
    /// exactly the direction `K_2 R e_z` in joint frame 1, as an angle in its xy plane (rad).
    pub joint2_axis_angle: f64,
    /// Signed distance of the arm plane (the plane joints 2 and 3 move the wrist in) from the
    /// joint-1 axis, measured along the joint-2 axis (m). `d3` for the standard PUMA.
    pub shoulder_offset_m: f64,
    /// +1 if joint 1's axis points along the base z axis (up), -1 otherwise.
    pub joint1_up_sign: f64,
    /// `K_3` rotation maps z to `joint3_axis_sign * z` (joints 2 and 3 are parallel).
    pub joint3_axis_sign: f64,
    /// sin of the twist `K_5 = Rx(wrist_twist_a)`: +1 or -1.
    pub sin_twist_a: f64,
    /// sin of the twist `K_6 = Rx(wrist_twist_b)`: +1 or -1.
    pub sin_twist_b: f64,
    /// Orientation of joint 4's axis relative to the forearm (elbow to wrist): +1 or -1.
    pub forearm_axis_sign: f64,
    /// Orientation of joint 6's axis relative to the flange z axis: +1 or -1.
    pub flange_axis_sign: f64,
    /// Elbow equation `A cos(theta3) + B sin(theta3) = C`: phase `atan2(B, A)` (rad).
    pub elbow_phase: f64,
    /// Elbow equation amplitude `hypot(A, B)` (m^2).
    pub elbow_amplitude: f64,
    /// `|t|^2 + |c|^2` of the elbow equation (m^2), see `ik.rs`.
    pub elbow_constant: f64,
}

/// The arm model: kinematic chain, inertias, motors, friction and limits.
///
/// The reference set ([`Model::puma560`]) at READY (the arm straight up) and at zero angles
/// (L-shaped): the flange is where Robotics Toolbox's `DH.Puma560` puts it (the reference
/// sheet `PUMA560.md` and `puma560_rtb.json`, m), at READY with the base's axes; the waist axis
/// is vertical, so gravity puts no torque on joint 1.
///
/// ```
/// use nalgebra::{Matrix3, Vector3};
/// use puma_model::{poses, Model};
/// let model = Model::puma560();
/// let ready = model.fk(&poses::ready());
/// let ready_m = Vector3::new(0.0203, -0.15005, 1.53543);
/// assert!((ready.translation.vector - ready_m).norm() < 1e-12);
/// assert!((ready.rotation.matrix() - Matrix3::identity()).norm() < 1e-12);
/// let zero = model.fk(&poses::zero());
/// assert!((zero.translation.vector - Vector3::new(0.4521, -0.15005, 1.10363)).norm() < 1e-12);
/// assert!(model.gravity(&poses::ready())[0].abs() < 1e-12);
/// ```
#[derive(Debug, Clone)]
pub struct Model {
    pub(crate) params: ArmParams,
    /// `K_i` without the base for i = 1 (the base is applied separately so it can change).
    pub(crate) pre_first: Pose,
    pub(crate) base: Pose,
    pub(crate) tool: Pose,
    /// `K_i`, base included in `placements[0]`.
    pub(crate) placements: [Pose; N_JOINTS],
    /// `Post_i`: link frame i in joint frame i.
    pub(crate) link_in_joint: [Pose; N_JOINTS],
    /// `Post_6` alone, to rebuild the flange transform when the tool changes.
    pub(crate) post_last: Pose,
    /// `F = Post_6 * tool`: the flange (tool) frame in joint frame 6.
    pub(crate) flange_in_j6: Pose,
    pub(crate) offsets_rad: JointVector,
    /// Link bodies from the file, in joint frames.
    pub(crate) link_bodies: [BodyInertia; N_JOINTS],
    /// Bodies used by the dynamics: links, plus the payload on body 6.
    pub(crate) bodies: [BodyInertia; N_JOINTS],
    /// Each body's first moment `m c` and inertia about its joint frame's origin (the
    /// composite-rigid-body algorithm's starting composites), kept with `bodies`.
    pub(crate) first_moments: [Vector3<f64>; N_JOINTS],
    pub(crate) inertias_about_origin: [crate::symmetric::Symmetric3; N_JOINTS],
    /// The rotations of `placements[1..]` as the dynamics applies them.
    pub(crate) twists: crate::placement::Twists,
    pub(crate) payload: Option<Payload>,
    /// The tool mounted with [`Model::mount_tool`], in this model's flange frame.
    pub(crate) mounted_tool: Option<crate::tool::MountedTool>,
    /// Joint-side armature `Jm G^2` (kg m^2), regardless of `motor_inertia`.
    pub(crate) armature_full: JointVector,
    /// Armature the dynamics uses: `armature_full` or zero.
    pub(crate) armature: JointVector,
    pub(crate) motor_inertia: bool,
    pub(crate) armature_override: Option<JointVector>,
    pub(crate) gravity: Vector3<f64>,
    pub(crate) gear_ratio: JointVector,
    pub(crate) viscous_joint: JointVector,
    pub(crate) coulomb_positive_joint: JointVector,
    pub(crate) coulomb_negative_joint: JointVector,
    pub(crate) static_positive_joint: JointVector,
    pub(crate) static_negative_joint: JointVector,
    pub(crate) lower_limits: JointVector,
    pub(crate) upper_limits: JointVector,
    pub(crate) ik: IkGeometry,
    /// Per joint `sign` of `q_ref = sign * q + offset` (+1 or -1).
    pub(crate) reference_sign: JointVector,
    /// Per joint `offset` of `q_ref = sign * q + offset` (rad).
    pub(crate) reference_offset_rad: JointVector,
    /// This set's base frame in the reference set's base frame.
    pub(crate) base_in_reference: Pose,
    /// This set's flange frame in the reference set's flange frame (a rotation).
    pub(crate) flange_in_reference: Rotation3<f64>,
}

fn rot_x(angle: f64) -> Pose {
    Pose::from_parts(
        Translation3::identity(),
        Rotation3::from_axis_angle(&Vector3::x_axis(), angle),
    )
}

fn trans(x: f64, y: f64, z: f64) -> Pose {
    Pose::from_parts(Translation3::new(x, y, z), Rotation3::identity())
}

/// Cleans a rotation built from `sin`/`cos` of multiples of pi/2 so that structure tests are
/// exact: entries within 1e-15 of 0 or ±1 are snapped.
fn snapped(pose: Pose) -> Pose {
    let mut m = *pose.rotation.matrix();
    for v in m.iter_mut() {
        for target in [-1.0, 0.0, 1.0] {
            if (*v - target).abs() < 1e-15 {
                *v = target;
            }
        }
    }
    Pose::from_parts(pose.translation, Rotation3::from_matrix_unchecked(m))
}

impl Model {
    /// The default model: standard-DH PUMA 560 (Robotics Toolbox `DH.Puma560`), motor inertia
    /// included, no payload, identity base and tool.
    pub fn puma560() -> Self {
        Self::from_params(ArmParams::puma560()).expect("built-in puma560 set is supported")
    }

    /// The Armstrong-Khatib-Burdick 1986 modified-DH model (the seed paper's reference \[1\]).
    pub fn akb() -> Self {
        Self::from_params(ArmParams::akb()).expect("built-in akb set is supported")
    }

    /// Builds a model from a validated parameter set. Fails if the kinematic structure is not a
    /// PUMA-class arm (joint 1 perpendicular to joint 2, joints 2 and 3 parallel, spherical
    /// wrist), which the analytic inverse kinematics needs.
    pub fn from_params(params: ArmParams) -> Result<Self, ParamError> {
        params.validate()?;
        let mut pre = [Pose::identity(); N_JOINTS];
        let mut post = [Pose::identity(); N_JOINTS];
        for (i, j) in params.joint.iter().enumerate() {
            let alpha = j.alpha_deg.to_radians();
            match params.convention {
                DhConvention::Standard => {
                    post[i] =
                        snapped(trans(0.0, 0.0, j.d_m) * trans(j.a_m, 0.0, 0.0) * rot_x(alpha));
                }
                DhConvention::Modified => {
                    pre[i] = snapped(rot_x(alpha) * trans(j.a_m, 0.0, 0.0));
                    post[i] = trans(0.0, 0.0, j.d_m);
                }
            }
        }
        let mut placements = [Pose::identity(); N_JOINTS];
        placements[0] = pre[0];
        for i in 1..N_JOINTS {
            placements[i] = snapped(post[i - 1] * pre[i]);
        }
        let flange_in_j6 = post[N_JOINTS - 1];

        let mut link_bodies = [BodyInertia::zero(); N_JOINTS];
        for (i, j) in params.joint.iter().enumerate() {
            let inertia = &j.inertia_kg_m2;
            let in_link = BodyInertia {
                mass_kg: j.mass_kg,
                com_m: Vector3::from(j.com_m),
                inertia_com_kg_m2: Matrix3::new(
                    inertia.xx, inertia.xy, inertia.xz, inertia.xy, inertia.yy, inertia.yz,
                    inertia.xz, inertia.yz, inertia.zz,
                ),
            };
            link_bodies[i] = in_link.transformed(&post[i]);
        }

        let per_joint = |f: &dyn Fn(&crate::params::JointParams) -> f64| {
            JointVector::from_iterator(params.joint.iter().map(f))
        };
        let gear_ratio = per_joint(&|j| j.gear_ratio);
        let armature_full = per_joint(&|j| j.rotor_inertia_kg_m2 * j.gear_ratio * j.gear_ratio);
        let viscous_joint =
            per_joint(&|j| j.viscous_motor_nm_s_per_rad * j.gear_ratio * j.gear_ratio);
        let coulomb_positive_joint =
            per_joint(&|j| j.coulomb_motor_nm.positive * j.gear_ratio.abs());
        let coulomb_negative_joint =
            per_joint(&|j| j.coulomb_motor_nm.negative * j.gear_ratio.abs());
        let static_positive_joint =
            per_joint(&|j| j.static_friction_motor_nm.positive * j.gear_ratio.abs());
        let static_negative_joint =
            per_joint(&|j| j.static_friction_motor_nm.negative * j.gear_ratio.abs());
        let lower_limits = per_joint(&|j| j.limits_deg[0].to_radians());
        let upper_limits = per_joint(&|j| j.limits_deg[1].to_radians());
        let offsets_rad = per_joint(&|j| j.offset_deg.to_radians());
        let reference_sign = per_joint(&|j| f64::from(j.to_reference.sign));
        let reference_offset_rad = per_joint(&|j| j.to_reference.offset_deg.to_radians());
        let frames = &params.reference_frames;
        let base_in_reference = Pose::from_parts(
            Translation3::from(Vector3::from(frames.base.xyz_m)),
            crate::reference::rotation_rpy_deg(frames.base.rpy_deg),
        );
        let flange_in_reference = crate::reference::rotation_rpy_deg(frames.flange_rpy_deg);

        let ik = IkGeometry::derive(&placements, &flange_in_j6, &pre[0])?;

        let mut model = Self {
            gravity: Vector3::from(params.gravity_m_s2),
            params,
            pre_first: pre[0],
            base: Pose::identity(),
            tool: Pose::identity(),
            placements,
            link_in_joint: post,
            post_last: post[N_JOINTS - 1],
            flange_in_j6,
            offsets_rad,
            link_bodies,
            bodies: link_bodies,
            first_moments: [Vector3::zeros(); N_JOINTS],
            inertias_about_origin: [crate::symmetric::Symmetric3::ZERO; N_JOINTS],
            twists: crate::placement::Twists::of(&placements),
            payload: None,
            mounted_tool: None,
            armature_full,
            armature: armature_full,
            motor_inertia: true,
            armature_override: None,
            gear_ratio,
            viscous_joint,
            coulomb_positive_joint,
            coulomb_negative_joint,
            static_positive_joint,
            static_negative_joint,
            lower_limits,
            upper_limits,
            ik,
            reference_sign,
            reference_offset_rad,
            base_in_reference,
            flange_in_reference,
        };
        model.rebuild();
        Ok(model)
    }

    fn rebuild(&mut self) {
        self.placements[0] = self.base * self.pre_first;
        self.flange_in_j6 = self.post_last * self.tool;
        self.ik.wrist_in_flange = self.ik_wrist_in_flange();
        self.bodies = self.link_bodies;
        if let Some(p) = self.payload {
            let payload_in_flange = BodyInertia {
                mass_kg: p.mass_kg,
                com_m: p.com_in_flange_m,
                inertia_com_kg_m2: p.inertia_com_kg_m2,
            };
            // The payload is given in the flange frame proper, not the tool frame: moving the
            // tool centre point does not move the mass.
            let payload_in_j6 = payload_in_flange.transformed(&self.post_last);
            self.bodies[N_JOINTS - 1] = self.bodies[N_JOINTS - 1].combined(&payload_in_j6);
        }
        self.first_moments = self.bodies.map(|b| b.first_moment());
        self.inertias_about_origin = self
            .bodies
            .map(|b| crate::symmetric::Symmetric3::from_upper(&b.inertia_about_origin()));
        self.armature = match self.armature_override {
            Some(a) => a,
            None if self.motor_inertia => self.armature_full,
            None => JointVector::zeros(),
        };
    }

    fn ik_wrist_in_flange(&self) -> Vector3<f64> {
        // The wrist centre lies on the axes of joints 5 and 6, so its flange coordinates do not
        // depend on q5, q6: evaluate at zero.
        let wrist_in_j4 =
            self.placements[3].inverse() * nalgebra::Point3::from(self.ik.wrist_in_j3);
        let j6_from_j4 = self.placements[4] * self.placements[5];
        (self.flange_in_j6.inverse() * (j6_from_j4.inverse() * wrist_in_j4)).coords
    }

    /// The parameter set the model was built from.
    pub fn params(&self) -> &ArmParams {
        &self.params
    }

    /// Base transform: the robot base frame in the world frame. Gravity is given in the world.
    pub fn base(&self) -> &Pose {
        &self.base
    }

    /// Sets the base transform (world from base).
    pub fn set_base(&mut self, world_from_base: Pose) {
        self.base = world_from_base;
        self.rebuild();
    }

    /// Tool transform: the tool frame in the flange frame (identity: tool = flange).
    pub fn tool(&self) -> &Pose {
        &self.tool
    }

    /// Sets the tool transform (flange from tool). All "flange" results then refer to the tool
    /// frame.
    pub fn set_tool(&mut self, flange_from_tool: Pose) {
        self.tool = flange_from_tool;
        self.rebuild();
    }

    /// Attaches (or with `None` removes) a payload at the flange.
    pub fn set_payload(&mut self, payload: Option<Payload>) {
        self.payload = payload;
        self.rebuild();
    }

    /// The payload attached at the flange, if any.
    pub fn payload(&self) -> Option<&Payload> {
        self.payload.as_ref()
    }

    /// Includes (default) or leaves out the motor rotor inertia `Jm G^2` in the inertia matrix,
    /// RNEA and forward dynamics.
    pub fn set_motor_inertia(&mut self, include: bool) {
        self.motor_inertia = include;
        self.armature_override = None;
        self.rebuild();
    }

    /// Sets the joint-side armature of each joint explicitly (kg m^2), e.g. zero for joints
    /// whose rotor a simulator models as a separate body behind a gear with backlash. Cleared by
    /// [`Model::set_motor_inertia`].
    pub fn set_armature(&mut self, armature_kg_m2: JointVector) {
        self.armature_override = Some(armature_kg_m2);
        self.rebuild();
    }

    /// Joint-side armature `Jm G^2` of the rotors (kg m^2), whether or not it is included.
    pub fn rotor_armature(&self) -> &JointVector {
        &self.armature_full
    }

    /// Whether the motor rotor inertia is included.
    pub fn motor_inertia(&self) -> bool {
        self.motor_inertia
    }

    /// Gravitational acceleration in the world frame (m/s^2).
    pub fn gravity_acceleration(&self) -> Vector3<f64> {
        self.gravity
    }

    /// Sets the gravitational acceleration (m/s^2, world frame).
    pub fn set_gravity_acceleration(&mut self, gravity_m_s2: Vector3<f64>) {
        self.gravity = gravity_m_s2;
    }

    /// Joint-side armature `Jm G^2` currently used (kg m^2); zero when motor inertia is off.
    pub fn armature(&self) -> &JointVector {
        &self.armature
    }

    /// Gear ratios G (motor angle per joint angle, signed).
    pub fn gear_ratio(&self) -> &JointVector {
        &self.gear_ratio
    }

    /// Lower soft joint limits (rad).
    pub fn lower_limits(&self) -> &JointVector {
        &self.lower_limits
    }

    /// Upper soft joint limits (rad).
    pub fn upper_limits(&self) -> &JointVector {
        &self.upper_limits
    }

    /// True if every joint is within its soft limits (inclusive, with `tolerance_rad` slack).
    pub fn within_limits(&self, q: &JointVector, tolerance_rad: f64) -> bool {
        (0..N_JOINTS).all(|i| {
            q[i] >= self.lower_limits[i] - tolerance_rad
                && q[i] <= self.upper_limits[i] + tolerance_rad
        })
    }

    /// Joint frame `joint_index` at a zero joint angle in joint frame `joint_index - 1` (in
    /// the world for the first joint, the base transform included): `K_i Rz(offset_i)`. The
    /// joint turns its frame about the frame's own z axis; this is what a URDF joint's origin
    /// or an MJCF body's placement is.
    pub fn joint_placement(&self, joint_index: usize) -> Pose {
        self.joint_step(joint_index, self.offsets_rad[joint_index])
    }

    /// Joint frame `joint_index` in joint frame `joint_index - 1` (the world for the first)
    /// with the joint at `q_rad`: [`Model::joint_placement`] turned by `q_rad` about its z
    /// axis, what a URDF joint's transform is (`/tf` publishes these).
    pub fn joint_transform(&self, joint_index: usize, q_rad: f64) -> Pose {
        self.joint_step(joint_index, q_rad + self.offsets_rad[joint_index])
    }

    /// The flange (tool) frame in joint frame 6.
    pub fn flange_in_joint6(&self) -> &Pose {
        &self.flange_in_j6
    }

    /// Bodies used by the dynamics (links plus payload), in joint frames.
    pub fn bodies(&self) -> &[BodyInertia; N_JOINTS] {
        &self.bodies
    }

    /// Joint names from the parameter file.
    pub fn joint_name(&self, joint_index: usize) -> &str {
        &self.params.joint[joint_index].name
    }

    /// Joint-side viscous friction coefficients `B G^2` (N m s/rad).
    pub fn viscous_friction(&self) -> &JointVector {
        &self.viscous_joint
    }

    /// Joint-side Coulomb friction levels `Tc |G|` for positive and negative velocity (N m; the
    /// negative-direction level is signed, normally negative).
    pub fn coulomb_friction(&self) -> (&JointVector, &JointVector) {
        (&self.coulomb_positive_joint, &self.coulomb_negative_joint)
    }

    /// Joint-side static (breakaway) friction levels for positive and negative motion (N m,
    /// signed like [`Model::coulomb_friction`]).
    pub fn static_friction(&self) -> (&JointVector, &JointVector) {
        (&self.static_positive_joint, &self.static_negative_joint)
    }

    /// Sines and cosines of the six DH angles `q + offset`, computed four lanes at a time (the
    /// trigonometry is a third of the cost of every routine; `wide`'s vector `sin_cos` agrees
    /// with `f64::sin_cos` to 2e-16).
    #[inline(always)]
    pub(crate) fn joint_trig(&self, q: &JointVector) -> JointTrig {
        let t = q + self.offsets_rad;
        let (s0, c0) = wide::f64x4::from([t[0], t[1], t[2], t[3]]).sin_cos();
        let (s1, c1) = wide::f64x4::from([t[4], t[5], 0.0, 0.0]).sin_cos();
        let (s0, c0, s1, c1) = (s0.to_array(), c0.to_array(), s1.to_array(), c1.to_array());
        JointTrig {
            sin: [s0[0], s0[1], s0[2], s0[3], s1[0], s1[1]],
            cos: [c0[0], c0[1], c0[2], c0[3], c1[0], c1[1]],
        }
    }

    /// Joint frame i in joint frame i-1 (world for i = 0), `K_i Rz(theta_i)`, from the joint
    /// angle's sine and cosine.
    #[inline(always)]
    pub(crate) fn joint_step_sc(&self, i: usize, s: f64, c: f64) -> Pose {
        let k = &self.placements[i];
        let r = k.rotation.matrix();
        let c0 = r.column(0);
        let c1 = r.column(1);
        let m =
            Matrix3::from_columns(&[c0 * c + c1 * s, c1 * c - c0 * s, r.column(2).into_owned()]);
        Pose::from_parts(k.translation, Rotation3::from_matrix_unchecked(m))
    }

    /// Joint frame i in joint frame i-1 for the DH angle `theta` (rad).
    #[inline(always)]
    pub(crate) fn joint_step(&self, i: usize, theta: f64) -> Pose {
        let (s, c) = theta.sin_cos();
        self.joint_step_sc(i, s, c)
    }
}

/// Sines and cosines of the six DH joint angles.
#[derive(Debug, Clone, Copy)]
pub(crate) struct JointTrig {
    pub sin: [f64; N_JOINTS],
    pub cos: [f64; N_JOINTS],
}

impl JointTrig {
    /// Joint frame i in joint frame i-1.
    #[inline(always)]
    pub fn step(&self, model: &Model, i: usize) -> Pose {
        model.joint_step_sc(i, self.sin[i], self.cos[i])
    }
}

impl IkGeometry {
    fn derive(
        placements: &[Pose; N_JOINTS],
        flange_in_j6: &Pose,
        pre_first: &Pose,
    ) -> Result<Self, ParamError> {
        let tol = 1e-9;
        let ez = Vector3::z();
        let structure = |msg: String| Err(ParamError::Structure(msg));

        // Wrist centre: intersection of joint 4's axis (z of joint frame 4) with joint 5's axis
        // (z of joint frame 5, expressed in joint frame 4 at q5 = 0).
        let k5 = &placements[4];
        let p2 = k5.translation.vector;
        let d2 = k5.rotation * ez;
        let b = ez.dot(&d2);
        let denom = 1.0 - b * b;
        if denom < 1e-12 {
            return structure("joints 4 and 5 are parallel: the wrist is not spherical".into());
        }
        let w0 = -p2;
        let d = ez.dot(&w0);
        let e = d2.dot(&w0);
        let t1 = (b * e - d) / denom;
        let t2 = (e - b * d) / denom;
        let on4 = ez * t1;
        let on5 = p2 + d2 * t2;
        if (on4 - on5).norm() > tol {
            return structure(format!(
                "joints 4 and 5 axes miss each other by {:.3e} m: the wrist is not spherical",
                (on4 - on5).norm()
            ));
        }
        let wrist_in_j4 = on4;
        let wrist_in_j5 = k5.inverse() * nalgebra::Point3::from(wrist_in_j4);
        let wrist_in_j6 = placements[5].inverse() * wrist_in_j5;
        if wrist_in_j6.x.hypot(wrist_in_j6.y) > tol {
            return structure("joint 6's axis does not pass through the wrist centre".into());
        }
        let wrist_in_j3 = (placements[3] * nalgebra::Point3::from(wrist_in_j4)).coords;
        let wrist_in_flange = (flange_in_j6.inverse() * wrist_in_j6).coords;

        let twist = |k: &Pose, which: &str| -> Result<f64, ParamError> {
            let m = k.rotation.matrix();
            for s in [1.0, -1.0] {
                let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -s, 0.0, s, 0.0);
                if (m - rx).abs().max() < 1e-12 {
                    return Ok(s);
                }
            }
            Err(ParamError::Structure(format!(
                "{which} is not a pure +-90 deg twist about x (spherical wrist in DH form)"
            )))
        };
        let sin_twist_a = twist(&placements[4], "the joint 4-5 twist")?;
        let sin_twist_b = twist(&placements[5], "the joint 5-6 twist")?;

        // Joint 2's axis in joint frame 1 must be perpendicular to joint 1's axis.
        let k2 = &placements[1];
        let h = k2.rotation * ez;
        if h.z.abs() > tol {
            return structure("joint 2 is not perpendicular to joint 1".into());
        }
        let k3 = &placements[2];
        let a3 = k3.rotation * ez;
        let joint3_axis_sign = if (a3 - ez).norm() < tol {
            1.0
        } else if (a3 + ez).norm() < tol {
            -1.0
        } else {
            return structure("joints 2 and 3 are not parallel".into());
        };
        let shoulder_offset_m = h.dot(&k2.translation.vector)
            + k3.translation.vector.z
            + joint3_axis_sign * wrist_in_j3.z;
        let joint1_up_sign = if (pre_first.rotation * ez).z >= 0.0 {
            1.0
        } else {
            -1.0
        };

        let a4 = placements[3].rotation * ez;
        let forearm = Vector3::new(wrist_in_j3.x, wrist_in_j3.y, 0.0);
        let forearm_axis_sign = if a4.dot(&forearm) >= 0.0 { 1.0 } else { -1.0 };
        let flange_axis_sign = if (flange_in_j6.rotation * ez).z >= 0.0 {
            1.0
        } else {
            -1.0
        };

        // Elbow: with t = K_3 translation (xy), M the xy block of K_3's rotation and c the wrist
        // centre in joint frame 3 (xy), |t + M R(theta3) c|^2 = |u|^2 reduces to
        // A cos(theta3) + B sin(theta3) = (|u|^2 - |t|^2 - |c|^2) / 2 with g = M^T t.
        let t = nalgebra::Vector2::new(k3.translation.vector.x, k3.translation.vector.y);
        let m3 = k3.rotation.matrix().fixed_view::<2, 2>(0, 0).into_owned();
        let g = m3.transpose() * t;
        let c = nalgebra::Vector2::new(wrist_in_j3.x, wrist_in_j3.y);
        let elbow_a = g.dot(&c);
        let elbow_b = g.y * c.x - g.x * c.y;

        Ok(Self {
            wrist_in_j3,
            wrist_in_flange,
            joint2_axis_angle: h.y.atan2(h.x),
            shoulder_offset_m,
            joint1_up_sign,
            joint3_axis_sign,
            sin_twist_a,
            sin_twist_b,
            forearm_axis_sign,
            flange_axis_sign,
            elbow_phase: elbow_b.atan2(elbow_a),
            elbow_amplitude: elbow_a.hypot(elbow_b),
            elbow_constant: t.norm_squared() + c.norm_squared(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standard_geometry_matches_dh_table() {
        let m = Model::puma560();
        // Wrist centre in joint frame 3 of the standard model is (a3, d4, d3) (derivation in
        // ik.rs); shoulder offset is d3.
        let w = m.ik.wrist_in_j3;
        assert!(
            (w - Vector3::new(0.0203, 0.4318, 0.15005)).norm() < 1e-12,
            "{w}"
        );
        assert!((m.ik.shoulder_offset_m - 0.15005).abs() < 1e-12);
        assert!(m.ik.wrist_in_flange.norm() < 1e-12);
        assert_eq!(m.ik.sin_twist_a, 1.0);
        assert_eq!(m.ik.sin_twist_b, -1.0);
    }

    #[test]
    fn akb_geometry_has_same_shoulder_offset_magnitude() {
        let m = Model::akb();
        // d2 + d3 of the modified-DH table: 0.2435 - 0.0934 = 0.1501 m.
        assert!(
            (m.ik.shoulder_offset_m.abs() - 0.1501).abs() < 1e-12,
            "{}",
            m.ik.shoulder_offset_m
        );
    }

    #[test]
    fn payload_combines_by_parallel_axis() {
        let a = BodyInertia {
            mass_kg: 1.0,
            com_m: Vector3::new(0.0, 0.0, 0.0),
            inertia_com_kg_m2: Matrix3::zeros(),
        };
        let b = BodyInertia {
            mass_kg: 1.0,
            com_m: Vector3::new(0.0, 0.0, 2.0),
            inertia_com_kg_m2: Matrix3::zeros(),
        };
        let c = a.combined(&b);
        assert_eq!(c.mass_kg, 2.0);
        assert!((c.com_m - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-15);
        // Two unit point masses 1 m either side of the centre: Ixx = Iyy = 2, Izz = 0.
        assert!(
            (c.inertia_com_kg_m2 - Matrix3::from_diagonal(&Vector3::new(2.0, 2.0, 0.0))).norm()
                < 1e-12
        );
    }
}
