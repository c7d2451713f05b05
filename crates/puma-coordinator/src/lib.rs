//! The coordination level of a hierarchical intelligent controller (Saridis; Lima & Saridis):
//! which way to run a task, chosen by a learning automaton from how the same choices did before.
//!
//! A task that states requirements instead of an algorithm (for example: the final position
//! within 1 mm, done within 8 s) can run in several ways, its [`Alternative`]s: a controller and
//! a speed fraction. Each way meets the requirement with some probability and at some cost
//! (time, energy) that nobody knows beforehand on this arm with this load. The
//! [`LearningAutomaton`] keeps a probability per alternative, draws the alternative to run from
//! them, and after each task's evaluation moves them toward the alternative whose estimated
//! performance (its rate of meeting the requirements, and its cost against the best) is best so
//! far. The probabilities
//! concentrate on the alternatives that meet the requirements at the least cost, and their
//! entropy ([`LearningAutomaton::entropy_bits`]) measures how much is still to be learned: the
//! drawing explores while it is high and stops exploring as it falls, with no separate
//! exploration schedule.
//!
//! The scheme is linear reward–inaction in its estimator ("pursuit") form, which rewards the
//! estimated best alternative on every trial (Thathachar & Sastry); Lima & Saridis reinforce the
//! coordination level's probabilities from cost estimates the same way:
//!
//! - K. S. Narendra, M. A. L. Thathachar, *Learning Automata: An Introduction*, Prentice Hall,
//!   1989 (the linear reward–inaction scheme);
//! - M. A. L. Thathachar, P. S. Sastry, "A new approach to the design of reinforcement schemes
//!   for learning automata", *IEEE Trans. Systems, Man, and Cybernetics* 15(1), 1985, and
//!   "Estimator algorithms for learning automata", Proc. Platinum Jubilee Conf. on Systems and
//!   Signal Processing, Bangalore, 1986 (the pursuit algorithm);
//! - P. U. Lima, G. N. Saridis, *Design of Intelligent Control Systems Based on Hierarchical
//!   Stochastic Automata*, World Scientific, 1996; and "Intelligent controllers as hierarchical
//!   stochastic automata", *IEEE Trans. Systems, Man, and Cybernetics B* 29(2), 1999;
//! - G. N. Saridis, "Analytical formulation of the principle of increasing precision with
//!   decreasing intelligence for intelligent machines", *Automatica* 25(3), 1989 (entropy as the
//!   measure of the coordination's uncertainty).
//!
//! This crate holds the algorithm and its state only (serializable, so the task node keeps it
//! in its history database); it runs nothing and depends on nothing of the arm's.

#![deny(missing_docs)]

mod alternatives;
mod automaton;
mod coordinate;
mod requirement;

pub use alternatives::{Alternative, AlternativeSet, ALTERNATIVE_CONTROLLERS, SPEED_FRACTIONS};
pub use automaton::{AutomatonError, LearningAutomaton, DEFAULT_STEP};
pub use coordinate::{
    AlternativeView, AutomatonStore, Choice, CoordinationError, Coordinator, Lesson,
};
pub use requirement::{Cost, Outcome, RequirementError, Requirements, JOULES_PER_SECOND_OF_COST};
