//! The learner role's bookkeeping, apart from any I/O: how many updates the data taken in
//! owes, when weights go out, and which step-count periods (evaluation, curve row,
//! checkpoint) a batch crossed. Work that falls due waits for the updates owed, so rows,
//! evaluations and checkpoints all see the exact update-to-data ratio.

use armprior_common::config::TrainConfig;

use crate::algorithm::Schedule;

/// Work that fell due at a step count.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
pub struct Due {
    /// Publish the weights for the evaluator.
    pub eval: bool,
    /// Write a learning-curve row.
    pub row: bool,
    pub checkpoint: bool,
}

/// The learner's clock in steps and updates.
#[derive(Debug, Clone)]
pub struct Scheduler {
    schedule: Schedule,
    steps: u64,
    eval_period: u64,
    log_period: u64,
    checkpoint_period: u64,
    updates_owed: f64,
    due: Due,
}

impl Scheduler {
    pub fn new(schedule: Schedule, train: &TrainConfig) -> Self {
        Self {
            schedule,
            steps: train.steps,
            eval_period: train.eval_period,
            log_period: train.log_period,
            checkpoint_period: train.checkpoint_period,
            updates_owed: 0.0,
            due: Due::default(),
        }
    }

    /// A batch took the step count from `before` to `after`: the transitions past
    /// `learning_starts` owe `update_to_data_ratio` updates each, and periods crossed fall
    /// due (the budget's end counts as crossing the log period, not as an evaluation or
    /// checkpoint: the final ones follow anyway).
    pub fn took_in(&mut self, before: u64, after: u64) {
        let learning_from = before.max(self.schedule.learning_starts);
        let counted = after.saturating_sub(learning_from);
        self.updates_owed += self.schedule.update_to_data_ratio * counted as f64;
        let crossed = |period: u64| after / period != before / period || after >= self.steps;
        self.due.eval |= crossed(self.eval_period) && after < self.steps;
        self.due.row |= crossed(self.log_period);
        self.due.checkpoint |= crossed(self.checkpoint_period) && after < self.steps;
    }

    /// Whether an update is owed before anything else happens.
    pub fn update_owed(&self) -> bool {
        self.updates_owed >= 1.0
    }

    /// One update was taken, making `updates` in all: whether its weights go out.
    pub fn updated(&mut self, updates: u64) -> bool {
        self.updates_owed -= 1.0;
        updates.is_multiple_of(self.schedule.weight_publish_period)
    }

    /// The work due, once no update is owed (nothing while one is).
    pub fn take_due(&mut self) -> Due {
        if self.update_owed() {
            Due::default()
        } else {
            std::mem::take(&mut self.due)
        }
    }

    /// The budget is in and every update it owes is taken.
    pub fn finished(&self, env_steps: u64) -> bool {
        env_steps >= self.steps && !self.update_owed()
    }
}

/// The learning rate's factor at update `step` (from 0) of a run of `budget` updates whose
/// last `decay_fraction` of updates decays it linearly toward zero: 1 before the decay
/// starts, then (budget - step) / (updates in the decay), so the last update takes 1 /
/// (updates in the decay) of the rate, and any update past the budget the same. This is the
/// "warmup-stable-decay" shape without the warm-up (Hägele et al., 2024): the rate stays
/// whole while the model learns, and the updates at the end, which make the exported model,
/// are small.
pub fn linear_decay_factor(step: u64, budget: u64, decay_fraction: f64) -> f64 {
    let decay = (budget as f64 * decay_fraction).round() as u64;
    if decay == 0 {
        return 1.0;
    }
    let start = budget - decay;
    if step < start {
        return 1.0;
    }
    let left = budget.saturating_sub(step).max(1);
    left as f64 / decay as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_learning_rate_is_whole_until_the_decay_then_falls_linearly_to_one_step_of_it() {
        // 1000 updates, the last 20% decaying: 200 updates from step 800.
        assert_eq!(linear_decay_factor(0, 1000, 0.2), 1.0);
        assert_eq!(linear_decay_factor(799, 1000, 0.2), 1.0);
        assert_eq!(linear_decay_factor(800, 1000, 0.2), 1.0); // 200 left of 200
        assert_eq!(linear_decay_factor(900, 1000, 0.2), 0.5); // 100 of 200
        assert_eq!(linear_decay_factor(999, 1000, 0.2), 1.0 / 200.0);
        // Past the budget it stays at the last step's factor; no decay leaves it whole.
        assert_eq!(linear_decay_factor(1500, 1000, 0.2), 1.0 / 200.0);
        assert_eq!(linear_decay_factor(999, 1000, 0.0), 1.0);
        // The whole run decaying: 1 at the first update, half way at the middle.
        assert_eq!(linear_decay_factor(0, 1000, 1.0), 1.0);
        assert_eq!(linear_decay_factor(500, 1000, 1.0), 0.5);
        // A budget of no updates (learning never starts) decays nothing.
        assert_eq!(linear_decay_factor(0, 0, 0.2), 1.0);
    }

    fn scheduler(ratio: f64) -> Scheduler {
        let train = TrainConfig {
            steps: 1000,
            eval_period: 500,
            log_period: 250,
            checkpoint_period: 300,
            ..TrainConfig::default()
        };
        let schedule = Schedule {
            learning_starts: 400,
            update_to_data_ratio: ratio,
            weight_publish_period: 50,
        };
        Scheduler::new(schedule, &train)
    }

    /// Feeds batches of 100 and takes every update owed; returns updates and what fell due.
    fn run(s: &mut Scheduler) -> (u64, Vec<(u64, Due)>, u64) {
        let (mut updates, mut published, mut log) = (0u64, 0u64, Vec::new());
        let mut steps = 0;
        while !s.finished(steps) {
            if s.update_owed() {
                updates += 1;
                published += u64::from(s.updated(updates));
                continue;
            }
            let due = s.take_due();
            if due != Due::default() {
                log.push((steps, due));
            }
            if steps < 1000 {
                s.took_in(steps, steps + 100);
                steps += 100;
            }
        }
        log.push((steps, s.take_due()));
        (updates, log, published)
    }

    #[test]
    fn updates_owed_follow_the_ratio_past_learning_starts() {
        // 1000 steps after 400 learning-start steps: 600 counted transitions.
        assert_eq!(run(&mut scheduler(1.0)).0, 600);
        assert_eq!(run(&mut scheduler(0.5)).0, 300);
        // What a trainer plans its learning rate over is what the scheduler owes in all.
        let schedule = |ratio| Schedule {
            learning_starts: 400,
            update_to_data_ratio: ratio,
            weight_publish_period: 50,
        };
        assert_eq!(schedule(1.0).updates_by(1000), 600);
        assert_eq!(schedule(0.5).updates_by(1000), 300);
        assert_eq!(schedule(0.5).updates_by(300), 0);
        // 600 updates, weights every 50: 12 publications.
        assert_eq!(run(&mut scheduler(1.0)).2, 12);
    }

    #[test]
    fn periods_fall_due_once_each_after_the_updates_they_owe() {
        let (_, log, _) = run(&mut scheduler(1.0));
        let at = |steps: u64| log.iter().find(|(s, _)| *s == steps).map(|(_, d)| *d);
        // Log every 250: crossed at 300 (250), 500, 800 (750) and at the budget's end.
        assert!(at(300).unwrap().row && at(300).unwrap().checkpoint);
        assert!(at(500).unwrap().eval && at(500).unwrap().row);
        assert!(at(600).unwrap().checkpoint && !at(600).unwrap().row);
        assert!(at(800).unwrap().row);
        let end = at(1000).unwrap();
        // The end: a row, but no evaluation or periodic checkpoint (the final ones follow).
        assert!(end.row && !end.eval && !end.checkpoint);
        assert!(at(100).is_none() && at(200).is_none());
    }

    #[test]
    fn nothing_falls_due_while_updates_are_owed() {
        let mut s = scheduler(1.0);
        s.took_in(400, 500);
        assert!(s.update_owed());
        assert_eq!(s.take_due(), Due::default());
        for u in 1..=100 {
            s.updated(u);
        }
        let due = s.take_due();
        assert!(due.eval && due.row);
    }
}
