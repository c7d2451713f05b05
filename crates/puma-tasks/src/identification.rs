//! The load a wrist sensor carries, from its readings at rest in a few orientations: the
//! classic static identification (e.g. Kubus, Kröger, Wahl, "On-line estimation of inertial
//! parameters using a recursive total least-squares approach", IROS 2008, its static part).
//!
//! At rest the sensor reads the carried body's weight and its own bias, in its own axes:
//! `f = m g_s + b_f`, `t = c x (m g_s) + b_t = -[g_s]x (m c) + b_t`, with `g_s = R^T g` the
//! gravity acceleration in the sensor frame (`R` the sensor's orientation in the world). Both
//! are linear in the ten unknowns `[m, b_f, m c, b_t]`; with readings in three or more
//! orientations whose gravity directions span space, least squares (SVD) finds them. The
//! residuals tell how well the model fits (noise, a cable pulling, contact).

use nalgebra::{DMatrix, DVector, Matrix3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::TaskError;

/// One averaged reading at rest: the sensor frame's orientation in the world and its raw
/// reading `[Fx, Fy, Fz, Tx, Ty, Tz]` (N, N m, before any tare).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestReading {
    /// World from sensor.
    pub world_from_sensor: Rotation3<f64>,
    /// The reading.
    pub reading: [f64; 6],
}

/// What the identification found.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LoadEstimate {
    /// Mass the sensor carries (kg).
    pub mass_kg: f64,
    /// Its centre of mass in the sensor's frame (m).
    pub com_in_sensor_m: [f64; 3],
    /// The sensor's bias (sensor frame, N, N m).
    pub bias: [f64; 6],
    /// RMS residual of the forces (N) and of the moments (N m) over the readings.
    pub residual_force_rms_n: f64,
    /// See `residual_force_rms_n`.
    pub residual_torque_rms_nm: f64,
    /// Readings used.
    pub readings: usize,
}

/// What `identify-tool` returns: the load found, the tool file's figures next to it, and
/// whether the loop now uses the load found (and the tare made with it).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ToolIdentification {
    /// The load and the bias found.
    pub found: LoadEstimate,
    /// The carried mass the tool file gives (kg), when a tool is mounted.
    pub file_mass_kg: Option<f64>,
    /// The carried body's centre of mass the tool file gives (sensor frame, m).
    pub file_com_in_sensor_m: Option<[f64; 3]>,
    /// Whether the loop's model took the load found (`apply`), and was tared with it.
    pub applied: bool,
    /// The tare after applying it.
    pub tare: Option<crate::wire::TareSummary>,
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The carried load and the bias from `readings` under `gravity_m_s2` (world). Fails when the
/// orientations do not span enough gravity directions (fewer than three, or all about one
/// axis) or the mass found is not positive.
pub fn identify_load(
    readings: &[RestReading],
    gravity_m_s2: &Vector3<f64>,
) -> Result<LoadEstimate, TaskError> {
    if readings.len() < 3 {
        return Err(TaskError::infeasible(format!(
            "{} readings: the load needs at least three orientations",
            readings.len()
        )));
    }
    let rows = 6 * readings.len();
    let mut a = DMatrix::<f64>::zeros(rows, 10);
    let mut b = DVector::<f64>::zeros(rows);
    for (k, r) in readings.iter().enumerate() {
        let g_s = r.world_from_sensor.inverse() * gravity_m_s2;
        let minus_skew = -skew(&g_s);
        for i in 0..3 {
            // Force rows: m g_s + b_f.
            a[(6 * k + i, 0)] = g_s[i];
            a[(6 * k + i, 1 + i)] = 1.0;
            // Torque rows: -[g_s]x (m c) + b_t.
            for j in 0..3 {
                a[(6 * k + 3 + i, 4 + j)] = minus_skew[(i, j)];
            }
            a[(6 * k + 3 + i, 7 + i)] = 1.0;
            b[6 * k + i] = r.reading[i];
            b[6 * k + 3 + i] = r.reading[3 + i];
        }
    }
    let svd = a.clone().svd(true, true);
    let largest = svd.singular_values.max();
    let smallest = svd.singular_values.min();
    // The gravity directions must span space: with only two, one component of m c is
    // indistinguishable from the torque bias.
    let conditioned = smallest > 1e-3 * largest;
    if !conditioned {
        return Err(TaskError::infeasible(format!(
            "the poses do not turn gravity enough in the sensor frame (condition {:.1e}): tilt \
             the wrist further",
            largest / smallest.max(f64::MIN_POSITIVE)
        )));
    }
    let x = svd
        .solve(&b, 1e-12)
        .map_err(|e| TaskError::infeasible(format!("least squares failed: {e}")))?;
    let mass_kg = x[0];
    if !(mass_kg.is_finite() && mass_kg > 0.0) {
        return Err(TaskError::infeasible(format!(
            "the mass found is {mass_kg:.4} kg: is the tool touching something?"
        )));
    }
    let com = Vector3::new(x[4], x[5], x[6]) / mass_kg;
    let residual = &a * &x - &b;
    let (mut f2, mut t2) = (0.0, 0.0);
    for k in 0..readings.len() {
        for i in 0..3 {
            f2 += residual[6 * k + i].powi(2);
            t2 += residual[6 * k + 3 + i].powi(2);
        }
    }
    let n = (3 * readings.len()) as f64;
    Ok(LoadEstimate {
        mass_kg,
        com_in_sensor_m: com.into(),
        bias: [x[1], x[2], x[3], x[7], x[8], x[9]],
        residual_force_rms_n: (f2 / n).sqrt(),
        residual_torque_rms_nm: (t2 / n).sqrt(),
        readings: readings.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reading_of(
        r: Rotation3<f64>,
        m: f64,
        c: Vector3<f64>,
        bias: [f64; 6],
        g: &Vector3<f64>,
    ) -> RestReading {
        let f = r.inverse() * (g * m);
        let t = c.cross(&f);
        RestReading {
            world_from_sensor: r,
            reading: [
                f.x + bias[0],
                f.y + bias[1],
                f.z + bias[2],
                t.x + bias[3],
                t.y + bias[4],
                t.z + bias[5],
            ],
        }
    }

    fn poses() -> Vec<Rotation3<f64>> {
        let down = Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        [
            (0.0, 0.0),
            (0.5, 0.0),
            (-0.5, 0.0),
            (0.5, 1.57),
            (-0.5, 1.57),
            (0.0, 1.57),
        ]
        .iter()
        .map(|&(tilt, turn)| {
            down * Rotation3::from_axis_angle(&Vector3::y_axis(), tilt)
                * Rotation3::from_axis_angle(&Vector3::z_axis(), turn)
        })
        .collect()
    }

    #[test]
    fn the_load_and_the_bias_come_back_from_exact_readings() {
        let g = Vector3::new(0.0, 0.0, -9.81);
        let (m, c) = (0.5, Vector3::new(0.004, -0.002, 0.045));
        let bias = [1.5, -0.7, 2.0, 0.05, -0.02, 0.08];
        let readings: Vec<_> = poses()
            .into_iter()
            .map(|r| reading_of(r, m, c, bias, &g))
            .collect();
        let e = identify_load(&readings, &g).unwrap();
        assert!((e.mass_kg - m).abs() < 1e-9, "{e:?}");
        for i in 0..3 {
            assert!((e.com_in_sensor_m[i] - c[i]).abs() < 1e-9, "{e:?}");
        }
        for i in 0..6 {
            assert!((e.bias[i] - bias[i]).abs() < 1e-9, "{e:?}");
        }
        assert!(e.residual_force_rms_n < 1e-9 && e.residual_torque_rms_nm < 1e-9);
        assert_eq!(e.readings, 6);
    }

    #[test]
    fn noisy_readings_give_the_load_within_their_noise() {
        // Deterministic "noise": 0.1 N and 0.005 N m of alternating sign.
        let g = Vector3::new(0.0, 0.0, -9.81);
        let (m, c) = (0.5, Vector3::new(0.0, 0.0, 0.05));
        let readings: Vec<_> = poses()
            .into_iter()
            .enumerate()
            .map(|(k, r)| {
                let mut x = reading_of(r, m, c, [0.0; 6], &g);
                let s = if k % 2 == 0 { 1.0 } else { -1.0 };
                for i in 0..3 {
                    x.reading[i] += 0.1 * s;
                    x.reading[3 + i] += 0.005 * s;
                }
                x
            })
            .collect();
        let e = identify_load(&readings, &g).unwrap();
        assert!((e.mass_kg - m).abs() < 0.02, "{e:?}");
        assert!((e.com_in_sensor_m[2] - 0.05).abs() < 0.005, "{e:?}");
        assert!(e.residual_force_rms_n > 0.01 && e.residual_force_rms_n < 0.2);
    }

    #[test]
    fn too_few_or_too_alike_orientations_are_refused() {
        let g = Vector3::new(0.0, 0.0, -9.81);
        let (m, c) = (0.5, Vector3::new(0.0, 0.0, 0.05));
        let two: Vec<_> = poses()[..2]
            .iter()
            .map(|r| reading_of(*r, m, c, [0.0; 6], &g))
            .collect();
        assert!(identify_load(&two, &g).is_err());
        // Turning about the vertical tool axis alone leaves gravity where it was.
        let down = Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let alike: Vec<_> = [0.0, 1.0, 2.0, 3.0]
            .iter()
            .map(|a| {
                reading_of(
                    down * Rotation3::from_axis_angle(&Vector3::z_axis(), *a),
                    m,
                    c,
                    [0.0; 6],
                    &g,
                )
            })
            .collect();
        let e = identify_load(&alike, &g).unwrap_err();
        assert!(e.message.contains("tilt"), "{e:?}");
    }
}
