//! Tools: what is mounted on the flange, as a file (`tools/*.toml`) and as the model uses it.
//!
//! A tool file describes the assembly a lab bolts to the flange: an optional wrist
//! force/torque sensor (where its measuring frame is, and its own mass, which the arm carries
//! but the sensor does not see), the body the sensor carries (mass, centre of mass, inertia),
//! the tool centre point and the geometry that touches the world (a sphere about the tool
//! centre point). Coordinates are in the reference set's flange frame (see
//! [`crate::reference`]), so one tool file fits the arm whatever parameter set describes it;
//! [`Model::mount_tool`] rewrites them into the model's own flange frame, sets the tool
//! transform (so [`Model::fk`] and the Jacobians answer at the tool centre point) and adds the
//! masses to the last link.
//!
//! The sensor's reading of a carried body at rest is its weight; [`MountedTool::weight_at_sensor`]
//! is that wrench, what gravity compensation subtracts.

use nalgebra::{Matrix3, Rotation3, Translation3, Vector3};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::model::{BodyInertia, Payload};
use crate::params::{InertiaParams, Placement};
use crate::wrench::Wrench;
use crate::{Model, Pose};

/// The built-in probe: a 0.5 kg, 0.10 m rod with a 5 mm spherical tip on an ATI Gamma sensor.
pub const PROBE_TOML: &str = include_str!("../tools/probe.toml");

/// A wrist force/torque sensor between the flange and the tool, as the tool file gives it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorMount {
    /// The sensor's measuring frame in the flange frame.
    pub frame: Placement,
    /// The sensor's own mass, carried by the arm and not seen by its gauges (kg).
    pub mass_kg: f64,
    /// Its centre of mass in the flange frame (m).
    pub com_m: [f64; 3],
}

/// A rigid body's mass properties as the tool file gives them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BodyParams {
    /// Mass (kg).
    pub mass_kg: f64,
    /// Centre of mass in the flange frame (m).
    pub com_m: [f64; 3],
    /// Inertia about the centre of mass, flange-frame axes (kg m^2).
    pub inertia_kg_m2: InertiaParams,
}

/// The part of the tool that touches the world.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TipParams {
    /// Radius of the spherical tip centred on the tool centre point (m).
    pub sphere_radius_m: f64,
}

/// A tool file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tool {
    /// Name of the tool.
    pub name: String,
    /// The wrist force/torque sensor it is mounted on, if any.
    #[serde(default)]
    pub sensor: Option<SensorMount>,
    /// The body beyond the sensor (or the whole tool without one).
    pub body: BodyParams,
    /// The tool centre point in the flange frame.
    pub tcp: Placement,
    /// The contact geometry.
    pub tip: TipParams,
}

/// Why a tool file was refused: what, where, the value.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ToolError {
    /// Not TOML, or not the schema.
    #[error("tool file is not valid: {0}")]
    Syntax(String),
    /// The file could not be read.
    #[error("cannot read tool file {path}: {reason}")]
    Io {
        /// Path as given.
        path: String,
        /// OS error text.
        reason: String,
    },
    /// A number is NaN or infinite.
    #[error("tool {tool}: {field} = {value} is not a finite number")]
    NotFinite {
        /// Tool name.
        tool: String,
        /// Field as in the file.
        field: &'static str,
        /// The value.
        value: f64,
    },
    /// A value outside its physical range.
    #[error("tool {tool}: {field} = {value} {reason}")]
    OutOfRange {
        /// Tool name.
        tool: String,
        /// Field as in the file.
        field: &'static str,
        /// The value.
        value: f64,
        /// What it must be.
        reason: &'static str,
    },
}

/// Inertia tensor from the file's components (kg m^2).
fn inertia_matrix(i: &InertiaParams) -> Matrix3<f64> {
    Matrix3::new(i.xx, i.xy, i.xz, i.xy, i.yy, i.yz, i.xz, i.yz, i.zz)
}

fn placement_pose(p: &Placement) -> Pose {
    Pose::from_parts(
        Translation3::from(Vector3::from(p.xyz_m)),
        crate::reference::rotation_rpy_deg(p.rpy_deg),
    )
}

impl Tool {
    /// The built-in probe (`tools/probe.toml`).
    pub fn probe() -> Self {
        Self::from_toml_str(PROBE_TOML).expect("the built-in probe file is valid")
    }

    /// Parses and validates a tool file.
    pub fn from_toml_str(text: &str) -> Result<Self, ToolError> {
        let tool: Tool = toml::from_str(text).map_err(|e| ToolError::Syntax(e.to_string()))?;
        tool.validate()?;
        Ok(tool)
    }

    /// Reads, parses and validates a tool file.
    pub fn from_file(path: &std::path::Path) -> Result<Self, ToolError> {
        let text = std::fs::read_to_string(path).map_err(|e| ToolError::Io {
            path: path.display().to_string(),
            reason: e.to_string(),
        })?;
        Self::from_toml_str(&text)
    }

    /// A built-in tool by name (`probe`), or a tool file's path.
    pub fn load(name_or_path: &str) -> Result<Self, ToolError> {
        match name_or_path {
            "probe" => Ok(Self::probe()),
            path => Self::from_file(std::path::Path::new(path)),
        }
    }

    /// Checks every number: finite, masses not negative, inertia a physical tensor (positive
    /// semi-definite, principal moments obeying the triangle inequality), tip radius positive.
    pub fn validate(&self) -> Result<(), ToolError> {
        let finite = |field: &'static str, value: f64| {
            if value.is_finite() {
                Ok(())
            } else {
                Err(ToolError::NotFinite {
                    tool: self.name.clone(),
                    field,
                    value,
                })
            }
        };
        let range = |field: &'static str, value: f64, ok: bool, reason: &'static str| {
            if ok {
                Ok(())
            } else {
                Err(ToolError::OutOfRange {
                    tool: self.name.clone(),
                    field,
                    value,
                    reason,
                })
            }
        };
        let b = &self.body;
        finite("body.mass_kg", b.mass_kg)?;
        range(
            "body.mass_kg",
            b.mass_kg,
            b.mass_kg >= 0.0,
            "must not be negative",
        )?;
        for (field, v) in [("body.com_m", b.com_m), ("tcp.xyz_m", self.tcp.xyz_m)] {
            for x in v {
                finite(field, x)?;
            }
        }
        for x in self.tcp.rpy_deg {
            finite("tcp.rpy_deg", x)?;
        }
        let i = &b.inertia_kg_m2;
        for (field, v) in [
            ("body.inertia_kg_m2.xx", i.xx),
            ("body.inertia_kg_m2.yy", i.yy),
            ("body.inertia_kg_m2.zz", i.zz),
            ("body.inertia_kg_m2.xy", i.xy),
            ("body.inertia_kg_m2.yz", i.yz),
            ("body.inertia_kg_m2.xz", i.xz),
        ] {
            finite(field, v)?;
        }
        // A physical inertia tensor: eigenvalues (principal moments) not negative, and each no
        // larger than the sum of the other two.
        let principal = inertia_matrix(i).symmetric_eigenvalues();
        let tolerance = 1e-12 * (1.0 + principal.amax());
        for k in 0..3 {
            let (a, b2, c) = (principal[k], principal[(k + 1) % 3], principal[(k + 2) % 3]);
            range(
                "body.inertia_kg_m2",
                a,
                a >= -tolerance,
                "is a negative principal moment",
            )?;
            range(
                "body.inertia_kg_m2",
                a,
                a <= b2 + c + tolerance,
                "is a principal moment larger than the sum of the other two",
            )?;
        }
        let r = self.tip.sphere_radius_m;
        finite("tip.sphere_radius_m", r)?;
        range("tip.sphere_radius_m", r, r > 0.0, "must be positive")?;
        if let Some(s) = &self.sensor {
            finite("sensor.mass_kg", s.mass_kg)?;
            range(
                "sensor.mass_kg",
                s.mass_kg,
                s.mass_kg >= 0.0,
                "must not be negative",
            )?;
            for x in s.frame.xyz_m.iter().chain(&s.frame.rpy_deg).chain(&s.com_m) {
                finite("sensor", *x)?;
            }
        }
        Ok(())
    }
}

/// A tool as mounted on a model: every figure in the model's own flange frame.
#[derive(Debug, Clone, PartialEq)]
pub struct MountedTool {
    /// Tool name.
    pub name: String,
    /// The tool centre point in the flange frame (the model's tool transform).
    pub flange_from_tcp: Pose,
    /// The sensor's measuring frame in the flange frame (the flange itself without a sensor).
    pub flange_from_sensor: Pose,
    /// Whether a wrist sensor is mounted.
    pub has_sensor: bool,
    /// What the sensor carries, in the sensor's measuring frame.
    pub carried: BodyInertia,
    /// The sensor's own body, in the flange frame (zero mass without a sensor).
    pub sensor_body: BodyInertia,
    /// Radius of the spherical tip about the tool centre point (m).
    pub tip_radius_m: f64,
}

impl MountedTool {
    /// `tool`'s figures rewritten from the reference flange frame into a flange frame that
    /// the reference flange frame sees rotated by `flange_in_reference` (same origin).
    pub fn new(tool: &Tool, flange_in_reference: &Rotation3<f64>) -> Self {
        // Reference-flange coordinates to own-flange coordinates.
        let own_from_ref =
            Pose::from_parts(Translation3::identity(), flange_in_reference.inverse());
        let flange_from_tcp = own_from_ref * placement_pose(&tool.tcp);
        let (flange_from_sensor, sensor_body) = match &tool.sensor {
            Some(s) => (
                own_from_ref * placement_pose(&s.frame),
                BodyInertia {
                    mass_kg: s.mass_kg,
                    com_m: Vector3::from(s.com_m),
                    inertia_com_kg_m2: Matrix3::zeros(),
                }
                .transformed(&own_from_ref),
            ),
            None => (Pose::identity(), BodyInertia::zero()),
        };
        let carried_in_flange = BodyInertia {
            mass_kg: tool.body.mass_kg,
            com_m: Vector3::from(tool.body.com_m),
            inertia_com_kg_m2: inertia_matrix(&tool.body.inertia_kg_m2),
        }
        .transformed(&own_from_ref);
        Self {
            name: tool.name.clone(),
            flange_from_tcp,
            flange_from_sensor,
            has_sensor: tool.sensor.is_some(),
            carried: carried_in_flange.transformed(&flange_from_sensor.inverse()),
            sensor_body,
            tip_radius_m: tool.tip.sphere_radius_m,
        }
    }

    /// The whole assembly (sensor body and carried body) as a flange payload.
    pub fn payload(&self) -> Payload {
        let total = self
            .carried
            .transformed(&self.flange_from_sensor)
            .combined(&self.sensor_body);
        Payload {
            mass_kg: total.mass_kg,
            com_in_flange_m: total.com_m,
            inertia_com_kg_m2: total.inertia_com_kg_m2,
        }
    }

    /// The sensor's measuring frame in the tool centre point's frame.
    pub fn tcp_from_sensor(&self) -> Pose {
        self.flange_from_tcp.inverse() * self.flange_from_sensor
    }

    /// What the sensor reads from the carried body's weight alone, at rest, in its own axes
    /// about its origin: `f = m R^T g`, `m = c x f`. `world_from_sensor` is the sensor frame's
    /// rotation in the world, `gravity_m_s2` the gravity acceleration in the world.
    pub fn weight_at_sensor(
        &self,
        world_from_sensor: &Rotation3<f64>,
        gravity_m_s2: &Vector3<f64>,
    ) -> Wrench {
        let force = world_from_sensor.inverse() * (gravity_m_s2 * self.carried.mass_kg);
        Wrench::force_at(force, self.carried.com_m)
    }
}

/// The tool centre point at `position_m` (base frame) with the tool's z axis pointing straight
/// down (base `-z`, its x axis along base `x`): the posture of contact tasks on a horizontal
/// surface.
pub fn tool_down_at(position_m: [f64; 3]) -> Pose {
    Pose::from_parts(
        Vector3::from(position_m).into(),
        Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI),
    )
}

impl Model {
    /// Mounts `tool`: the tool transform becomes its tool centre point (so [`Model::fk`] and
    /// the Jacobians answer there), its sensor and carried body join the last link as a payload,
    /// and [`Model::mounted_tool`] answers with its figures in this model's flange frame.
    /// Replaces any payload set before.
    pub fn mount_tool(&mut self, tool: &Tool) {
        let mounted = MountedTool::new(tool, self.flange_in_reference());
        self.set_payload(Some(mounted.payload()));
        self.set_tool(mounted.flange_from_tcp);
        self.mounted_tool = Some(mounted);
    }

    /// The tool mounted with [`Model::mount_tool`], if any.
    pub fn mounted_tool(&self) -> Option<&MountedTool> {
        self.mounted_tool.as_ref()
    }

    /// Replaces the mass and centre of mass (sensor frame, m) of what the mounted tool's
    /// sensor carries, its rotational inertia kept: the figures a tool identification found
    /// rather than the tool file's. The dynamics follow (the payload is rebuilt in place, no
    /// heap). Returns `false`, changing nothing, when no tool is mounted.
    #[must_use]
    pub fn set_carried_load(&mut self, mass_kg: f64, com_in_sensor_m: Vector3<f64>) -> bool {
        let Some(mounted) = self.mounted_tool.as_mut() else {
            return false;
        };
        mounted.carried.mass_kg = mass_kg;
        mounted.carried.com_m = com_in_sensor_m;
        let payload = mounted.payload();
        self.set_payload(Some(payload));
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::JointVector;
    use nalgebra::Point3;

    #[test]
    fn a_carried_load_replaced_moves_the_weight_and_the_gravity_torques() {
        let mut model = Model::puma560();
        assert!(
            !model.set_carried_load(1.0, Vector3::zeros()),
            "no tool mounted"
        );
        model.mount_tool(&Tool::probe());
        let q = JointVector::new(0.3, -0.6, 0.4, 0.2, 0.9, -0.4);
        let before = model.gravity(&q);
        let mounted = model.mounted_tool().unwrap().clone();
        let com = mounted.carried.com_m + Vector3::new(0.0, 0.02, 0.0);
        assert!(model.set_carried_load(mounted.carried.mass_kg + 0.4, com));
        let after = model.gravity(&q);
        // The change is the gravity torque of the difference: 0.4 kg at the old centre of mass
        // plus the old mass moved by 2 cm, computed as a point payload of its own.
        let world_from_sensor = model.fk(&q) * model.mounted_tool().unwrap().tcp_from_sensor();
        let w = model
            .mounted_tool()
            .unwrap()
            .weight_at_sensor(&world_from_sensor.rotation, &model.gravity_acceleration());
        assert!((w.force_n.norm() - (mounted.carried.mass_kg + 0.4) * 9.81).abs() < 0.05);
        let extra = |m: f64, c: Vector3<f64>| {
            let mut r = Model::puma560();
            r.set_tool(mounted.flange_from_tcp);
            let in_flange = mounted.flange_from_sensor * nalgebra::Point3::from(c);
            r.set_payload(Some(Payload {
                mass_kg: m,
                com_in_flange_m: in_flange.coords,
                inertia_com_kg_m2: nalgebra::Matrix3::zeros(),
            }));
            r.gravity(&q) - Model::puma560().gravity(&q)
        };
        let expected = before + extra(mounted.carried.mass_kg + 0.4, com)
            - extra(mounted.carried.mass_kg, mounted.carried.com_m);
        assert!((after - expected).amax() < 1e-9, "{after} vs {expected}");
    }

    #[test]
    fn the_probe_loads_and_mounts() {
        let tool = Tool::probe();
        let mut model = Model::puma560();
        let q = JointVector::new(0.1, -0.6, 0.4, 0.2, 0.9, -0.3);
        let flange = model.fk(&q);
        model.mount_tool(&tool);
        let tcp = model.fk(&q);
        // The tool centre point lies 0.1283 m along the flange's z axis.
        let expected = flange * Point3::new(0.0, 0.0, 0.1283);
        assert!((tcp.translation.vector - expected.coords).norm() < 1e-12);
        let payload = model.payload().expect("mounted");
        assert!((payload.mass_kg - 0.755).abs() < 1e-12);
        // Centre of mass of the assembly: (0.255 * 0.01665 + 0.5 * 0.0833) / 0.755 on z.
        let z = (0.255 * 0.01665 + 0.5 * 0.0833) / 0.755;
        assert!((payload.com_in_flange_m - Vector3::new(0.0, 0.0, z)).norm() < 1e-12);
        let m = model.mounted_tool().expect("mounted");
        // The carried body's centre of mass in the sensor frame: 0.0833 - 0.0333 above it.
        assert!((m.carried.com_m - Vector3::new(0.0, 0.0, 0.05)).norm() < 1e-12);
    }

    #[test]
    fn the_payload_stays_at_the_flange_whatever_the_tool_transform() {
        // The payload's centre of mass is given in the flange frame: moving the tool centre
        // point must not move the mass (gravity torques unchanged).
        let q = JointVector::new(0.3, -0.5, 0.7, 0.4, 1.0, 0.2);
        let mut a = Model::puma560();
        let payload = Payload {
            mass_kg: 2.0,
            com_in_flange_m: Vector3::new(0.01, 0.0, 0.05),
            inertia_com_kg_m2: Matrix3::identity() * 1e-3,
        };
        a.set_payload(Some(payload));
        let mut b = a.clone();
        b.set_tool(Pose::translation(0.0, 0.0, 0.2));
        assert!((a.gravity(&q) - b.gravity(&q)).norm() < 1e-12);
    }

    #[test]
    fn weight_at_sensor_is_the_weight_and_its_moment() {
        let m = MountedTool::new(&Tool::probe(), &Rotation3::identity());
        let g = Vector3::new(0.0, 0.0, -9.81);
        // Sensor pointing down (z along world -z): the weight pulls along the sensor's +z.
        let down = Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let w = m.weight_at_sensor(&down, &g);
        assert!((w.force_n - Vector3::new(0.0, 0.0, 0.5 * 9.81)).norm() < 1e-12);
        assert!(w.torque_nm.norm() < 1e-12, "com on the axis: no moment");
        // Sensor horizontal (z along world x): the moment is m g times the lever 0.05 m.
        let side = Rotation3::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
        let w = m.weight_at_sensor(&side, &g);
        assert!((w.torque_nm.norm() - 0.5 * 9.81 * 0.05).abs() < 1e-12);
    }

    #[test]
    fn bad_tool_files_name_the_field() {
        let cases = [
            ("mass_kg = 0.5", "mass_kg = -1.0", "body.mass_kg"),
            (
                "sphere_radius_m = 0.005",
                "sphere_radius_m = 0.0",
                "tip.sphere_radius_m",
            ),
            (
                "xx = 4.292e-4, yy = 4.292e-4, zz = 2.5e-5",
                "xx = 1e-4, yy = 1e-4, zz = 5e-4",
                "body.inertia_kg_m2",
            ),
            ("mass_kg = 0.255", "mass_kg = nan", "sensor.mass_kg"),
        ];
        for (from, to, field) in cases {
            let text = PROBE_TOML.replacen(from, to, 1);
            assert_ne!(text, PROBE_TOML, "{from}");
            let err = Tool::from_toml_str(&text).expect_err(to).to_string();
            assert!(err.contains(field), "{to}: {err}");
        }
        let err = Tool::from_toml_str("name = 1").unwrap_err();
        assert!(matches!(err, ToolError::Syntax(_)));
        let err = Tool::load("/nonexistent/tool.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("/nonexistent/tool.toml"), "{err}");
    }
}
