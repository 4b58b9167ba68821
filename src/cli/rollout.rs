//! `armprior rollout --policy random|scripted|RUN --episodes N --out FILE.csv`: every step of
//! N episodes toward random targets, as the environment returned it: the action, the
//! observation vector, the reward and its terms, and how the episode ended. Episode i starts
//! with `reset(seed + i)`, so the Python package's `reset(seed=seed + i)` replayed with the
//! same actions must give the same rows (python/tests/test_env.py checks it on this file).

use std::path::PathBuf;

use anyhow::{bail, Context as _};
use armprior_common::{Observation, ReachEnv, COST_NAMES, OBS_DIM};

use super::ConfigArgs;

#[derive(clap::Args, Debug)]
pub struct RolloutArgs {
    /// The policy that acts: `random`, `scripted` or an `armprior train` run's folder (its
    /// config.toml is used unless --config is given), as `armprior eval --policy` takes it.
    #[arg(long, default_value = "random")]
    pub policy: String,
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Episodes to run.
    #[arg(long, default_value_t = 3)]
    pub episodes: u64,
    /// Episode seed of the first episode; episode i uses seed + i.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The CSV to write: one row per reset and per step.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// Replace an existing file.
    #[arg(long)]
    pub overwrite: bool,
}

pub fn run(args: RolloutArgs) -> anyhow::Result<()> {
    if args.out.exists() && !args.overwrite {
        bail!(
            "{} exists: pass --overwrite to replace it, or name another --out",
            args.out.display()
        );
    }
    if args.episodes == 0 {
        bail!("--episodes 0: give at least one episode");
    }
    let config = super::eval::config_for_policy(&args.policy, &args.config)
        .resolve()?
        .into_inner();
    let mut policy = super::eval::make_policy(&args.policy, &config, args.seed)?;
    let mut writer = csv::Writer::from_path(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    writer.write_record(header())?;
    let mut env = ReachEnv::new(config.env.clone(), config.costs);
    for i in 0..args.episodes {
        let seed = args.seed.wrapping_add(i);
        let (mut obs, _) = env.reset(seed);
        policy.reset(seed);
        writer.write_record(row(i, seed, 0, &obs, None))?;
        loop {
            let action = policy.act(&obs);
            let step = env.step(&action)?;
            obs = step.obs;
            let elapsed = u64::from(step.info.elapsed_steps);
            writer.write_record(row(i, seed, elapsed, &obs, Some((&action, &step))))?;
            if step.terminated || step.truncated {
                break;
            }
        }
    }
    writer
        .flush()
        .with_context(|| format!("writing {}", args.out.display()))?;
    eprintln!("wrote {}", args.out.display());
    Ok(())
}

fn header() -> Vec<String> {
    let mut columns: Vec<String> = ["episode", "seed", "step", "a1", "a2", "a3"]
        .map(String::from)
        .into();
    columns.extend(["reward", "task_reward", "cost_penalty"].map(String::from));
    columns.extend(COST_NAMES.map(String::from));
    columns.extend(["terminated", "truncated"].map(String::from));
    columns.extend((0..OBS_DIM).map(|k| format!("o{k}")));
    columns
}

/// One row: the reset's (no action, no reward) or a step's. Numbers print in Rust's shortest
/// form that reads back to the same value, the observation as the f32 the env returns.
fn row(
    episode: u64,
    seed: u64,
    step: u64,
    obs: &Observation,
    taken: Option<(&[f64; 3], &armprior_common::Step)>,
) -> Vec<String> {
    let mut out = vec![episode.to_string(), seed.to_string(), step.to_string()];
    match taken {
        None => out.extend(std::iter::repeat_n(
            String::new(),
            3 + 3 + COST_NAMES.len() + 2,
        )),
        Some((action, step)) => {
            out.extend(action.iter().map(|a| a.to_string()));
            let info = &step.info;
            out.extend(
                [step.reward, info.task_reward, info.cost_penalty]
                    .iter()
                    .chain(&info.costs.as_array())
                    .map(|v| v.to_string()),
            );
            out.extend([step.terminated, step.truncated].map(|b| b.to_string()));
        }
    }
    out.extend(obs.to_array().iter().map(|v| v.to_string()));
    out
}
