//! The learning automaton: a probability per alternative, drawn from and reinforced.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The step of the reinforcement, `a` in `p <- (1 - a) p + a e_M`: small enough that the early
/// estimates (a trial or two per alternative) do not lock the choice in (the scheme is
/// epsilon-optimal as `a` goes to 0), large enough that a hundred trials concentrate it.
pub const DEFAULT_STEP: f64 = 0.05;

/// Why an automaton or an update was refused.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum AutomatonError {
    /// No alternatives.
    #[error("an automaton needs at least one alternative")]
    NoAlternatives,
    /// The step is outside (0, 1).
    #[error("step {0}: must be in (0, 1)")]
    Step(f64),
    /// The alternative chosen is not one of the automaton's.
    #[error("alternative {index}: the automaton has {count}")]
    NoSuchAlternative {
        /// The index given.
        index: usize,
        /// How many there are.
        count: usize,
    },
    /// A stored state does not add up (its probabilities, its counts).
    #[error("the stored automaton is inconsistent: {0}")]
    Inconsistent(String),
}

/// A learning automaton over a task's alternatives, reinforced by the estimator (pursuit)
/// form of linear reward–inaction (Thathachar & Sastry, 1986): after every trial the
/// probabilities move by the step `a` toward the alternative whose estimated performance is
/// best,
///
/// ```text
/// p <- (1 - a) p + a e_M,    M = argmax_i  S_i x C* / C_i
/// ```
///
/// where `S_i = (successes_i + 1) / (trials_i + 2)` is alternative `i`'s estimated probability
/// of meeting the requirements (Laplace's rule: an untried alternative counts as even odds, so
/// it is not written off before it has run), `C_i` its mean cost over its trials (those that
/// met the requirements and those that did not: a mean over the met ones only would make an
/// alternative that fails the long tasks look cheap), and `C*` the lowest mean cost of an
/// alternative that has met them (the factor is at most 1, and 1 for an alternative without a
/// cost yet). The reward goes to the estimated best on every trial, not only to the
/// one that ran: the scheme converges in tens of trials where plain reward–inaction needs
/// thousands, and, being epsilon-optimal, ends on the best alternative with a probability that
/// goes to 1 as `a` goes to 0. The probabilities stay a distribution; the drawing keeps
/// exploring the others in proportion to what they keep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearningAutomaton {
    step: f64,
    probabilities: Vec<f64>,
    trials: Vec<u64>,
    successes: Vec<u64>,
    /// The trials that had a cost (a finite, positive one), and its sum.
    #[serde(default)]
    costed: Vec<u64>,
    cost_sum: Vec<f64>,
}

impl LearningAutomaton {
    /// `n` alternatives, equally likely, reinforced with `step`.
    pub fn uniform(n: usize, step: f64) -> Result<Self, AutomatonError> {
        if n == 0 {
            return Err(AutomatonError::NoAlternatives);
        }
        if !(step > 0.0 && step < 1.0) {
            return Err(AutomatonError::Step(step));
        }
        Ok(Self {
            step,
            probabilities: vec![1.0 / n as f64; n],
            trials: vec![0; n],
            successes: vec![0; n],
            costed: vec![0; n],
            cost_sum: vec![0.0; n],
        })
    }

    /// Checks a state read back from storage: as many entries everywhere, probabilities that
    /// are a distribution, a step in (0, 1). A state from before the costed trials were
    /// counted summed the costs of its successes only: they are its costed trials.
    pub fn validated(mut self) -> Result<Self, AutomatonError> {
        let n = self.probabilities.len();
        if self.costed.is_empty() {
            self.costed = self.successes.clone();
        }
        if n == 0 {
            return Err(AutomatonError::NoAlternatives);
        }
        if !(self.step > 0.0 && self.step < 1.0) {
            return Err(AutomatonError::Step(self.step));
        }
        if [
            self.trials.len(),
            self.successes.len(),
            self.costed.len(),
            self.cost_sum.len(),
        ]
        .iter()
        .any(|&len| len != n)
        {
            return Err(AutomatonError::Inconsistent(format!(
                "{n} probabilities but counts of other lengths"
            )));
        }
        if let Some(p) = self
            .probabilities
            .iter()
            .find(|p| !(p.is_finite() && (0.0..=1.0).contains(*p)))
        {
            return Err(AutomatonError::Inconsistent(format!(
                "probability {p} is not in [0, 1]"
            )));
        }
        let total: f64 = self.probabilities.iter().sum();
        if (total - 1.0).abs() > 1e-9 {
            return Err(AutomatonError::Inconsistent(format!(
                "the probabilities add up to {total}, not 1"
            )));
        }
        if let Some(i) = (0..n).find(|&i| self.successes[i] > self.trials[i]) {
            return Err(AutomatonError::Inconsistent(format!(
                "alternative {i}: {} successes in {} trials",
                self.successes[i], self.trials[i]
            )));
        }
        if let Some(i) = (0..n).find(|&i| self.costed[i] > self.trials[i]) {
            return Err(AutomatonError::Inconsistent(format!(
                "alternative {i}: {} costs in {} trials",
                self.costed[i], self.trials[i]
            )));
        }
        Ok(self)
    }

    /// The number of alternatives.
    pub fn len(&self) -> usize {
        self.probabilities.len()
    }

    /// Whether it has none (never: construction refuses it).
    pub fn is_empty(&self) -> bool {
        self.probabilities.is_empty()
    }

    /// The step `a`.
    pub fn step(&self) -> f64 {
        self.step
    }

    /// The probability of each alternative.
    pub fn probabilities(&self) -> &[f64] {
        &self.probabilities
    }

    /// The trials each alternative has had.
    pub fn trials(&self) -> &[u64] {
        &self.trials
    }

    /// The trials in which each alternative met the requirements.
    pub fn successes(&self) -> &[u64] {
        &self.successes
    }

    /// Each alternative's mean cost over its trials that had one (`None` before the first).
    pub fn mean_cost(&self, i: usize) -> Option<f64> {
        (self.costed[i] > 0).then(|| self.cost_sum[i] / self.costed[i] as f64)
    }

    /// The lowest mean cost of any alternative that has met the requirements.
    pub fn best_mean_cost(&self) -> Option<f64> {
        (0..self.len())
            .filter(|&i| self.successes[i] > 0)
            .filter_map(|i| self.mean_cost(i))
            .min_by(f64::total_cmp)
    }

    /// The entropy of the probabilities (bits): log2(n) when nothing is known, 0 when one
    /// alternative is certain.
    pub fn entropy_bits(&self) -> f64 {
        -self
            .probabilities
            .iter()
            .filter(|&&p| p > 0.0)
            .map(|&p| p * p.log2())
            .sum::<f64>()
    }

    /// The alternative drawn by `u`, uniform in [0, 1): the first whose cumulative probability
    /// exceeds `u` (the last for `u` at or beyond 1 after rounding).
    pub fn draw(&self, u: f64) -> usize {
        let mut cumulative = 0.0;
        for (i, p) in self.probabilities.iter().enumerate() {
            cumulative += p;
            if u < cumulative {
                return i;
            }
        }
        self.len() - 1
    }

    /// The alternative to run, from `u` uniform in [0, 1), and whether it was an untried one:
    /// while some alternatives have had no trial, one of them, `u` choosing evenly among them
    /// (the estimator algorithms' initialisation, Thathachar & Sastry: every estimate rests on
    /// a trial of its own before the probabilities decide, so that an alternative is not
    /// passed over for want of a first draw); then [`LearningAutomaton::draw`].
    pub fn choose(&self, u: f64) -> (usize, bool) {
        let untried = self.trials.iter().filter(|&&n| n == 0).count();
        if untried == 0 {
            return (self.draw(u), false);
        }
        let k = ((u.clamp(0.0, 1.0) * untried as f64) as usize).min(untried - 1);
        let index = (0..self.len())
            .filter(|&i| self.trials[i] == 0)
            .nth(k)
            .unwrap_or(0);
        (index, true)
    }

    /// The most likely alternative (the first of equals).
    pub fn most_likely(&self) -> usize {
        let mut best = 0;
        for (i, p) in self.probabilities.iter().enumerate() {
            if *p > self.probabilities[best] {
                best = i;
            }
        }
        best
    }

    /// Alternative `i`'s estimated performance: its estimated probability of meeting the
    /// requirements times how close its mean cost is to the best (see the type's description).
    pub fn estimate(&self, i: usize) -> f64 {
        let success = (self.successes[i] as f64 + 1.0) / (self.trials[i] as f64 + 2.0);
        let efficiency = match (self.best_mean_cost(), self.mean_cost(i)) {
            (Some(best), Some(mine)) if mine > 0.0 => (best / mine).min(1.0),
            _ => 1.0,
        };
        success * efficiency
    }

    /// The alternative with the best estimated performance (the first of equals).
    pub fn best_estimated(&self) -> usize {
        let mut best = 0;
        let mut best_estimate = self.estimate(0);
        for i in 1..self.len() {
            let e = self.estimate(i);
            if e > best_estimate {
                best = i;
                best_estimate = e;
            }
        }
        best
    }

    /// Alternative `i` ran: it met the requirements or not, at `cost` (counted toward its mean
    /// cost either way; a cost that is not a positive number counts as none). Returns the
    /// alternative the probabilities moved toward.
    pub fn reinforce(&mut self, i: usize, met: bool, cost: f64) -> Result<usize, AutomatonError> {
        if i >= self.len() {
            return Err(AutomatonError::NoSuchAlternative {
                index: i,
                count: self.len(),
            });
        }
        self.trials[i] += 1;
        if met {
            self.successes[i] += 1;
        }
        if cost.is_finite() && cost > 0.0 {
            self.costed[i] += 1;
            self.cost_sum[i] += cost;
        }
        let toward = self.best_estimated();
        for (j, p) in self.probabilities.iter_mut().enumerate() {
            *p *= 1.0 - self.step;
            if j == toward {
                *p += self.step;
            }
        }
        // Rounding must not let the sum drift over many updates.
        let total: f64 = self.probabilities.iter().sum();
        for p in &mut self.probabilities {
            *p /= total;
        }
        Ok(toward)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn each_trial_moves_the_probabilities_toward_the_estimated_best_as_worked_out_by_hand() {
        let mut a = LearningAutomaton::uniform(4, 0.1).unwrap();
        // Alternative 2 meets the requirements at cost 3: its estimate (1 + 1) / (1 + 2) = 2/3
        // beats the untried ones' 1/2. p_2 = 0.9 x 0.25 + 0.1 = 0.325, the others 0.225.
        assert_eq!(a.reinforce(2, true, 3.0).unwrap(), 2);
        let p = a.probabilities();
        assert!((p[2] - 0.325).abs() < 1e-15, "{p:?}");
        for j in [0, 1, 3] {
            assert!((p[j] - 0.225).abs() < 1e-15, "{p:?}");
        }
        // Alternative 0 misses: (0 + 1) / (1 + 2) = 1/3; 2 is still best:
        // p_2 = 0.9 x 0.325 + 0.1 = 0.3925, the others 0.2025.
        assert_eq!(a.reinforce(0, false, 9.0).unwrap(), 2);
        let p = a.probabilities();
        assert!((p[2] - 0.3925).abs() < 1e-15, "{p:?}");
        assert!((p[0] - 0.2025).abs() < 1e-15, "{p:?}");
        // Alternative 1 meets them at cost 2: (1 + 1) / 3 x 2/2 = 2/3 against 2's
        // 2/3 x 2/3 (its cost 3 against the best 2): 1 is best now.
        // p_1 = 0.9 x 0.2025 + 0.1 = 0.28225; p_2 = 0.9 x 0.3925 = 0.35325.
        assert_eq!(a.reinforce(1, true, 2.0).unwrap(), 1);
        let p = a.probabilities();
        assert!((p[1] - 0.28225).abs() < 1e-15, "{p:?}");
        assert!((p[2] - 0.35325).abs() < 1e-15, "{p:?}");
        assert!((a.estimate(2) - 4.0 / 9.0).abs() < 1e-15);
        assert_eq!(a.trials(), &[1, 1, 1, 0]);
        assert_eq!(a.successes(), &[0, 1, 1, 0]);
        assert_eq!(a.mean_cost(2), Some(3.0));
        assert_eq!(a.best_mean_cost(), Some(2.0));
    }

    #[test]
    fn a_missed_trial_s_cost_counts_so_failing_the_long_tasks_does_not_look_cheap() {
        // On a short task and a long one: alternative 0 meets the short one at cost 2 and
        // misses the long one at cost 10 (mean 6); alternative 1 meets both, at 3 and 7 (mean
        // 5). Over its successes only, 0 would cost 2 and look the cheaper.
        let mut a = LearningAutomaton::uniform(2, 0.1).unwrap();
        a.reinforce(0, true, 2.0).unwrap();
        a.reinforce(0, false, 10.0).unwrap();
        a.reinforce(1, true, 3.0).unwrap();
        assert_eq!(a.reinforce(1, true, 7.0).unwrap(), 1);
        assert_eq!(a.mean_cost(0), Some(6.0));
        assert_eq!(a.mean_cost(1), Some(5.0));
        assert_eq!(a.best_mean_cost(), Some(5.0));
        // 0: (1 + 1) / (2 + 2) x 5/6; 1: (2 + 1) / (2 + 2) x 1.
        assert!((a.estimate(0) - 0.5 * 5.0 / 6.0).abs() < 1e-15);
        assert!((a.estimate(1) - 0.75).abs() < 1e-15);
        // A cost that is no number is no cost; an alternative that never met the requirements
        // sets no best cost, however cheap its misses.
        let mut b = LearningAutomaton::uniform(2, 0.1).unwrap();
        b.reinforce(0, false, f64::INFINITY).unwrap();
        assert_eq!(b.mean_cost(0), None);
        b.reinforce(0, false, 0.5).unwrap();
        assert_eq!(b.mean_cost(0), Some(0.5));
        assert_eq!(b.best_mean_cost(), None);
    }

    #[test]
    fn a_state_stored_before_the_costed_trials_were_counted_reads_its_successes_as_them() {
        let old = r#"{"step":0.1,"probabilities":[0.6,0.4],"trials":[3,1],"successes":[2,0],
                      "cost_sum":[8.0,0.0]}"#;
        let a: LearningAutomaton = serde_json::from_str(old).unwrap();
        let a = a.validated().unwrap();
        assert_eq!(a.mean_cost(0), Some(4.0));
        assert_eq!(a.mean_cost(1), None);
    }

    #[test]
    fn the_entropy_is_log2_n_when_nothing_is_known_and_falls_as_one_alternative_wins() {
        let mut a = LearningAutomaton::uniform(16, 0.1).unwrap();
        assert!((a.entropy_bits() - 4.0).abs() < 1e-12);
        let before = a.entropy_bits();
        a.reinforce(5, true, 1.0).unwrap();
        assert!(a.entropy_bits() < before);
        for _ in 0..300 {
            a.reinforce(5, true, 1.0).unwrap();
        }
        assert!(a.entropy_bits() < 0.01, "{}", a.entropy_bits());
        assert_eq!(a.most_likely(), 5);
    }

    #[test]
    fn drawing_follows_the_cumulative_probabilities() {
        let mut a = LearningAutomaton::uniform(4, 0.1).unwrap();
        assert_eq!(a.draw(0.0), 0);
        assert_eq!(a.draw(0.26), 1);
        assert_eq!(a.draw(0.99), 3);
        assert_eq!(a.draw(1.0), 3);
        a.reinforce(3, true, 1.0).unwrap();
        // p_3 = 0.325: the draws from 0.675 on.
        assert_eq!(a.draw(0.674), 2);
        assert_eq!(a.draw(0.676), 3);
    }

    #[test]
    fn every_alternative_is_tried_once_before_the_probabilities_decide() {
        let mut a = LearningAutomaton::uniform(16, 0.05).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut seen = [false; 16];
        for _ in 0..16 {
            let (i, exploring) = a.choose(rng.gen());
            assert!(exploring && !seen[i], "{i} again");
            seen[i] = true;
            // Alternative 0 always meets the requirements: the probabilities pursue it
            // meanwhile, and the drawing takes over once every alternative has a trial.
            a.reinforce(i, i == 0, 1.0).unwrap();
        }
        assert!(seen.iter().all(|&s| s));
        let (_, exploring) = a.choose(0.5);
        assert!(!exploring);
        // u picks evenly among the untried: the first of three for u < 1/3, the last from 2/3.
        let mut b = LearningAutomaton::uniform(3, 0.1).unwrap();
        assert_eq!(b.choose(0.0), (0, true));
        assert_eq!(b.choose(0.34), (1, true));
        assert_eq!(b.choose(0.99), (2, true));
        b.reinforce(1, true, 1.0).unwrap();
        assert_eq!(b.choose(0.49), (0, true));
        assert_eq!(b.choose(0.51), (2, true));
    }

    /// The synthetic problem: five alternatives with known success rates and costs. The best
    /// is the one with the highest success rate x (best cost / its cost): alternative 2.
    const SUCCESS: [f64; 5] = [0.3, 0.95, 0.9, 0.6, 0.99];
    const COST: [f64; 5] = [1.0, 2.0, 1.2, 1.1, 4.0];
    // success x (1.0 / cost): 0.3, 0.475, 0.75, 0.545, 0.2475.
    const BEST: usize = 2;

    /// `trials` trials of the synthetic problem at `step`, drawn with `seed`.
    fn learn(seed: u64, step: f64, trials: usize) -> LearningAutomaton {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut a = LearningAutomaton::uniform(5, step).unwrap();
        for _ in 0..trials {
            let (i, _) = a.choose(rng.gen());
            let met = rng.gen::<f64>() < SUCCESS[i];
            a.reinforce(i, met, COST[i]).unwrap();
        }
        a
    }

    /// Epsilon-optimality: at a small step, every seed ends on the best alternative, nearly
    /// certain of it.
    #[test]
    fn on_a_synthetic_problem_with_known_rates_it_converges_on_the_best_alternative() {
        for seed in 0..50 {
            let a = learn(seed, 0.01, 2000);
            assert_eq!(
                a.most_likely(),
                BEST,
                "seed {seed}: {:?}",
                a.probabilities()
            );
            assert!(
                a.probabilities()[BEST] > 0.9,
                "seed {seed}: {:?}",
                a.probabilities()
            );
        }
    }

    /// At the default step, within a hundred trials: the best alternative most likely and the
    /// entropy under a quarter of its start in at least 90 % of the seeds (a larger step learns
    /// faster and locks in a wrong early estimate more often: about 4 % of seeds here).
    #[test]
    fn at_the_default_step_a_hundred_trials_mostly_find_the_best_and_settle() {
        let initial = LearningAutomaton::uniform(5, DEFAULT_STEP)
            .unwrap()
            .entropy_bits();
        let seeds = 200;
        let (mut found, mut settled) = (0, 0);
        for seed in 0..seeds {
            let a = learn(1000 + seed, DEFAULT_STEP, 100);
            found += usize::from(a.most_likely() == BEST);
            settled += usize::from(a.entropy_bits() < initial / 4.0);
        }
        assert!(
            found >= seeds as usize * 9 / 10,
            "{found} of {seeds} found the best"
        );
        assert!(
            settled >= seeds as usize * 9 / 10,
            "{settled} of {seeds} settled"
        );
    }

    #[test]
    fn bad_construction_updates_and_stored_states_are_refused_saying_why() {
        assert_eq!(
            LearningAutomaton::uniform(0, 0.1),
            Err(AutomatonError::NoAlternatives)
        );
        assert_eq!(
            LearningAutomaton::uniform(3, 1.0),
            Err(AutomatonError::Step(1.0))
        );
        let mut a = LearningAutomaton::uniform(3, 0.1).unwrap();
        assert_eq!(
            a.reinforce(3, true, 1.0),
            Err(AutomatonError::NoSuchAlternative { index: 3, count: 3 })
        );
        let mut stored = a.clone();
        stored.probabilities[0] = 0.9;
        let e = stored.validated().unwrap_err();
        assert!(e.to_string().contains("add up to"), "{e}");
        let mut stored = a.clone();
        stored.successes[1] = 2;
        let e = stored.validated().unwrap_err();
        assert!(e.to_string().contains("2 successes in 0 trials"), "{e}");
        assert!(a.validated().is_ok());
    }
}
