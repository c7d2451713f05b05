//! What a task must achieve, what a run achieved, and the reward between them.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// How much a second of the arm's time weighs against its motors' energy in the cost: one
/// second as much as 50 J (a 3 s move of the PUMA's large joints takes 35-50 J here), so that
/// neither term alone decides.
pub const JOULES_PER_SECOND_OF_COST: f64 = 50.0;

/// The requirements of a task request (`"require": {...}`): each one given must hold.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Requirements {
    /// The final position error of the tool point at most this (m).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_position_error_m: Option<f64>,
    /// The final orientation error at most this (rad).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_orientation_error_rad: Option<f64>,
    /// The motion done within this (s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub duration_s: Option<f64>,
}

/// Why requirements were refused: the field and its value.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum RequirementError {
    /// No requirement at all.
    #[error("require: give at least one of final_position_error_m, final_orientation_error_rad, duration_s")]
    Empty,
    /// A bound that is not a positive finite number.
    #[error("require.{field} = {value}: must be a positive number")]
    NotPositive {
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
    },
}

impl Requirements {
    /// Checks that at least one requirement is given and every one is a positive number.
    pub fn validate(&self) -> Result<(), RequirementError> {
        let fields = [
            ("final_position_error_m", self.final_position_error_m),
            (
                "final_orientation_error_rad",
                self.final_orientation_error_rad,
            ),
            ("duration_s", self.duration_s),
        ];
        if fields.iter().all(|(_, v)| v.is_none()) {
            return Err(RequirementError::Empty);
        }
        for (field, value) in fields {
            if let Some(value) = value {
                if !(value.is_finite() && value > 0.0) {
                    return Err(RequirementError::NotPositive { field, value });
                }
            }
        }
        Ok(())
    }

    /// A key naming these requirements (the automaton learns per key: what meets 1 mm may not
    /// meet 0.1 mm), e.g. `duration_s<=8,final_position_error_m<=0.001`.
    pub fn key(&self) -> String {
        let mut parts = Vec::new();
        if let Some(v) = self.duration_s {
            parts.push(format!("duration_s<={v}"));
        }
        if let Some(v) = self.final_orientation_error_rad {
            parts.push(format!("final_orientation_error_rad<={v}"));
        }
        if let Some(v) = self.final_position_error_m {
            parts.push(format!("final_position_error_m<={v}"));
        }
        parts.join(",")
    }

    /// Whether `outcome` meets every requirement (a run that failed meets none).
    pub fn met_by(&self, outcome: &Outcome) -> bool {
        let within = |bound: Option<f64>, value: f64| bound.is_none_or(|b| value <= b);
        outcome.completed
            && within(self.final_position_error_m, outcome.final_position_error_m)
            && within(
                self.final_orientation_error_rad,
                outcome.final_orientation_error_rad,
            )
            && within(self.duration_s, outcome.duration_s)
    }
}

/// What a run achieved: the figures of its evaluation the requirements and the cost read.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Outcome {
    /// The motion ran to its end (no fault, not cancelled).
    pub completed: bool,
    /// The tool point's final position error (m).
    pub final_position_error_m: f64,
    /// The final orientation error (rad).
    pub final_orientation_error_rad: f64,
    /// The motion's duration (s).
    pub duration_s: f64,
    /// The motors' energy over it (J).
    pub energy_j: f64,
}

/// The cost of a run: its duration plus its energy at [`JOULES_PER_SECOND_OF_COST`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Cost(pub f64);

impl Cost {
    /// The cost of `outcome`.
    pub fn of(outcome: &Outcome) -> Self {
        Cost(outcome.duration_s + outcome.energy_j / JOULES_PER_SECOND_OF_COST)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(error_m: f64, duration_s: f64, energy_j: f64) -> Outcome {
        Outcome {
            completed: true,
            final_position_error_m: error_m,
            final_orientation_error_rad: 0.001,
            duration_s,
            energy_j,
        }
    }

    #[test]
    fn every_requirement_given_must_hold_and_a_failed_run_meets_none() {
        let r = Requirements {
            final_position_error_m: Some(0.001),
            duration_s: Some(8.0),
            ..Requirements::default()
        };
        assert!(r.met_by(&outcome(0.0009, 7.9, 40.0)));
        assert!(!r.met_by(&outcome(0.0011, 7.9, 40.0)));
        assert!(!r.met_by(&outcome(0.0009, 8.1, 40.0)));
        let failed = Outcome {
            completed: false,
            ..outcome(0.0, 1.0, 1.0)
        };
        assert!(!r.met_by(&failed));
        assert_eq!(r.key(), "duration_s<=8,final_position_error_m<=0.001");
    }

    #[test]
    fn the_cost_is_the_duration_and_the_energy_at_50_joules_a_second() {
        // 4 s + 50 J / 50 = 5.
        assert_eq!(Cost::of(&outcome(0.0005, 4.0, 50.0)), Cost(5.0));
    }

    #[test]
    fn bad_requirements_are_refused_naming_the_field() {
        assert_eq!(
            Requirements::default().validate(),
            Err(RequirementError::Empty)
        );
        let r = Requirements {
            duration_s: Some(-1.0),
            ..Requirements::default()
        };
        let e = r.validate().unwrap_err();
        assert_eq!(
            e.to_string(),
            "require.duration_s = -1: must be a positive number"
        );
        let parsed: Result<Requirements, _> =
            serde_json::from_str(r#"{"final_position_error_mm": 1}"#);
        assert!(parsed.unwrap_err().to_string().contains("unknown field"));
    }
}
