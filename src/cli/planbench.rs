//! `armprior planbench`: what PlaNet costs on this machine, in one run.
//! - milliseconds per action of the CEM planner at the default settings and at the cheaper
//!   collection setting (with and without decision-time costs);
//! - planning time against the horizon;
//! - the planner's achieved FLOP/s (multiply-adds counted from the layer shapes, x2) against
//!   this machine's matrix-multiply peak, measured here with libtorch's own GEMM on the same
//!   number of threads;
//! - model training steps per second (one JSON line per setting with `--json`, read by
//!   `bench/compare_planet_train.sh`, which times the same step in PyTorch).
//!
//! Planning time does not depend on what the model has learned (the same operations run for
//! any weights), so a fresh model is timed unless `--policy RUN_DIR` names a trained one.

use std::path::PathBuf;
use std::time::Instant;

use armprior_bus::Agent;
use armprior_common::{CostWeights, ReachEnv};
use armprior_planner::cem::CemSettings;
use armprior_planner::{ModelTrainer, PlanningAgent, SequenceReplay};
use rand::{Rng, SeedableRng};
use tch::{Device, Kind, Tensor};

use super::ConfigArgs;

#[derive(clap::Args, Debug)]
pub struct PlanbenchArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// A trained PlaNet run folder to plan with [default: a fresh model].
    #[arg(long, value_name = "DIR")]
    pub policy: Option<PathBuf>,
    /// Timed actions per setting (best of these is reported).
    #[arg(long, default_value_t = 5)]
    pub actions: usize,
    /// Horizons of the planning-time sweep (at the cheap setting's other values).
    #[arg(long, value_delimiter = ',', default_value = "3,6,12,24")]
    pub horizons: Vec<usize>,
    /// Only time model training steps, as one JSON line (for the PyTorch comparison).
    #[arg(long)]
    pub train_only: bool,
    /// Training steps to time.
    #[arg(long, default_value_t = 30)]
    pub train_steps: usize,
}

/// The cheaper CEM setting the README's PlaNet runs collect data with: a fifth of the
/// candidates and elite, half the iterations.
pub fn cheap(cem: CemSettings) -> CemSettings {
    CemSettings {
        horizon: cem.horizon,
        iterations: (cem.iterations / 2).max(1),
        candidates: (cem.candidates / 5).max(1),
        top_k: (cem.top_k / 5).max(1),
    }
}

/// Best seconds per call of `f` over `n` calls, after one warm-up call.
fn best_of(n: usize, mut f: impl FnMut()) -> f64 {
    f();
    (0..n)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed().as_secs_f64()
        })
        .fold(f64::INFINITY, f64::min)
}

/// GFLOP/s of libtorch's float32 matrix multiply at size `n` (2 n^3 FLOPs per product).
fn matmul_gflops(n: i64) -> f64 {
    let a = Tensor::randn([n, n], (Kind::Float, Device::Cpu));
    let b = Tensor::randn([n, n], (Kind::Float, Device::Cpu));
    let seconds = best_of(5, || {
        let _ = a.mm(&b);
    });
    2.0 * (n as f64).powi(3) / seconds / 1e9
}

pub fn run(args: PlanbenchArgs) -> anyhow::Result<()> {
    let config = args.config.resolve()?;
    tch::set_num_threads(config.train.torch_threads);
    if args.train_only {
        return train_steps(&config, args.train_steps);
    }
    let mut agent = match &args.policy {
        Some(dir) => super::eval::planet_agent(dir, &config)?,
        None => {
            let mut agent = PlanningAgent::new(&config.planet, &config.env, config.costs, false);
            let fresh = ModelTrainer::new(&config.planet, 0).export("planbench", 0, false);
            agent.load(&fresh)?;
            agent
        }
    };
    let mut env = ReachEnv::new(config.env.clone(), CostWeights::default());
    let (obs, _) = env.reset(1);
    agent.reset(0, 1);
    let time_action = |agent: &mut PlanningAgent, cem: CemSettings, costs: CostWeights| {
        agent.set_cem(cem);
        agent.set_cost_weights(costs);
        best_of(args.actions, || {
            agent.plan(0, &obs);
        })
    };
    let peak = [256, 512, 1024]
        .into_iter()
        .map(matmul_gflops)
        .fold(0.0, f64::max);
    let all_costs =
        CostWeights::parse("duration=0.1,energy=0.1,directness=0.1,smoothness=0.1,continuity=0.1")?;
    let default = CemSettings::new(&config.planet);
    println!(
        "libtorch float32 matrix-multiply peak (best of n = 256, 512, 1024), {} thread(s): \
         {peak:.1} GFLOP/s\n",
        config.train.torch_threads
    );
    println!("| CEM setting | costs | ms / action | imagined steps / action | GFLOP/s | % of matmul peak |");
    println!("|---|---|---:|---:|---:|---:|");
    for (label, cem) in [("default", default), ("cheap", cheap(default))] {
        for (costs_label, costs) in [
            ("none", CostWeights::default()),
            ("all five at 0.1", all_costs),
        ] {
            let seconds = time_action(&mut agent, cem, costs);
            let stats = agent.last_stats();
            let macs = agent.model().planning_macs_per_step(stats.decoded) as f64;
            let gflops = 2.0 * macs * stats.imagined_steps as f64 / seconds / 1e9;
            println!(
                "| {label}: horizon {}, {} iterations, {} candidates, top {} | {costs_label} | {:.1} | {} | {gflops:.1} | {:.0}% |",
                cem.horizon,
                cem.iterations,
                cem.candidates,
                cem.top_k,
                1e3 * seconds,
                stats.imagined_steps,
                100.0 * gflops / peak
            );
        }
    }
    println!("\nPlanning time against horizon (cheap setting otherwise, costs none / all five):\n");
    println!("| horizon | ms / action, no costs | ms / action, five costs |");
    println!("|---:|---:|---:|");
    for &horizon in &args.horizons {
        let cem = CemSettings {
            horizon,
            ..cheap(default)
        };
        let plain = time_action(&mut agent, cem, CostWeights::default());
        let costly = time_action(&mut agent, cem, all_costs);
        println!("| {horizon} | {:.1} | {:.1} |", 1e3 * plain, 1e3 * costly);
    }
    println!();
    train_steps(&config, args.train_steps)
}

/// Times model training steps on sequences of random-action episodes of the real arm and
/// prints one JSON line.
fn train_steps(config: &armprior_common::Config, steps: usize) -> anyhow::Result<()> {
    let p = &config.planet;
    let mut replay = SequenceReplay::new(p.replay_capacity);
    let mut env = ReachEnv::new(config.env.clone(), CostWeights::default());
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    for episode in 0..40 {
        let (mut obs, _) = env.reset(episode);
        loop {
            let action = std::array::from_fn(|_| rng.random_range(-1.0..=1.0));
            let step = env.step(&action)?;
            let t = armprior_common::transition::Transition {
                obs: obs.to_array(),
                action: action.map(|a| a as f32),
                reward: step.info.task_reward as f32,
                next_obs: step.obs.to_array(),
                terminated: step.terminated,
                truncated: step.truncated,
            };
            replay.push(t.as_ref());
            obs = step.obs;
            if step.terminated || step.truncated {
                break;
            }
        }
    }
    let mut trainer = ModelTrainer::new(p, 0);
    let chunks = replay.sample(p.batch_size, p.chunk_length, &mut rng);
    for _ in 0..3 {
        trainer.train_on(&chunks);
    }
    let start = Instant::now();
    for _ in 0..steps {
        trainer.train_on(&chunks);
    }
    let seconds = start.elapsed().as_secs_f64();
    println!(
        "{{\"implementation\": \"armprior (tch)\", \"batch\": {}, \"chunk\": {}, \
         \"threads\": {}, \"steps\": {steps}, \"seconds\": {seconds:.4}, \
         \"steps_per_second\": {:.3}}}",
        p.batch_size,
        p.chunk_length,
        config.train.torch_threads,
        steps as f64 / seconds
    );
    Ok(())
}
