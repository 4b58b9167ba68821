//! `armprior eval --policy random|scripted|RUN_DIR`: score a policy on the grid of test
//! targets, print the scorecard and write it, each episode's metrics (`episodes.csv`), the
//! trajectories and a plot of the paths into the output folder. A PlaNet run folder is
//! scored by planning over its trained model with the decision-time costs of `--costs` (none
//! by default), so one model serves every mix.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context as _};
#[cfg(feature = "torch")]
use armprior_agent::ArmPolicy;
use armprior_common::policy_net::{MlpPolicy, PolicyWeights};
use armprior_common::{Algo, Config, Policy, RandomPolicy, ScriptedPolicy};
use armprior_evaluator::plot::{speed_profiles_svg, trajectories_svg};
use armprior_evaluator::{evaluate_split, grid_targets, Evaluation, GridSpec, Scorecard};
use indicatif::{ProgressBar, ProgressStyle};

use super::ConfigArgs;

#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// The policy to score: `random` (uniform actions), `scripted` (minimum-jerk reach by
    /// inverse kinematics), or the folder of an `armprior train` run (its policy.json, under
    /// its config.toml unless --config is given).
    #[arg(long, default_value = "scripted")]
    pub policy: String,
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Test targets: `RINGSxSECTORS` over the target annulus (default 4x8), or `X,Y;X,Y;...`.
    #[arg(long, value_name = "SPEC", allow_hyphen_values = true)]
    pub grid: Option<String>,
    /// Seed of the first episode; episode i uses seed + i [default: the config's train.seed,
    /// which is a run's own seed, so a run's folder is scored on the episodes of the run's
    /// own evaluations and its final scorecard repeats].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Output folder [default: runs/eval-POLICY-CONTROL].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Replace what the output folder holds (a run, or an earlier evaluation's scorecard);
    /// without it, such a folder is refused before anything is evaluated.
    #[arg(long)]
    pub overwrite: bool,
    /// Threads the targets are split over [config: eval.workers, default 2].
    #[arg(long)]
    pub workers: Option<usize>,
    /// PlaNet: imagined steps per candidate [config: planet.search.horizon, default 8].
    #[arg(long)]
    pub horizon: Option<usize>,
    /// PlaNet: search iterations per action [config: planet.search.iterations, default 3].
    #[arg(long)]
    pub iterations: Option<usize>,
    /// PlaNet: candidates of the first iteration [config: planet.search.candidates, default 32].
    #[arg(long)]
    pub candidates: Option<usize>,
    /// PlaNet: elite size [config: planet.search.top_k, default 4].
    #[arg(long)]
    pub top_k: Option<usize>,
    /// PlaNet: control steps each plan is followed before the next search [config:
    /// planet.search.replan_every, default 1].
    #[arg(long)]
    pub replan_every: Option<usize>,
}

/// The trained PlaNet model of run folder `run`, planning without exploration noise with the
/// config's cost weights as decision-time costs.
#[cfg(feature = "torch")]
pub fn planet_agent(
    run: &Path,
    config: &Config,
) -> anyhow::Result<armprior_planner::PlanningAgent> {
    use armprior_planner::PlanningAgent;
    let path = run.join(armprior_planner::algorithm::MODEL_FILE);
    if !path.is_file() {
        bail!(
            "{} has no {} (was it trained with --algo planet, and has it checkpointed?)",
            run.display(),
            armprior_planner::algorithm::MODEL_FILE
        );
    }
    let version = armprior_learner::read_counters(run).map_or(0, |c| c.updates);
    let device = armprior_learner::device::resolve(config.train.device)?;
    let mut agent = PlanningAgent::new(&config.planet, &config.env, config.costs, false, device);
    agent.load_file(&path, version)?;
    Ok(agent)
}

/// [`planet_agent`] as a policy of one arm, for an evaluation worker.
#[cfg(feature = "torch")]
pub fn planet_policy(run: &Path, config: &Config) -> anyhow::Result<Box<dyn Policy + Send>> {
    Ok(Box::new(ArmPolicy {
        agent: Box::new(planet_agent(run, config)?),
        arm: 0,
    }))
}

/// The trained SAC policy of run folder `run` (its `policy.json`), acting deterministically.
pub fn sac_policy(run: &Path, name: impl Into<String>) -> anyhow::Result<MlpPolicy> {
    Ok(MlpPolicy::new(PolicyWeights::read_run(run)?, name, false)?)
}

/// `config`, or, when it names no file and `policy` is a training run's folder, that run's
/// own saved config.toml, so the policy meets the arm it learned on.
pub fn config_for_policy(policy: &str, config: &ConfigArgs) -> ConfigArgs {
    let mut config = config.clone();
    let run_config = Path::new(policy).join("config.toml");
    if config.config.is_none() && !is_reference(policy) && run_config.is_file() {
        config.config = Some(run_config);
        config.saved = true;
    }
    config
}

fn is_reference(name: &str) -> bool {
    matches!(name, "random" | "scripted")
}

/// The policy `--policy NAME` names: `random`, `scripted`, or a training run's folder (SAC's
/// policy, or planning over PlaNet's model).
pub fn make_policy(
    name: &str,
    config: &Config,
    seed: u64,
) -> anyhow::Result<Box<dyn Policy + Send>> {
    Ok(match name {
        "random" => Box::new(RandomPolicy::new(seed)),
        "scripted" => Box::new(ScriptedPolicy::new(
            config.env.clone(),
            config.scripted.clone(),
        )),
        #[cfg(feature = "torch")]
        run if Path::new(run).is_dir() && config.train.algo == Algo::Planet => {
            planet_policy(Path::new(run), config)?
        }
        #[cfg(not(feature = "torch"))]
        run if Path::new(run).is_dir() && config.train.algo == Algo::Planet => {
            return Err(super::needs_torch(&format!(
                "evaluating the PlaNet run {run}"
            )));
        }
        run if Path::new(run).is_dir() => Box::new(sac_policy(
            Path::new(run),
            armprior_evaluator::sac_agent_name(config),
        )?),
        other => bail!(
            "unknown --policy {other:?}: expected random, scripted or a training run's folder"
        ),
    })
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    // A training run's folder brings its own config, so the policy meets the arm it learned on.
    let config_args = config_for_policy(&args.policy, &args.config);
    let grid = args.grid.as_deref().map(GridSpec::parse).transpose()?;
    let config = config_args.resolve_with(|config| {
        if let Some(grid) = grid {
            grid.apply(&mut config.eval);
        }
        config.eval.workers = args.workers.unwrap_or(config.eval.workers);
        let p = &mut config.planet;
        p.search.horizon = args.horizon.unwrap_or(p.search.horizon);
        p.search.iterations = args.iterations.unwrap_or(p.search.iterations);
        p.search.candidates = args.candidates.unwrap_or(p.search.candidates);
        p.search.top_k = args.top_k.unwrap_or(p.search.top_k);
        p.search.replan_every = args.replan_every.unwrap_or(p.search.replan_every);
        config.train.seed = args.seed.unwrap_or(config.train.seed);
    })?;
    // The run's own evaluations seed episode i with train.seed + i (evaluator/src/worker.rs),
    // and so does this one; --seed replaces train.seed, so the output's config.toml records
    // the seed used and evaluating with that file repeats these episodes.
    let seed = config.train.seed;
    // libtorch would otherwise take every core, and two evaluations side by side then spin
    // against each other (OpenMP busy-waits): 5x slower here.
    super::set_torch_threads(config.train.torch_threads);
    // One copy of the policy per worker; each scores a share of the targets.
    let mut policies = (0..config.eval.workers)
        .map(|_| make_policy(&args.policy, &config, seed))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let (targets, skipped) = grid_targets(&config.env, &config.eval);
    if skipped > 0 {
        eprintln!("note: skipped {skipped} grid target(s) within 2 d_target of the home position");
    }
    if targets.is_empty() {
        bail!("the grid has no target farther than 2 d_target from the home position");
    }
    let out = args.out.clone().unwrap_or_else(|| {
        let name = Path::new(&args.policy)
            .file_name()
            .map_or(args.policy.clone(), |n| n.to_string_lossy().into_owned());
        PathBuf::from(format!("runs/eval-{name}-{}", config.env.control))
    });
    // Checked before the evaluation, so a refusal costs nothing.
    super::run_folder::claim_for_evaluation(&out, args.overwrite, "--out")?;

    // The evaluated policy, and the random reference row beside it.
    eprintln!("evaluation seed {seed} (episode i uses {seed} + i)");
    let mut evaluations = vec![run_one(&config, &mut policies, &targets, seed)?];
    if args.policy != "random" {
        let mut random: Vec<Box<dyn Policy + Send>> = (0..config.eval.workers)
            .map(|_| Box::new(RandomPolicy::new(seed)) as Box<dyn Policy + Send>)
            .collect();
        evaluations.push(run_one(&config, &mut random, &targets, seed)?);
    }
    let card = Scorecard::with_human(evaluations.iter().map(Evaluation::row));
    write_run(&out, &config, &evaluations, &card, &args.policy)?;
    print!("{}", card.to_markdown());
    eprintln!("wrote {}", out.display());
    Ok(())
}

fn run_one(
    config: &Config,
    policies: &mut [Box<dyn Policy + Send>],
    targets: &[[f64; 2]],
    seed: u64,
) -> anyhow::Result<Evaluation> {
    let bar = ProgressBar::new(targets.len() as u64);
    bar.set_style(
        ProgressStyle::with_template("{prefix:>10} [{bar:30}] {pos}/{len} targets {msg} ({eta})")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    bar.set_prefix(policies.first().map_or_else(String::new, |p| p.name()));
    let mut reached = 0;
    let evaluation = evaluate_split(config, policies, targets, seed, |episode| {
        reached += usize::from(episode.success);
        bar.set_message(format!("{reached} reached"));
        bar.inc(1);
    })?;
    bar.finish_and_clear();
    Ok(evaluation)
}

fn write_run(
    out: &Path,
    config: &Config,
    evaluations: &[Evaluation],
    card: &Scorecard,
    policy: &str,
) -> anyhow::Result<()> {
    let trajectories = out.join("trajectories");
    std::fs::create_dir_all(&trajectories)
        .with_context(|| format!("creating {}", trajectories.display()))?;
    let write = |path: PathBuf, text: String| {
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
    };
    write(out.join("config.toml"), config.to_toml())?;
    write(
        out.join("scorecard.json"),
        serde_json::to_string_pretty(card)? + "\n",
    )?;
    write(out.join("scorecard.md"), card.to_markdown())?;
    for evaluation in evaluations {
        for (i, episode) in evaluation.episodes.iter().enumerate() {
            write(
                trajectories.join(format!("{}_{i:03}.csv", evaluation.agent)),
                episode.trajectory.to_csv(),
            )?;
        }
    }
    write(
        out.join("episodes.csv"),
        armprior_common::evaluation::episodes_csv(evaluations)?,
    )?;
    let refs: Vec<&Evaluation> = evaluations.iter().collect();
    let title = format!(
        "{policy} ({} control): end-effector paths",
        config.env.control
    );
    write(
        out.join("trajectories.svg"),
        trajectories_svg(&config.env, &refs, &title)?,
    )?;
    write(
        out.join("speed_profiles.svg"),
        speed_profiles_svg(&refs, "hand speed |v(t)| toward each grid target")?,
    )?;
    Ok(())
}
