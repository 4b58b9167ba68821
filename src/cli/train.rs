//! `armprior train`: SAC with any cost mix, in one process. N actors step their own arms with
//! the pure-Rust policy from the learner's latest exported weights (uniform random actions
//! until learning starts), the learner holds the configured update-to-data ratio, and the
//! grid evaluator scores the deterministic policy every `train.eval_period` steps.
//!
//! Writes into the run folder: `config.toml`, `metrics.csv` (the learning curve),
//! `learning_curve.svg`, `policy.json` (what `armprior eval --policy DIR` loads),
//! `checkpoint/` (safetensors networks and counters), and the final `scorecard.json`/`.md`.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context as _;
use armprior_common::policy_net::MlpPolicy;
use armprior_common::transition::Transition;
use armprior_common::{Config, Observation, Policy, RandomPolicy, ReachEnv};
use armprior_evaluator::{evaluate, grid_targets, Scorecard};
use armprior_learner::{Batch, ReplayBuffer, Sac, UpdateStats};
use indicatif::{ProgressBar, ProgressStyle};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use super::ConfigArgs;

#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Environment steps over all actors [config: train.steps, default 100000].
    #[arg(long)]
    pub steps: Option<u64>,
    /// Arms simulated side by side [config: train.actors, default 4].
    #[arg(long)]
    pub actors: Option<usize>,
    /// Seed of the run [config: train.seed, default 0].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run folder [default: runs/sac-CONTROL-COSTS-seedS].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// One arm and the episode it is in.
struct Actor {
    env: ReachEnv,
    obs: Observation,
    episode_seed: u64,
    episode_return: f64,
}

/// Counters between two rows of the learning curve.
#[derive(Default)]
struct Window {
    episodes: u32,
    successes: u32,
    returns: f64,
    updates: u32,
    stats: UpdateStats,
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    let mut config = args.config.resolve()?;
    if let Some(steps) = args.steps {
        config.train.steps = steps;
    }
    if let Some(actors) = args.actors {
        config.train.actors = actors;
    }
    if let Some(seed) = args.seed {
        config.train.seed = seed;
    }
    config.validate()?;
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from(format!(
            "runs/sac-{}-{}-seed{}",
            config.env.control,
            config.costs.label().replace(['=', ','], "_"),
            config.train.seed
        ))
    });
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    std::fs::write(out.join("config.toml"), config.to_toml())?;
    tch::set_num_threads(config.train.torch_threads);
    train(&config, &out)
}

fn train(config: &Config, out: &Path) -> anyhow::Result<()> {
    let t = &config.train;
    let sac_cfg = &config.sac;
    let seed = t.seed;
    let mut sac = Sac::new(sac_cfg, seed)?;
    let mut replay = ReplayBuffer::new(sac_cfg.replay_capacity);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5ac);
    let mut batch = Batch::default();

    // Actor k runs episodes with seeds seed * 1_000_003 + k, + N, + 2N, ...: disjoint streams.
    let base = seed.wrapping_mul(1_000_003);
    let mut actors: Vec<Actor> = (0..t.actors)
        .map(|k| {
            let mut env = ReachEnv::new(config.env.clone(), config.costs);
            let episode_seed = base + k as u64;
            let obs = env.reset(episode_seed).0;
            Actor {
                env,
                obs,
                episode_seed,
                episode_return: 0.0,
            }
        })
        .collect();
    let mut explore = RandomPolicy::new(seed);
    let mut policy = MlpPolicy::new(sac.policy_weights()?, "sac", true)?;
    policy.reset(seed);
    let (targets, _) = grid_targets(&config.env, &config.eval);

    let mut curve = std::fs::File::create(out.join("metrics.csv"))?;
    writeln!(
        curve,
        "env_steps,updates,seconds,episodes,train/episode_return,train/success_rate,\
         losses/critic,losses/actor,losses/alpha,alpha,entropy,buffer_size,\
         updates_per_second,transitions_per_second,eval/success_rate"
    )?;
    let bar = ProgressBar::new(t.steps);
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} steps {msg} (ETA {eta})",
        )
        .expect("a valid template")
        .progress_chars("=> "),
    );

    let start = Instant::now();
    let mut window = Window::default();
    let mut window_start = (Instant::now(), 0u64, 0u64);
    let mut updates_due = 0.0;
    let mut last_eval: Option<f64> = None;
    let mut steps = 0u64;
    while steps < t.steps {
        for actor in actors.iter_mut() {
            let learning = steps >= sac_cfg.learning_starts;
            let action = if learning {
                policy.act(&actor.obs)
            } else {
                explore.act(&actor.obs)
            };
            let step = actor.env.step(&action)?;
            let transition = Transition {
                obs: actor.obs.to_array(),
                action: action.map(|a| a as f32),
                reward: step.reward as f32,
                next_obs: step.obs.to_array(),
                terminated: step.terminated,
            };
            replay.push(&transition);
            actor.episode_return += step.reward;
            actor.obs = step.obs;
            if step.terminated || step.truncated {
                window.episodes += 1;
                window.successes += u32::from(step.terminated);
                window.returns += actor.episode_return;
                actor.episode_return = 0.0;
                actor.episode_seed += t.actors as u64;
                actor.obs = actor.env.reset(actor.episode_seed).0;
                policy.reset(actor.episode_seed);
            }
            steps += 1;
            if learning {
                updates_due += sac_cfg.update_to_data_ratio;
            }
        }
        while updates_due >= 1.0 {
            replay.sample_into(sac_cfg.batch_size, &mut rng, &mut batch);
            window.stats = sac.update(&batch);
            window.updates += 1;
            updates_due -= 1.0;
            if sac.updates() % sac_cfg.weight_publish_period == 0 {
                policy.set_weights(sac.policy_weights()?)?;
            }
        }
        bar.set_position(steps);

        // One pass of the actors advances `steps` by t.actors: act on the multiples crossed.
        let crossed = |period: u64| steps / period != (steps - t.actors as u64) / period;
        if crossed(t.eval_period) && steps >= sac_cfg.learning_starts {
            let mut greedy = MlpPolicy::new(sac.policy_weights()?, "sac", false)?;
            let evaluation = evaluate(config, &mut greedy, &targets, seed, |_| {})?;
            last_eval = Some(evaluation.success_rate());
        }
        if crossed(t.log_period) || steps >= t.steps {
            let (w_time, w_steps, w_updates) = window_start;
            let dt = w_time.elapsed().as_secs_f64().max(1e-9);
            let success = f64::from(window.successes) / f64::from(window.episodes.max(1));
            let ups = (sac.updates() - w_updates) as f64 / dt;
            let tps = (steps - w_steps) as f64 / dt;
            writeln!(
                curve,
                "{steps},{},{:.2},{},{:.4},{success:.4},{:.6},{:.6},{:.6},{:.6},{:.4},{},{ups:.1},{tps:.1},{}",
                sac.updates(),
                start.elapsed().as_secs_f64(),
                window.episodes,
                window.returns / f64::from(window.episodes.max(1)),
                window.stats.critic_loss,
                window.stats.actor_loss,
                window.stats.alpha_loss,
                window.stats.alpha,
                window.stats.entropy,
                replay.len(),
                last_eval.map_or(String::new(), |e| format!("{e:.4}")),
            )?;
            curve.flush()?;
            bar.set_message(format!(
                "{ups:.0} upd/s, train success {:.0}%{}",
                100.0 * success,
                last_eval.map_or(String::new(), |e| format!(", eval {:.0}%", 100.0 * e))
            ));
            window = Window::default();
            window_start = (Instant::now(), steps, sac.updates());
        }
    }
    bar.finish_and_clear();

    // The run folder: policy, checkpoint, final scorecard and the learning curve plot.
    let weights = sac.policy_weights()?;
    std::fs::write(out.join("policy.json"), serde_json::to_string(&weights)?)?;
    let checkpoint = out.join("checkpoint");
    std::fs::create_dir_all(&checkpoint)?;
    sac.save(&checkpoint)?;
    std::fs::write(
        checkpoint.join("counters.json"),
        format!(
            "{{\"env_steps\": {steps}, \"updates\": {}, \"seconds\": {:.2}}}\n",
            sac.updates(),
            start.elapsed().as_secs_f64()
        ),
    )?;
    let mut greedy = MlpPolicy::new(weights, super::sac_agent_name(config), false)?;
    let trained = evaluate(config, &mut greedy, &targets, seed, |_| {})?;
    let mut random = RandomPolicy::new(seed);
    let reference = evaluate(config, &mut random, &targets, seed, |_| {})?;
    let card = Scorecard::with_human([trained.row(), reference.row()]);
    std::fs::write(
        out.join("scorecard.json"),
        serde_json::to_string_pretty(&card)? + "\n",
    )?;
    std::fs::write(out.join("scorecard.md"), card.to_markdown())?;
    let curve_text = std::fs::read_to_string(out.join("metrics.csv"))?;
    std::fs::write(
        out.join("learning_curve.svg"),
        super::curve::learning_curve_svg(
            &curve_text,
            &format!("SAC, costs {}", config.costs.label()),
        ),
    )?;
    print!("{}", card.to_markdown());
    eprintln!(
        "trained {steps} steps, {} updates in {:.0} s; wrote {}",
        sac.updates(),
        start.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(())
}
