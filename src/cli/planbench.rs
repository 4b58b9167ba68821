//! `armprior planbench`: what PlaNet's planners cost on this machine, side by side, in one run.
//! - per planner (`--planners`, by name: the paper's CEM, the old default's cheap CEM, iCEM at
//!   the config's settings and variants of it): sequences and imagined model steps per
//!   action, milliseconds per action without and with the five decision-time costs, and the
//!   achieved GFLOP/s (multiply-adds counted from the layer shapes, x2) against this
//!   machine's matrix-multiply peak, measured here with libtorch's own GEMM on the same
//!   number of threads;
//! - with `--policy RUN`, each planner's 32-target grid evaluation of that trained model:
//!   success, velocity peaks, SPARC, control mean and its wall time on `eval.workers`
//!   threads;
//! - planning time against the horizon, at the config's planner;
//! - model training steps per second (one JSON line per setting with `--json`, read by
//!   `bench/compare_planet_train.sh`, which times the same step in PyTorch).
//!
//! Planning time does not depend on what the model has learned (the same operations run for
//! any weights), so a fresh model is timed unless `--policy RUN_DIR` names a trained one.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::bail;
use armprior_agent::Agent;
use armprior_common::{
    Config, CostWeights, Observation, PlanetConfig, PlannerKind, ReachEnv, Validated,
};
use armprior_evaluator::{evaluate_split, grid_targets};
use armprior_planner::{ModelTrainer, PlanningAgent, SequenceReplay};
use rand::{Rng, SeedableRng};
use tch::{Device, Kind, Tensor};

use super::ConfigArgs;

#[derive(clap::Args, Debug)]
pub struct PlanbenchArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// A trained PlaNet run folder to plan with (and evaluate each planner on the grid)
    /// [default: a fresh model, timings only].
    #[arg(long, value_name = "DIR")]
    pub policy: Option<PathBuf>,
    /// The planners to compare, by name: paper (CEM 10 x 1000, top 100, std 1, the plain
    /// sum of rewards to the horizon), cheap-cem (the same at 3 x 100, top 10: the default
    /// setting before iCEM), icem (the config's planner settings with planet.search.planner = icem),
    /// icem-white (noise_beta 0), icem-cold (no warm start), icem-mean (the final mean's
    /// action, not the best sequence's), icem-2x (twice the candidates), icem-paper-objective
    /// (no discount, no imagined termination), icem-replan2 and icem-replan3 (each plan
    /// followed for 2 or 3 control steps).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "paper,cheap-cem,icem,icem-white,icem-cold,icem-mean,icem-2x,icem-paper-objective"
    )]
    pub planners: Vec<String>,
    /// Timed actions per setting (best of these is reported).
    #[arg(long, default_value_t = 5)]
    pub actions: usize,
    /// Horizons of the planning-time sweep (at the config's planner otherwise).
    #[arg(long, value_delimiter = ',', default_value = "12,24,48")]
    pub horizons: Vec<usize>,
    /// Only time model training steps, as one JSON line (for the PyTorch comparison).
    #[arg(long)]
    pub train_only: bool,
    /// Training steps to time.
    #[arg(long, default_value_t = 30)]
    pub train_steps: usize,
}

/// The planner named `name`, from the config's `[planet]` (see `--planners`).
pub fn named_planner(name: &str, base: &PlanetConfig) -> anyhow::Result<PlanetConfig> {
    let mut p = base.clone();
    let icem = |p: &mut PlanetConfig| p.search.planner = PlannerKind::Icem;
    match name {
        "paper" => p.use_paper_planner(),
        "cheap-cem" => {
            p.use_paper_planner();
            (p.search.iterations, p.search.candidates, p.search.top_k) = (3, 100, 10);
        }
        "icem" => icem(&mut p),
        "icem-white" => {
            icem(&mut p);
            p.search.noise_beta = 0.0;
        }
        "icem-cold" => {
            icem(&mut p);
            p.search.warm_start = false;
        }
        "icem-mean" => {
            icem(&mut p);
            p.search.keep_best = false;
        }
        "icem-2x" => {
            icem(&mut p);
            p.search.candidates *= 2;
        }
        "icem-paper-objective" => {
            icem(&mut p);
            (p.objective.discount, p.objective.imagined_termination) = (1.0, false);
        }
        "icem-replan2" | "icem-replan3" => {
            icem(&mut p);
            p.search.replan_every = if name == "icem-replan2" { 2 } else { 3 };
        }
        other => bail!(
            "unknown planner {other:?} in --planners: expected paper, cheap-cem, icem, \
             icem-white, icem-cold, icem-mean, icem-2x, icem-paper-objective, icem-replan2 \
             or icem-replan3"
        ),
    }
    p.validate()?;
    Ok(p)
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
    let config = bench_config(&args)?;
    // As training and evaluation set it, allocator included, so the timings are theirs.
    super::set_torch_threads(config.train.torch_threads);
    if args.train_only {
        return train_steps(&config, args.train_steps);
    }
    let planners = args
        .planners
        .iter()
        .map(|name| Ok((name.as_str(), named_planner(name, &config.planet)?)))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let mut agent = agent(&args, &config)?;
    let mut env = ReachEnv::new(config.env.clone(), CostWeights::default());
    let (obs, _) = env.reset(1);
    let timer = ActionTimer {
        obs,
        actions: args.actions,
    };
    planner_table(&config, &planners, &mut agent, &timer)?;
    if let Some(run) = &args.policy {
        grid_table(run, &config, &planners)?;
    }
    horizon_table(&config, &args.horizons, &mut agent, &timer)?;
    println!();
    train_steps(&config, args.train_steps)
}

/// The config: the flags' over a trained run's own (its model's sizes), as `armprior eval`
/// takes it.
fn bench_config(args: &PlanbenchArgs) -> anyhow::Result<Validated<Config>> {
    let mut config_args = args.config.clone();
    if let (None, Some(run)) = (&config_args.config, &args.policy) {
        let run_config = run.join("config.toml");
        if run_config.is_file() {
            config_args.config = Some(run_config);
        }
    }
    config_args.resolve()
}

/// Every decision-time cost at 0.1: what the "five costs" columns plan with.
fn all_costs() -> CostWeights {
    CostWeights::parse("duration=0.1,energy=0.1,directness=0.1,smoothness=0.1,continuity=0.1")
        .expect("five named costs parse")
}

/// Times a planner's action in one observation.
struct ActionTimer {
    obs: Observation,
    /// Consecutive searches of one episode timed, so iCEM's warm start is in play.
    actions: usize,
}

impl ActionTimer {
    /// Seconds per action (best of the searches). A planner that follows each plan for
    /// `replan_every` steps searches once per that many actions: its search is timed alone
    /// (every call a search) and shared out over them.
    fn seconds(&self, agent: &mut PlanningAgent, planet: &PlanetConfig, costs: CostWeights) -> f64 {
        let mut every_step = planet.clone();
        every_step.search.replan_every = 1;
        agent.set_settings(every_step);
        agent.set_cost_weights(costs);
        agent.reset(0, 1);
        let search = best_of(self.actions, || {
            agent.plan(0, &self.obs);
        });
        search / planet.search.replan_every as f64
    }
}

/// Each planner's work and time per action, and its share of libtorch's matmul peak.
fn planner_table(
    config: &Config,
    planners: &[(&str, PlanetConfig)],
    agent: &mut PlanningAgent,
    timer: &ActionTimer,
) -> anyhow::Result<()> {
    let peak = [256, 512, 1024]
        .into_iter()
        .map(matmul_gflops)
        .fold(0.0, f64::max);
    println!(
        "libtorch float32 matrix-multiply peak (best of n = 256, 512, 1024), {} thread(s): \
         {peak:.1} GFLOP/s\n",
        config.train.torch_threads
    );
    println!(
        "| planner | settings | sequences / action | model steps / action | of the paper's | \
         ms / action, no costs | ms / action, five costs | GFLOP/s | % of matmul peak |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|---:|---:|");
    let paper_steps = {
        let mut p = config.planet.clone();
        p.use_paper_planner();
        p.search.iterations * p.search.candidates * p.search.horizon
    };
    for (name, planet) in planners {
        let plain = timer.seconds(agent, planet, CostWeights::default());
        let stats = agent.last_stats();
        let costly = timer.seconds(agent, planet, all_costs());
        let macs = agent.model().planning_macs_per_step(stats.decoded) as f64;
        let steps = stats.imagined_steps / planet.search.replan_every as u64;
        // The value head, where it plans with one, runs once per sequence, not per step.
        let sequences = steps as f64 / planet.search.horizon as f64;
        let value_macs = if planet.model.terminal_value {
            agent.model().value_macs() as f64
        } else {
            0.0
        };
        let gflops = 2.0 * (macs * steps as f64 + value_macs * sequences) / plain / 1e9;
        println!(
            "| {name} | {} | {} | {} | {:.1}% | {:.1} | {:.1} | {gflops:.1} | {:.0}% |",
            planet.planner_label(),
            steps / planet.search.horizon as u64,
            steps,
            100.0 * steps as f64 / paper_steps as f64,
            1e3 * plain,
            1e3 * costly,
            100.0 * gflops / peak
        );
    }
    Ok(())
}

/// Time per action of the config's planner at each of `horizons`.
fn horizon_table(
    config: &Config,
    horizons: &[usize],
    agent: &mut PlanningAgent,
    timer: &ActionTimer,
) -> anyhow::Result<()> {
    println!(
        "\nPlanning time against horizon ({}):\n",
        config.planet.planner_label()
    );
    println!("| horizon | ms / action, no costs | ms / action, five costs |");
    println!("|---:|---:|---:|");
    for &horizon in horizons {
        let mut planet = config.planet.clone();
        planet.search.horizon = horizon;
        planet.validate()?;
        let plain = timer.seconds(agent, &planet, CostWeights::default());
        let costly = timer.seconds(agent, &planet, all_costs());
        println!("| {horizon} | {:.1} | {:.1} |", 1e3 * plain, 1e3 * costly);
    }
    Ok(())
}

/// The trained model of `--policy`, or a fresh one.
fn agent(args: &PlanbenchArgs, config: &Config) -> anyhow::Result<PlanningAgent> {
    Ok(match &args.policy {
        Some(dir) => super::eval::planet_agent(dir, config)?,
        None => {
            let device = armprior_learner::device::resolve(config.train.device)?;
            let mut agent =
                PlanningAgent::new(&config.planet, &config.env, config.costs, false, device);
            let fresh = ModelTrainer::new(&config.planet, &config.env, 0, device).export(
                "planbench",
                0,
                false,
            );
            agent.load(&fresh)?;
            agent
        }
    })
}

/// Each planner's grid evaluation of the trained model in `run`, without costs.
fn grid_table(
    run: &std::path::Path,
    config: &Config,
    planners: &[(&str, PlanetConfig)],
) -> anyhow::Result<()> {
    let (targets, _) = grid_targets(&config.env, &config.eval);
    println!(
        "\nGrid evaluation of {} ({} targets, no costs, {} worker(s)):\n",
        run.display(),
        targets.len(),
        config.eval.workers
    );
    println!("| planner | success | velocity peaks | SPARC | control mean | wall s |");
    println!("|---|---:|---:|---:|---:|---:|");
    for (name, planet) in planners {
        let mut cfg = config.clone();
        cfg.planet = planet.clone();
        cfg.costs = CostWeights::default();
        let mut policies = (0..cfg.eval.workers)
            .map(|_| super::eval::planet_policy(run, &cfg))
            .collect::<anyhow::Result<Vec<_>>>()?;
        let start = Instant::now();
        let evaluation = evaluate_split(&cfg, &mut policies, &targets, 0, |_| {})?;
        let seconds = start.elapsed().as_secs_f64();
        let row = evaluation.row();
        let mean = |metric: &str| row.metrics.get(metric).map_or(f64::NAN, |s| s.mean);
        println!(
            "| {name} | {:.0}% | {:.2} | {:.2} | {:.3} | {seconds:.1} |",
            100.0 * evaluation.success_rate(),
            mean("velocity_peaks"),
            mean("spectral_arc_length"),
            mean("control_mean"),
        );
    }
    Ok(())
}

/// Times model training steps on sequences of random-action episodes of the real arm and
/// prints one JSON line.
fn train_steps(config: &Config, steps: usize) -> anyhow::Result<()> {
    let p = &config.planet;
    let mut replay = SequenceReplay::new(p.train.replay_capacity);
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
    let device = armprior_learner::device::resolve(config.train.device)?;
    let mut trainer = ModelTrainer::new(p, &config.env, 0, device);
    let chunks = replay.sample(p.train.batch_size, p.train.chunk_length, &mut rng);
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
         \"threads\": {}, \"train_threads\": {}, \"steps\": {steps}, \
         \"seconds\": {seconds:.4}, \"steps_per_second\": {:.3}}}",
        p.train.batch_size,
        p.train.chunk_length,
        config.train.torch_threads,
        p.train.threads,
        steps as f64 / seconds
    );
    Ok(())
}
