//! The ways a task can run: a controller and a speed fraction.

use serde::{Deserialize, Serialize};

/// The controllers the coordinator chooses among, by their names in the task API: the paper's
/// PD and computed torque, computed torque with the full model (friction and motor inertia),
/// and computed torque with the disturbance observer.
pub const ALTERNATIVE_CONTROLLERS: [&str; 4] = ["pd", "ct", "ct-full", "ct-observer"];

/// The speed fractions (of the arm's speed and acceleration limits) the coordinator chooses
/// among.
pub const SPEED_FRACTIONS: [f64; 4] = [0.25, 0.5, 0.75, 1.0];

/// One way to run a task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Alternative {
    /// The controller's name in the task API.
    pub controller: String,
    /// The fraction of the speed and acceleration limits the motion runs at, in (0, 1].
    pub speed_fraction: f64,
}

impl Alternative {
    /// The alternative's name: `controller@speed`, e.g. `ct-full@0.75`.
    pub fn name(&self) -> String {
        format!("{}@{}", self.controller, self.speed_fraction)
    }
}

/// The alternatives of one decision, in a fixed order (the automaton's probabilities follow it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AlternativeSet {
    /// The alternatives.
    pub alternatives: Vec<Alternative>,
}

impl AlternativeSet {
    /// Every controller of [`ALTERNATIVE_CONTROLLERS`] at every speed of [`SPEED_FRACTIONS`]:
    /// sixteen alternatives, controller by controller.
    pub fn standard() -> Self {
        let alternatives = ALTERNATIVE_CONTROLLERS
            .iter()
            .flat_map(|c| {
                SPEED_FRACTIONS.iter().map(move |&s| Alternative {
                    controller: (*c).to_string(),
                    speed_fraction: s,
                })
            })
            .collect();
        Self { alternatives }
    }

    /// The number of alternatives.
    pub fn len(&self) -> usize {
        self.alternatives.len()
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.alternatives.is_empty()
    }

    /// The index of the alternative named `name` (`controller@speed`).
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.alternatives.iter().position(|a| a.name() == name)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_standard_set_is_every_controller_at_every_speed_once() {
        let set = AlternativeSet::standard();
        assert_eq!(set.len(), 16);
        assert_eq!(set.alternatives[0].name(), "pd@0.25");
        assert_eq!(set.alternatives[15].name(), "ct-observer@1");
        for (i, a) in set.alternatives.iter().enumerate() {
            assert_eq!(set.index_of(&a.name()), Some(i));
        }
        assert_eq!(set.index_of("pd@0.3"), None);
    }
}
