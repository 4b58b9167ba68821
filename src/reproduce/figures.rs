//! The paper's two figures of movements, redrawn from the first seed's trained policies,
//! evaluated again on their grid (their own `config.toml`, episode seeds from 0): Fig. 1b, the
//! hand's paths of the energy agent (blue) over the baseline's (grey), and Fig. 1c, the joint
//! velocities of the continuity agent (blue) against the baseline's (grey). A figure whose
//! policies are not in the folder (a committed copy keeps no `policy.json`) is kept as drawn.

use std::path::Path;

use anyhow::Context as _;
use armprior_common::Config;
use armprior_evaluator::plot::{joint_velocities_svg, trajectories_svg};
use armprior_evaluator::{evaluate, grid_targets, Evaluation};

use super::TABLE_WEIGHT;
use crate::sweep::spec::{SweepSpec, Trial};

/// One figure: where it went, or why it could not be drawn.
pub struct Figure {
    pub title: &'static str,
    pub file: &'static str,
    pub drawn: Result<String, String>,
}

/// Draws both figures into `DIR/figures/` (DIR a setting's folder) from the model-free sweep
/// in `free_dir`.
pub fn write(dir: &Path, free_dir: &Path, spec: &SweepSpec) -> anyhow::Result<Vec<Figure>> {
    let out = dir.join("figures");
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let trials = spec.trials()?;
    let seed = spec.seeds.first().copied().unwrap_or(0);
    let pick = |cost: &str, weight: Option<f64>| {
        trials
            .iter()
            .find(|t| t.cost == cost && t.weight == weight && t.seed == seed)
    };
    let baseline = pick("none", None);
    let mut figures = Vec::new();
    for (title, file, cost, draw) in [
        (
            "Fig. 1b: end-effector paths, energy agent (blue) against the baseline (grey)",
            "fig1b-paths.svg",
            "energy",
            Draw::Paths,
        ),
        (
            "Fig. 1c: joint velocities, continuity agent (blue) against the baseline (grey)",
            "fig1c-joint-velocities.svg",
            "continuity",
            Draw::Joints,
        ),
    ] {
        let drawn = match (baseline, pick(cost, Some(TABLE_WEIGHT))) {
            (Some(baseline), Some(agent)) if kept(free_dir, &out.join(file), baseline, agent) => {
                Ok(format!("{} and {}", baseline.id, agent.id))
            }
            (Some(baseline), Some(agent)) => {
                figure(free_dir, &out.join(file), baseline, agent, seed, draw)
                    .map_err(|e| format!("{e:#}"))
            }
            _ => Err(format!(
                "the sweep has no seed-{seed} baseline and {cost} trials"
            )),
        };
        figures.push(Figure { title, file, drawn });
    }
    Ok(figures)
}

/// A figure drawn before whose policies are gone (a committed copy): kept as it is.
fn kept(free_dir: &Path, svg: &Path, baseline: &Trial, agent: &Trial) -> bool {
    let policy = |t: &Trial| free_dir.join("runs").join(&t.id).join("policy.json");
    svg.is_file() && !(policy(baseline).is_file() && policy(agent).is_file())
}

#[derive(Clone, Copy)]
enum Draw {
    Paths,
    Joints,
}

fn figure(
    free_dir: &Path,
    path: &Path,
    baseline: &Trial,
    agent: &Trial,
    seed: u64,
    draw: Draw,
) -> anyhow::Result<String> {
    let label = format!("{} (w = {TABLE_WEIGHT}, seed {seed})", agent.cost);
    let (config, agent_eval) = replay(free_dir, agent, &label)?;
    let (_, baseline_eval) = replay(free_dir, baseline, &format!("baseline (seed {seed})"))?;
    let svg = match draw {
        Draw::Paths => trajectories_svg(
            &config.env,
            &[&agent_eval, &baseline_eval],
            "hand paths toward each grid target",
        )?,
        Draw::Joints => joint_velocities_svg(
            &[&agent_eval, &baseline_eval],
            "joint velocities toward each grid target",
        )?,
    };
    std::fs::write(path, svg).with_context(|| format!("writing {}", path.display()))?;
    Ok(format!("{} and {}", baseline.id, agent.id))
}

/// The trained policy of `trial` on its grid, as `armprior eval --policy RUN` runs it.
fn replay(free_dir: &Path, trial: &Trial, label: &str) -> anyhow::Result<(Config, Evaluation)> {
    let run = free_dir.join("runs").join(&trial.id);
    let mut policy = crate::cli::eval::sac_policy(&run, label)?;
    let config = Config::read_saved(&run.join("config.toml"))?;
    let (targets, _) = grid_targets(&config.env, &config.eval);
    Ok((
        config.clone(),
        evaluate(&config, &mut policy, &targets, 0, |_| {})?,
    ))
}
