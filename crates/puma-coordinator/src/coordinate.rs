//! One decision and what is learned from it: the automaton of a requirement key loaded from its
//! store, an alternative drawn, and after the run the automaton reinforced and stored again.

use serde::Serialize;
use thiserror::Error;

use crate::alternatives::{Alternative, AlternativeSet};
use crate::automaton::{AutomatonError, LearningAutomaton};
use crate::requirement::{Cost, Outcome, RequirementError, Requirements};

/// Where the automata are kept between decisions (the history database).
pub trait AutomatonStore {
    /// The automaton stored for `key`, if any.
    fn load(&mut self, key: &str) -> Result<Option<LearningAutomaton>, String>;
    /// Stores `automaton` for `key`.
    fn save(&mut self, key: &str, automaton: &LearningAutomaton) -> Result<(), String>;
}

/// A boxed store (the task node's, behind a trait object) is a store.
impl<S: AutomatonStore + ?Sized> AutomatonStore for Box<S> {
    fn load(&mut self, key: &str) -> Result<Option<LearningAutomaton>, String> {
        (**self).load(key)
    }

    fn save(&mut self, key: &str, automaton: &LearningAutomaton) -> Result<(), String> {
        (**self).save(key, automaton)
    }
}

/// Why a decision or its lesson failed.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum CoordinationError {
    /// The requirements are not usable.
    #[error(transparent)]
    Requirements(#[from] RequirementError),
    /// The automaton refused.
    #[error(transparent)]
    Automaton(#[from] AutomatonError),
    /// The stored automaton has another number of alternatives than the set.
    #[error("the stored automaton for {key:?} has {stored} alternatives, the coordinator {now}")]
    Mismatch {
        /// The requirement key.
        key: String,
        /// Its alternatives.
        stored: usize,
        /// The coordinator's.
        now: usize,
    },
    /// The store failed.
    #[error("the automata's store: {0}")]
    Store(String),
}

/// One alternative as the reply shows it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AlternativeView {
    /// `controller@speed`.
    pub name: String,
    /// Its probability before this decision.
    pub probability: f64,
    /// The trials it rests on.
    pub trials: u64,
    /// Those that met the requirements.
    pub successes: u64,
    /// Its mean cost over them.
    pub mean_cost: Option<f64>,
    /// Its estimated performance.
    pub estimate: f64,
}

/// What the coordinator chose and why.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Choice {
    /// The requirement key the automaton learns under.
    pub key: String,
    /// The alternative drawn.
    pub chosen: Alternative,
    /// Its index among `alternatives`.
    pub index: usize,
    /// It was drawn among the alternatives without a trial yet (every one runs once before the
    /// probabilities decide), not from the probabilities.
    pub exploring: bool,
    /// Every alternative with its probability, trials and estimate at the decision.
    pub alternatives: Vec<AlternativeView>,
    /// The probabilities' entropy (bits).
    pub entropy_bits: f64,
    /// The most it can be (log2 of the number of alternatives).
    pub entropy_max_bits: f64,
    /// The trials this key's automaton has had before this one.
    pub trials_before: u64,
}

/// What a run taught: whether it met the requirements, its cost, and the automaton after it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Lesson {
    /// It met the requirements.
    pub met: bool,
    /// Its cost (duration plus energy).
    pub cost: f64,
    /// The alternative the probabilities moved toward.
    pub reinforced: String,
    /// The chosen alternative's probability after the update.
    pub probability_after: f64,
    /// The entropy after the update (bits).
    pub entropy_bits_after: f64,
}

/// The coordinator: a set of alternatives and the store of their automata.
pub struct Coordinator<S> {
    alternatives: AlternativeSet,
    step: f64,
    store: S,
}

impl<S: AutomatonStore> Coordinator<S> {
    /// A coordinator over `alternatives` whose new automata learn with `step`.
    pub fn new(alternatives: AlternativeSet, step: f64, store: S) -> Self {
        Self {
            alternatives,
            step,
            store,
        }
    }

    /// The store.
    pub fn store(&self) -> &S {
        &self.store
    }

    fn automaton(&mut self, key: &str) -> Result<LearningAutomaton, CoordinationError> {
        let stored = self.store.load(key).map_err(CoordinationError::Store)?;
        match stored {
            Some(a) if a.len() != self.alternatives.len() => Err(CoordinationError::Mismatch {
                key: key.to_string(),
                stored: a.len(),
                now: self.alternatives.len(),
            }),
            Some(a) => Ok(a),
            None => Ok(LearningAutomaton::uniform(
                self.alternatives.len(),
                self.step,
            )?),
        }
    }

    /// Chooses how to run a task with `requirements`, drawing with `u` uniform in [0, 1).
    pub fn choose(
        &mut self,
        requirements: &Requirements,
        u: f64,
    ) -> Result<Choice, CoordinationError> {
        requirements.validate()?;
        let key = requirements.key();
        let a = self.automaton(&key)?;
        let (index, exploring) = a.choose(u);
        let alternatives = self
            .alternatives
            .alternatives
            .iter()
            .enumerate()
            .map(|(i, alt)| AlternativeView {
                name: alt.name(),
                probability: a.probabilities()[i],
                trials: a.trials()[i],
                successes: a.successes()[i],
                mean_cost: a.mean_cost(i),
                estimate: a.estimate(i),
            })
            .collect();
        Ok(Choice {
            key,
            chosen: self.alternatives.alternatives[index].clone(),
            index,
            exploring,
            alternatives,
            entropy_bits: a.entropy_bits(),
            entropy_max_bits: (a.len() as f64).log2(),
            trials_before: a.trials().iter().sum(),
        })
    }

    /// Learns from the run of `choice`: reinforces the key's automaton and stores it.
    pub fn learn(
        &mut self,
        requirements: &Requirements,
        choice: &Choice,
        outcome: &Outcome,
    ) -> Result<Lesson, CoordinationError> {
        let mut a = self.automaton(&choice.key)?;
        let met = requirements.met_by(outcome);
        let cost = Cost::of(outcome).0;
        let toward = a.reinforce(choice.index, met, cost)?;
        self.store
            .save(&choice.key, &a)
            .map_err(CoordinationError::Store)?;
        Ok(Lesson {
            met,
            cost,
            reinforced: self.alternatives.alternatives[toward].name(),
            probability_after: a.probabilities()[choice.index],
            entropy_bits_after: a.entropy_bits(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    #[derive(Default)]
    struct Memory(HashMap<String, LearningAutomaton>);

    impl AutomatonStore for Memory {
        fn load(&mut self, key: &str) -> Result<Option<LearningAutomaton>, String> {
            Ok(self.0.get(key).cloned())
        }
        fn save(&mut self, key: &str, a: &LearningAutomaton) -> Result<(), String> {
            self.0.insert(key.to_string(), a.clone());
            Ok(())
        }
    }

    fn requirements() -> Requirements {
        Requirements {
            final_position_error_m: Some(0.001),
            duration_s: Some(8.0),
            ..Requirements::default()
        }
    }

    #[test]
    fn a_choice_says_what_was_drawn_and_why_and_its_lesson_is_stored_under_its_key() {
        let mut c = Coordinator::new(AlternativeSet::standard(), 0.1, Memory::default());
        let r = requirements();
        // u = 0.5 with sixteen equal probabilities: the ninth, ct-full@0.25.
        let choice = c.choose(&r, 0.5).unwrap();
        assert_eq!(choice.index, 8);
        assert_eq!(choice.chosen.name(), "ct-full@0.25");
        assert_eq!(choice.key, "duration_s<=8,final_position_error_m<=0.001");
        assert_eq!(choice.alternatives.len(), 16);
        assert!((choice.entropy_bits - 4.0).abs() < 1e-12);
        assert_eq!(choice.trials_before, 0);
        let run = Outcome {
            completed: true,
            final_position_error_m: 0.0004,
            final_orientation_error_rad: 0.001,
            duration_s: 6.0,
            energy_j: 50.0,
        };
        let lesson = c.learn(&r, &choice, &run).unwrap();
        assert!(lesson.met);
        assert_eq!(lesson.cost, 7.0);
        assert_eq!(lesson.reinforced, "ct-full@0.25");
        // 0.9 / 16 + 0.1.
        assert!((lesson.probability_after - (0.9 / 16.0 + 0.1)).abs() < 1e-15);
        // The next decision rests on it.
        let next = c.choose(&r, 0.0).unwrap();
        assert_eq!(next.trials_before, 1);
        assert_eq!(next.alternatives[8].successes, 1);
        assert_eq!(next.alternatives[8].mean_cost, Some(7.0));
        // Another requirement learns apart.
        let other = Requirements {
            duration_s: Some(4.0),
            ..Requirements::default()
        };
        assert_eq!(c.choose(&other, 0.0).unwrap().trials_before, 0);
        assert_eq!(c.store().0.len(), 1);
    }

    #[test]
    fn bad_requirements_and_a_stored_automaton_of_another_set_are_refused() {
        let mut c = Coordinator::new(AlternativeSet::standard(), 0.1, Memory::default());
        assert_eq!(
            c.choose(&Requirements::default(), 0.5),
            Err(CoordinationError::Requirements(RequirementError::Empty))
        );
        let r = requirements();
        c.store
            .0
            .insert(r.key(), LearningAutomaton::uniform(4, 0.1).unwrap());
        let e = c.choose(&r, 0.5).unwrap_err();
        assert!(e.to_string().contains("has 4 alternatives"), "{e}");
    }
}
