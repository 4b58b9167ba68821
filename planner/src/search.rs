//! The search over action sequences that a planner runs for every action: the paper's
//! cross-entropy method ([`cross_entropy`]) and iCEM ([`icem`], Pinneri et al., "Sample-efficient
//! Cross-Entropy Method for Real-time Planning", CoRL 2020), with its coloured sampling noise
//! ([`ColouredNoise`]). Both are pure: the caller's `score` closure rolls candidates out (the
//! world model, or a toy objective in the tests) and fills one score per candidate, higher is
//! better.
//!
//! Candidates are laid out time-major, `[horizon][candidates][ACTION_DIM]`, the layout the
//! model's batched rollout reads one step at a time. Every sampled action is clipped to
//! [-1, 1].
//!
//! iCEM per action, as the `[planet]` planner fields configure it:
//! - the mean starts from the previous action's final mean shifted one step in time (the new
//!   last step at 0; one step more for each action taken from the plan without a search,
//!   `replan_every`), the standard deviation at `init_std` (`warm_start`; otherwise both
//!   start afresh);
//! - iteration i draws max(candidates / population_decay^i, 2 top_k) sequences whose noise
//!   along the horizon has a 1/f^noise_beta power spectrum (smooth for beta > 0);
//! - the best `elite_fraction` of the previous iteration's elite is scored again beside the
//!   new draws (in the first iteration, the previous action's elite shifted one step), and in
//!   the last iteration the mean itself is a candidate;
//! - the mean and standard deviation move to the elite's, keeping `momentum` of the old;
//! - the action taken is the first of the best sequence scored in any iteration
//!   (`keep_best`), or of the final mean.

use armprior_common::env::standard_normal;
use armprior_common::{SearchConfig, ACTION_DIM};
use rand::Rng;
use rustfft::num_complex::Complex32;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

/// What one action's search did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SearchStats {
    /// Candidate sequences scored, over all iterations.
    pub sequences: usize,
}

/// What iCEM carries from one action to the next of the same episode: the final mean and the
/// last iteration's elite, best first. Empty at an episode's start.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlanMemory {
    mean: Vec<f32>,
    elites: Vec<Vec<f32>>,
}

impl PlanMemory {
    /// The plan one control step on, for each action taken without a search in between
    /// (`replan_every`) and at the next search's warm start: the mean's new last step at 0,
    /// the first `keep` elites' drawn from N(0, init_std) (the rest dropped, as no search
    /// reads them).
    pub fn advance(&mut self, keep: usize, init_std: f32, rng: &mut impl Rng) {
        if self.mean.is_empty() {
            return;
        }
        self.mean = shifted(&self.mean, |_| 0.0);
        self.elites.truncate(keep);
        for elite in &mut self.elites {
            *elite = shifted(elite, |_| {
                (init_std * standard_normal(rng) as f32).clamp(-1.0, 1.0)
            });
        }
    }
}

/// Noise along the horizon with power spectrum 1/f^beta and a unit variance at every step.
///
/// Written here rather than taken from a crate: no maintained Rust crate draws power-law
/// noise of a fixed short length, and with rustfft (already the metrics' FFT) it is a few
/// lines. A series of n steps is the inverse DFT of a Hermitian-symmetric spectrum X_k =
/// s_k g_k with s_k = f_k^(-beta/2), f_k = min(k, n - k) / n (f_0 set to 1/n, the lowest
/// frequency the horizon resolves) and g_k standard complex Gaussians (real at k = 0 and
/// n/2). Then Var(x_t) = sum_k s_k^2 for every t, which the amplitudes are divided by.
pub struct ColouredNoise {
    horizon: usize,
    amplitude: Vec<f32>,
    fft: Arc<dyn Fft<f32>>,
    buffer: Vec<Complex32>,
}

impl ColouredNoise {
    pub fn new(horizon: usize, beta: f64) -> Self {
        let n = horizon.max(1);
        let raw: Vec<f64> = (0..n)
            .map(|k| {
                let f = (k.min(n - k) as f64 / n as f64).max(1.0 / n as f64);
                f.powf(-beta / 2.0)
            })
            .collect();
        let norm = raw.iter().map(|s| s * s).sum::<f64>().sqrt();
        Self {
            horizon: n,
            amplitude: raw.iter().map(|s| (s / norm) as f32).collect(),
            fft: FftPlanner::new().plan_fft_inverse(n),
            buffer: Vec::new(),
        }
    }

    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// Fills `out` with `out.len() / horizon` series, one after another.
    pub fn fill(&mut self, rng: &mut impl Rng, out: &mut [f32]) {
        let n = self.horizon;
        let series = out.len() / n;
        self.buffer.clear();
        self.buffer.resize(series * n, Complex32::new(0.0, 0.0));
        let mut normal = || standard_normal(rng) as f32;
        for spectrum in self.buffer.chunks_exact_mut(n) {
            spectrum[0] = Complex32::new(self.amplitude[0] * normal(), 0.0);
            for k in 1..n.div_ceil(2) {
                let s = self.amplitude[k] * std::f32::consts::FRAC_1_SQRT_2;
                let x = Complex32::new(s * normal(), s * normal());
                spectrum[k] = x;
                spectrum[n - k] = x.conj();
            }
            if n.is_multiple_of(2) && n > 1 {
                spectrum[n / 2] = Complex32::new(self.amplitude[n / 2] * normal(), 0.0);
            }
        }
        self.fft.process(&mut self.buffer);
        for (o, x) in out.iter_mut().zip(&self.buffer) {
            *o = x.re;
        }
    }
}

/// The paper's cross-entropy method: a Gaussian per (step, joint) starts at N(0, init_std^2);
/// each iteration draws `candidates` sequences, `score` fills one score per candidate, and
/// the Gaussian is refitted to the best `top_k`. Returns the final mean, `[horizon][ACTION_DIM]`.
pub fn cross_entropy(
    settings: &SearchConfig,
    rng: &mut impl Rng,
    mut score: impl FnMut(&[f32], &mut [f64]),
) -> (Vec<f32>, SearchStats) {
    let &SearchConfig {
        horizon: hz,
        iterations,
        candidates: n,
        top_k,
        ..
    } = settings;
    let a = ACTION_DIM;
    let mut mean = vec![0.0f32; hz * a];
    let mut std = vec![settings.init_std as f32; hz * a];
    let mut actions = vec![0.0f32; hz * n * a];
    let mut scores = vec![0.0f64; n];
    for _ in 0..iterations {
        for k in 0..hz {
            for c in 0..n {
                for j in 0..a {
                    let x = mean[k * a + j] + std[k * a + j] * standard_normal(rng) as f32;
                    actions[(k * n + c) * a + j] = x.clamp(-1.0, 1.0);
                }
            }
        }
        score(&actions, &mut scores);
        let elite = best_first(&scores, top_k);
        refit(&actions, n, &elite, &mut mean, &mut std, 0.0);
    }
    let stats = SearchStats {
        sequences: iterations * n,
    };
    (mean, stats)
}

/// iCEM (see the module's documentation). Returns the sequence whose first action is taken,
/// `[horizon][ACTION_DIM]`, and updates `memory` for the episode's next action.
pub fn icem(
    settings: &SearchConfig,
    memory: &mut PlanMemory,
    noise: &mut ColouredNoise,
    rng: &mut impl Rng,
    mut score: impl FnMut(&[f32], &mut [f64]),
) -> (Vec<f32>, SearchStats) {
    let hz = settings.horizon;
    let a = ACTION_DIM;
    let length = hz * a;
    debug_assert_eq!(noise.horizon(), hz);
    let init_std = settings.init_std as f32;
    let warm = settings.warm_start && memory.mean.len() == length;
    let keep = settings.carried();
    // The previous search's mean and kept elite, one step on.
    let (mut mean, mut carried) = if warm {
        memory.advance(keep, init_std, rng);
        (
            std::mem::take(&mut memory.mean),
            std::mem::take(&mut memory.elites),
        )
    } else {
        (vec![0.0; length], Vec::new())
    };
    let mut std = vec![init_std; length];
    let mut best: Option<(f64, Vec<f32>)> = None;
    let mut elites = Vec::new();
    let mut stats = SearchStats::default();
    let mut draws = Vec::new();
    for i in 0..settings.iterations {
        let last = i + 1 == settings.iterations;
        let fresh = settings.population(i);
        let n = fresh + carried.len() + usize::from(last);
        draws.resize(fresh * a * hz, 0.0);
        noise.fill(rng, &mut draws);
        let mut actions = vec![0.0f32; hz * n * a];
        for k in 0..hz {
            for c in 0..fresh {
                for j in 0..a {
                    let x = mean[k * a + j] + std[k * a + j] * draws[(c * a + j) * hz + k];
                    actions[(k * n + c) * a + j] = x.clamp(-1.0, 1.0);
                }
            }
            let extra = carried.iter().chain(last.then_some(&mean));
            for (c, sequence) in (fresh..).zip(extra) {
                actions[(k * n + c) * a..(k * n + c + 1) * a]
                    .copy_from_slice(&sequence[k * a..(k + 1) * a]);
            }
        }
        let mut scores = vec![0.0f64; n];
        score(&actions, &mut scores);
        stats.sequences += n;
        let elite = best_first(&scores, settings.top_k.min(n));
        if best.as_ref().is_none_or(|(s, _)| scores[elite[0]] > *s) {
            best = Some((scores[elite[0]], sequence(&actions, n, elite[0])));
        }
        refit(
            &actions,
            n,
            &elite,
            &mut mean,
            &mut std,
            settings.momentum as f32,
        );
        elites = elite.iter().map(|&c| sequence(&actions, n, c)).collect();
        carried = elites.iter().take(keep).cloned().collect();
    }
    let chosen = match best {
        Some((_, sequence)) if settings.keep_best => sequence,
        _ => mean.clone(),
    };
    *memory = PlanMemory { mean, elites };
    (chosen, stats)
}

/// Candidate indices of the `top_k` highest scores, best first.
fn best_first(scores: &[f64], top_k: usize) -> Vec<usize> {
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_unstable_by(|&x, &y| scores[y].total_cmp(&scores[x]));
    order.truncate(top_k);
    order
}

/// Candidate `c`'s sequence, `[horizon][ACTION_DIM]`, out of `n` time-major candidates.
fn sequence(actions: &[f32], n: usize, c: usize) -> Vec<f32> {
    let a = ACTION_DIM;
    let hz = actions.len() / (n * a);
    (0..hz)
        .flat_map(|k| {
            actions[(k * n + c) * a..(k * n + c + 1) * a]
                .iter()
                .copied()
        })
        .collect()
}

/// A sequence one step on: step k takes step k + 1, the last step's joints from `fill(j)`.
fn shifted(sequence: &[f32], mut fill: impl FnMut(usize) -> f32) -> Vec<f32> {
    let a = ACTION_DIM;
    let mut out = sequence[a.min(sequence.len())..].to_vec();
    out.extend((0..a).map(&mut fill));
    out
}

/// Moves `mean` and `std` per (step, joint) to the elite's, keeping `momentum` of the old.
fn refit(
    actions: &[f32],
    n: usize,
    elite: &[usize],
    mean: &mut [f32],
    std: &mut [f32],
    momentum: f32,
) {
    let a = ACTION_DIM;
    let count = elite.len() as f32;
    for (i, (m, s)) in mean.iter_mut().zip(std.iter_mut()).enumerate() {
        let (k, j) = (i / a, i % a);
        let values = elite.iter().map(|&c| actions[(k * n + c) * a + j]);
        let em = values.clone().sum::<f32>() / count;
        let var = values.map(|v| (v - em) * (v - em)).sum::<f32>() / count;
        *m = momentum * *m + (1.0 - momentum) * em;
        *s = momentum * *s + (1.0 - momentum) * var.sqrt();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use armprior_common::PlannerKind;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn settings(kind: PlannerKind) -> SearchConfig {
        SearchConfig {
            planner: kind,
            ..SearchConfig::default()
        }
    }

    /// -sum (a - target)^2 over each candidate's sequence.
    fn distance_score(target: &[f32]) -> impl FnMut(&[f32], &mut [f64]) + '_ {
        move |actions, scores| {
            let n = scores.len();
            for (c, score) in scores.iter_mut().enumerate() {
                *score = -sequence(actions, n, c)
                    .iter()
                    .zip(target)
                    .map(|(x, t)| f64::from((x - t) * (x - t)))
                    .sum::<f64>();
            }
        }
    }

    #[test]
    fn cross_entropy_finds_the_optimum_of_a_toy_objective() {
        // The optimum a*, inside [-1, 1], with return 0; CEM from N(0, 1) must land on it.
        let s = SearchConfig {
            horizon: 4,
            iterations: 10,
            candidates: 400,
            top_k: 40,
            init_std: 1.0,
            ..settings(PlannerKind::Cem)
        };
        let best: Vec<f32> = (0..4 * ACTION_DIM)
            .map(|i| -0.8 + 1.6 * i as f32 / (4 * ACTION_DIM - 1) as f32)
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let (mean, stats) = cross_entropy(&s, &mut rng, distance_score(&best));
        assert_eq!(stats.sequences, 4000);
        for (m, b) in mean.iter().zip(&best) {
            assert!((m - b).abs() < 0.05, "mean {mean:?} against {best:?}");
        }
    }

    #[test]
    fn cross_entropy_respects_the_action_bounds() {
        // The return grows with every action without limit; the best feasible sequence is all
        // ones, which clipping makes reachable and never exceedable.
        let s = SearchConfig {
            horizon: 2,
            iterations: 6,
            candidates: 200,
            top_k: 20,
            init_std: 1.0,
            ..settings(PlannerKind::Cem)
        };
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut worst_seen = 0.0f32;
        let (mean, _) = cross_entropy(&s, &mut rng, |actions, scores| {
            worst_seen = actions.iter().fold(worst_seen, |w, &x| w.max(x.abs()));
            let n = scores.len();
            for (c, score) in scores.iter_mut().enumerate() {
                *score = sequence(actions, n, c).iter().map(|&x| f64::from(x)).sum();
            }
        });
        assert!(worst_seen <= 1.0);
        assert!(mean.iter().all(|&m| m > 0.95), "{mean:?}");
    }

    /// Sample variance and lag-1 autocorrelation over many series.
    fn variance_and_lag1(beta: f64, horizon: usize) -> (f64, f64) {
        let mut noise = ColouredNoise::new(horizon, beta);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut out = vec![0.0f32; 4000 * horizon];
        noise.fill(&mut rng, &mut out);
        let (mut sq, mut lag, mut pairs) = (0.0f64, 0.0f64, 0usize);
        for series in out.chunks_exact(horizon) {
            for t in 0..horizon {
                sq += f64::from(series[t]).powi(2);
                if t + 1 < horizon {
                    lag += f64::from(series[t] * series[t + 1]);
                    pairs += 1;
                }
            }
        }
        let var = sq / out.len() as f64;
        (var, lag / pairs as f64 / var)
    }

    #[test]
    fn coloured_noise_has_unit_variance_and_the_correlation_of_its_exponent() {
        // beta = 0 is white: every s_k equal, so unit variance and no correlation.
        let (var, rho) = variance_and_lag1(0.0, 12);
        assert!((var - 1.0).abs() < 0.03, "{var}");
        assert!(rho.abs() < 0.03, "{rho}");
        // beta = 2, n = 12 by hand: s_k^2 = 1/f_k^2 = (12/min(k, 12-k))^2 with f_0 = 1/12:
        // 144 x (1 + 2 (1 + 1/4 + 1/9 + 1/16 + 1/25) + 1/36) = 144 x 3.9544. The lag-1
        // autocorrelation of the circulant series is sum_k s_k^2 cos(2 pi k / 12) / sum_k s_k^2
        // = (1 + 2 (0.8660 + 0.5/4 + 0/9 - 0.5/16 - 0.8660/25) - 1/36) / 3.9544 = 0.7133.
        let (var, rho) = variance_and_lag1(2.0, 12);
        assert!((var - 1.0).abs() < 0.05, "{var}");
        assert!((rho - 0.7133).abs() < 0.03, "{rho}");
    }

    /// Mean absolute error of the first action against a moving smooth target over 20
    /// receding-horizon calls (after 5 to settle), for the planner `s`.
    fn receding_error(s: &SearchConfig, seed: u64) -> f32 {
        let hz = s.horizon;
        // Each joint a ramp (slopes -0.05, 0, 0.05 per step), as a reach's plan would be,
        // moving one step a call as a receding horizon's target does.
        let target_at = |t: usize| -> Vec<f32> {
            (0..hz * ACTION_DIM)
                .map(|i| {
                    let (k, j) = (i / ACTION_DIM, i % ACTION_DIM);
                    (0.05 * (t + k) as f32 * (j as f32 - 1.0)).clamp(-0.9, 0.9)
                })
                .collect()
        };
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut noise = ColouredNoise::new(hz, s.noise_beta);
        let mut memory = PlanMemory::default();
        let mut error = 0.0;
        for t in 0..25 {
            let target = target_at(t);
            let (chosen, _) = match s.planner {
                PlannerKind::Icem => icem(
                    s,
                    &mut memory,
                    &mut noise,
                    &mut rng,
                    distance_score(&target),
                ),
                PlannerKind::Cem => cross_entropy(s, &mut rng, distance_score(&target)),
            };
            if t >= 5 {
                error += (0..ACTION_DIM)
                    .map(|j| (chosen[j] - target[j]).abs())
                    .sum::<f32>();
            }
        }
        error / (20 * ACTION_DIM) as f32
    }

    #[test]
    fn icem_plans_better_than_cem_on_the_same_small_budget() {
        let s = settings(PlannerKind::Icem);
        let budget = {
            let mut memory = PlanMemory::default();
            let mut noise = ColouredNoise::new(s.horizon, s.noise_beta);
            let mut rng = ChaCha8Rng::seed_from_u64(0);
            let (_, stats) = icem(&s, &mut memory, &mut noise, &mut rng, |_, _| {});
            stats.sequences
        };
        // 32 + 26 + 20 fresh, 1 carried elite in each later iteration and the mean at the end.
        assert_eq!(budget, 32 + 26 + 20 + 2 + 1);
        // Plain CEM with the same sequences per action (3 x 27) and elite.
        let cem = SearchConfig {
            planner: PlannerKind::Cem,
            candidates: budget / s.iterations,
            ..s
        };
        // Measured: iCEM 0.14-0.16 against CEM 0.35-0.40 on seeds 0-2.
        for seed in 0..3 {
            let (i, c) = (receding_error(&s, seed), receding_error(&cem, seed));
            assert!(i < 0.2 && i < 0.5 * c, "seed {seed}: iCEM {i}, CEM {c}");
        }
    }

    #[test]
    fn icem_keeps_the_best_sequence_it_scored() {
        // Whatever the objective, the sequence taken is the best one scored in any
        // iteration, not the final mean: its score is the highest the closure saw.
        let s = SearchConfig {
            warm_start: false,
            ..settings(PlannerKind::Icem)
        };
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut noise = ColouredNoise::new(s.horizon, s.noise_beta);
        let mut memory = PlanMemory::default();
        let f = |x: &[f32]| -> f64 { x.iter().map(|v| f64::from(v.sin() * v.cos())).sum() };
        let mut best_seen = f64::NEG_INFINITY;
        let (chosen, _) = icem(&s, &mut memory, &mut noise, &mut rng, |actions, scores| {
            let n = scores.len();
            for (c, score) in scores.iter_mut().enumerate() {
                *score = f(&sequence(actions, n, c));
                best_seen = best_seen.max(*score);
            }
        });
        assert_eq!(f(&chosen), best_seen);
    }

    #[test]
    fn icem_population_shrinks_by_its_decay_down_to_twice_the_elite() {
        let s = SearchConfig {
            iterations: 6,
            candidates: 100,
            top_k: 10,
            population_decay: 2.0,
            ..settings(PlannerKind::Icem)
        };
        // 100, 50, 25, then 12.5 -> 13 and below floored at 2 x 10.
        let sizes: Vec<usize> = (0..6).map(|i| s.population(i)).collect();
        assert_eq!(sizes, [100, 50, 25, 20, 20, 20]);
        assert_eq!(s.carried(), 3);
        let cem = SearchConfig {
            planner: PlannerKind::Cem,
            ..s
        };
        assert_eq!(cem.population(5), 100);
        assert_eq!(cem.carried(), 0);
    }

    #[test]
    fn advancing_a_plan_shifts_its_mean_and_keeps_only_the_carried_elite() {
        let a = ACTION_DIM;
        let seq = |base: f32| -> Vec<f32> { (0..3 * a).map(|i| base + i as f32).collect() };
        let mut memory = PlanMemory {
            mean: seq(0.0),
            elites: vec![seq(100.0), seq(200.0), seq(300.0)],
        };
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        memory.advance(2, 0.5, &mut rng);
        // Step k takes step k + 1; the mean's new last step is 0.
        assert_eq!(&memory.mean[..2 * a], &seq(0.0)[a..]);
        assert_eq!(&memory.mean[2 * a..], &[0.0; ACTION_DIM]);
        assert_eq!(memory.elites.len(), 2);
        for (elite, base) in memory.elites.iter().zip([100.0, 200.0]) {
            assert_eq!(&elite[..2 * a], &seq(base)[a..]);
            // The new last step is drawn, within the action bounds.
            assert!(elite[2 * a..].iter().all(|x| x.abs() <= 1.0));
        }
        // An empty memory (an episode's start) stays empty.
        let mut empty = PlanMemory::default();
        empty.advance(2, 0.5, &mut rng);
        assert_eq!(empty, PlanMemory::default());
    }

    #[test]
    fn a_warm_start_shifts_the_mean_and_elite_one_step() {
        let seq: Vec<f32> = (0..3 * ACTION_DIM).map(|i| i as f32).collect();
        let out = shifted(&seq, |j| -(j as f32));
        assert_eq!(&out[..2 * ACTION_DIM], &seq[ACTION_DIM..]);
        assert_eq!(&out[2 * ACTION_DIM..], &[0.0, -1.0, -2.0]);
    }
}
