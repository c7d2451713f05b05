//! The plant-mismatch flags of `puma experiment`: `--friction-scale S` and
//! `--payload KG[@X,Y,Z]`, parsed into typed values (clap `value_parser`s). Each error says
//! what is wrong and where; clap puts the flag and the value in front of it.

use nalgebra::{Matrix3, Vector3};
use puma_model::Payload;

/// Largest payload mass (kg): the PUMA 560's rated load is 2.5 kg; 10 kg is far past it, as a
/// deliberate overload still is a plant the simulator can run.
const MAX_PAYLOAD_KG: f64 = 10.0;
/// Largest distance of the payload's centre of mass from the flange along each axis (m).
const MAX_COM_OFFSET_M: f64 = 0.5;

/// `--friction-scale S`: a finite number strictly between 0.1 and 10.
pub(crate) fn parse_friction_scale(text: &str) -> Result<f64, String> {
    let s: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("{text:?} is not a number"))?;
    if !(s.is_finite() && s > 0.1 && s < 10.0) {
        return Err("must be a finite number between 0.1 and 10 (both excluded)".to_string());
    }
    Ok(s)
}

/// `--payload KG[@X,Y,Z]`: a point mass of KG kg (0 to 10) at (X, Y, Z) m in the flange frame
/// (each finite, at most 0.5 m from the flange; default the flange's origin).
pub(crate) fn parse_payload(text: &str) -> Result<Payload, String> {
    let (mass_text, com_text) = match text.split_once('@') {
        Some((m, c)) => (m, Some(c)),
        None => (text, None),
    };
    let mass_text = mass_text.trim();
    if mass_text.is_empty() {
        return Err("no mass: expected KG[@X,Y,Z], e.g. 1 or 1@0,0,0.1".to_string());
    }
    let mass_kg: f64 = mass_text
        .parse()
        .map_err(|_| format!("mass {mass_text:?} is not a number (kg)"))?;
    if !(mass_kg.is_finite() && (0.0..=MAX_PAYLOAD_KG).contains(&mass_kg)) {
        return Err(format!(
            "mass {mass_kg} kg: must be between 0 and {MAX_PAYLOAD_KG} kg"
        ));
    }
    let com_in_flange_m = match com_text {
        None => Vector3::zeros(),
        Some(c) => parse_com(c)?,
    };
    Ok(Payload {
        mass_kg,
        com_in_flange_m,
        inertia_com_kg_m2: Matrix3::zeros(),
    })
}

/// The `X,Y,Z` after the `@` of `--payload` (m, flange frame).
fn parse_com(text: &str) -> Result<Vector3<f64>, String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if text.contains('@') {
        return Err(format!(
            "centre of mass {text:?}: more than one '@'; expected KG@X,Y,Z"
        ));
    }
    if text.trim().is_empty() || parts.len() != 3 {
        let n = if text.trim().is_empty() {
            0
        } else {
            parts.len()
        };
        return Err(format!(
            "centre of mass {text:?}: {n} coordinate{} after '@', expected three coordinates X,Y,Z (m, flange frame)",
            if n == 1 { "" } else { "s" }
        ));
    }
    let mut com = Vector3::zeros();
    for (k, (axis, part)) in ["X", "Y", "Z"].iter().zip(&parts).enumerate() {
        if part.is_empty() {
            return Err(format!(
                "centre of mass {text:?}: coordinate {axis} is empty"
            ));
        }
        let v: f64 = part.parse().map_err(|_| {
            format!("centre of mass {text:?}: coordinate {axis} {part:?} is not a number (m)")
        })?;
        if !(v.is_finite() && v.abs() <= MAX_COM_OFFSET_M) {
            return Err(format!(
                "centre of mass {text:?}: coordinate {axis} = {v} m must be finite and within {MAX_COM_OFFSET_M} m of the flange"
            ));
        }
        com[k] = v;
    }
    Ok(com)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn friction_scales_in_range_parse() {
        assert_eq!(parse_friction_scale("1.2"), Ok(1.2));
        assert_eq!(parse_friction_scale(" 0.5 "), Ok(0.5));
        assert_eq!(parse_friction_scale("9.99"), Ok(9.99));
    }

    #[test]
    fn friction_scales_out_of_range_or_malformed_are_refused() {
        for (text, says) in [
            ("0.1", "between 0.1 and 10"),
            ("10", "between 0.1 and 10"),
            ("-1", "between 0.1 and 10"),
            ("0", "between 0.1 and 10"),
            ("nan", "finite"),
            ("inf", "finite"),
            ("1e400", "finite"),
            ("", "not a number"),
            ("1.2x", "\"1.2x\" is not a number"),
        ] {
            let err = parse_friction_scale(text).expect_err(text);
            assert!(err.contains(says), "{text:?}: {err}");
        }
    }

    #[test]
    fn payloads_parse_with_and_without_centre_of_mass() {
        let p = parse_payload("1").unwrap();
        assert_eq!(p.mass_kg, 1.0);
        assert_eq!(p.com_in_flange_m, Vector3::zeros());
        assert_eq!(p.inertia_com_kg_m2, Matrix3::zeros());
        let p = parse_payload("2.5@0,0,0.1").unwrap();
        assert_eq!(p.mass_kg, 2.5);
        assert_eq!(p.com_in_flange_m, Vector3::new(0.0, 0.0, 0.1));
        let p = parse_payload(" 0 @ -0.5, 0.5 ,1e-2").unwrap();
        assert_eq!(p.mass_kg, 0.0);
        assert_eq!(p.com_in_flange_m, Vector3::new(-0.5, 0.5, 0.01));
        assert_eq!(parse_payload("10").unwrap().mass_kg, 10.0);
    }

    #[test]
    fn malformed_payloads_say_what_and_where() {
        for (text, says) in [
            (
                "1@0.1,0.2",
                "2 coordinates after '@', expected three coordinates",
            ),
            (
                "1@0.1,0.2,0.3,0.4",
                "4 coordinates after '@', expected three",
            ),
            ("1@", "0 coordinates after '@', expected three coordinates"),
            ("1@0.1", "1 coordinate after '@'"),
            ("1@0.1,,0.3", "coordinate Y is empty"),
            ("1@0.1,y,0.3", "coordinate Y \"y\" is not a number"),
            (
                "1@0,0,0.6",
                "coordinate Z = 0.6 m must be finite and within 0.5 m",
            ),
            ("1@0,-0.51,0", "coordinate Y = -0.51 m"),
            ("1@nan,0,0", "coordinate X = NaN m must be finite"),
            ("1@0,0,0@1", "more than one '@'"),
            ("", "no mass"),
            ("@0,0,0.1", "no mass"),
            ("heavy", "mass \"heavy\" is not a number (kg)"),
            ("11", "mass 11 kg: must be between 0 and 10 kg"),
            ("-1@0,0,0", "mass -1 kg: must be between 0 and 10 kg"),
            ("inf", "mass inf kg"),
            ("nan", "mass NaN kg"),
        ] {
            let err = parse_payload(text).expect_err(text);
            assert!(err.contains(says), "{text:?}: {err}");
        }
    }
}
