//! A sweep's results, from its finished trials' run folders: `results.csv` (one row per
//! trial), `table.md` (the paper's Table 1 layout per weight, with the spread over seeds) and
//! the plots of [`super::plots`].

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context as _;
use armprior_bus::ScorecardMessage;
use armprior_common::curve::Curve;
use armprior_common::scorecard::{Row, Scorecard, Stat, METRIC_HEADINGS};
use armprior_common::METRIC_NAMES;

use super::ledger::{seconds_between, Ledger, State};
use super::spec::{SweepSpec, Trial, TrialKind};

/// The success rate a trial must reach for "steps to 95%".
const SOLVED: f64 = 0.95;

/// One finished trial.
#[derive(Debug, Clone)]
pub struct Finished {
    pub trial: Trial,
    /// The trial's own row of its final scorecard.
    pub row: Row,
    /// The random policy's row, where the scorecard has one.
    pub random: Option<Row>,
    /// The first evaluation at >= 95%: (environment steps, wall seconds into the run).
    pub solved_at: Option<(u64, Option<f64>)>,
    pub env_steps: Option<u64>,
    /// Wall seconds of its last attempt.
    pub wall_seconds: Option<f64>,
    /// Every evaluation: (environment steps, success rate), in step order.
    pub curve: Vec<(u64, f64)>,
}

/// Reads every done trial; trials whose folder cannot be read are skipped with a warning.
pub fn finished(dir: &Path, spec: &SweepSpec, ledger: &Ledger) -> anyhow::Result<Vec<Finished>> {
    let mut out = Vec::new();
    for trial in spec.trials()? {
        let Some(record) = ledger.get(&trial.id) else {
            continue;
        };
        if record.state != State::Done {
            continue;
        }
        let run_dir = dir.join("runs").join(&trial.id);
        match read_trial(&run_dir, trial) {
            Ok(mut f) => {
                f.wall_seconds = seconds_between(&record.started, &record.ended);
                out.push(f);
            }
            Err(e) => tracing::warn!("skipping {}: {e:#}", run_dir.display()),
        }
    }
    Ok(out)
}

fn read_trial(run_dir: &Path, trial: Trial) -> anyhow::Result<Finished> {
    let path = run_dir.join("scorecard.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let card: Scorecard = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a scorecard", path.display()))?;
    let row = card
        .scored_row()
        .cloned()
        .with_context(|| format!("{} has no trained agent's row", path.display()))?;
    let random = card.row("random").cloned();
    let curve = match trial.kind {
        TrialKind::Train => evaluations(run_dir),
        TrialKind::Evaluate { .. } => Vec::new(),
    };
    let solved_step = curve.iter().find(|(_, s)| *s >= SOLVED).map(|(s, _)| *s);
    let solved_at = solved_step.map(|step| (step, seconds_at(run_dir, step)));
    Ok(Finished {
        env_steps: (trial.kind == TrialKind::Train)
            .then(|| super::run::latest(run_dir).map(|(s, _)| s))
            .flatten(),
        trial,
        row,
        random,
        solved_at,
        wall_seconds: None,
        curve,
    })
}

/// The run's evaluations, `scorecards/<version>.json`: (environment steps, success rate).
pub fn evaluations(run_dir: &Path) -> Vec<(u64, f64)> {
    let Ok(entries) = std::fs::read_dir(run_dir.join("scorecards")) else {
        return Vec::new();
    };
    let mut curve: Vec<(u64, f64)> = entries
        .flatten()
        .filter_map(|e| {
            let card = ScorecardMessage::from_json(&std::fs::read(e.path()).ok()?)?;
            // Scorecards of a planner with decision-time costs are not the training curve.
            (!card.scored_with_planner_costs()).then_some((card.env_steps, card.success_rate))
        })
        .collect();
    curve.sort_by_key(|(s, _)| *s);
    curve
}

/// Wall seconds into the run at `step`: the first learning-curve row at or past it.
fn seconds_at(run_dir: &Path, step: u64) -> Option<f64> {
    let curve = Curve::read(&run_dir.join("metrics.csv")).ok()?;
    let row = curve.rows.into_iter().find(|row| row.env_steps >= step)?;
    Some(row.seconds)
}

/// Writes `results.csv`, `table.md` and `plots/`; returns how many trials they hold.
pub fn write(dir: &Path, spec: &SweepSpec, ledger: &Ledger) -> anyhow::Result<usize> {
    let finished = finished(dir, spec, ledger)?;
    write_csv(&dir.join("results.csv"), &finished)?;
    std::fs::write(dir.join("table.md"), table(spec, &finished))?;
    super::plots::write(&dir.join("plots"), spec, &finished)?;
    Ok(finished.len())
}

fn write_csv(path: &Path, finished: &[Finished]) -> anyhow::Result<()> {
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("writing {}", path.display()))?;
    let mut header: Vec<String> = [
        "id",
        "algo",
        "control",
        "sac_variant",
        "costs",
        "weight",
        "seed",
        "success_rate",
        "steps_to_95",
        "seconds_to_95",
        "env_steps",
        "wall_seconds",
    ]
    .map(String::from)
    .to_vec();
    for m in METRIC_NAMES {
        header.extend(["mean", "min", "max"].map(|s| format!("{m}_{s}")));
    }
    w.write_record(&header)?;
    let opt = |v: Option<String>| v.unwrap_or_default();
    for f in finished {
        let c = &f.trial.config;
        let mut row = vec![
            f.trial.id.clone(),
            c.train.algo.to_string(),
            c.env.control.to_string(),
            c.sac.variant.to_string(),
            f.trial.cost.clone(),
            opt(f.trial.weight.map(|w| w.to_string())),
            f.trial.seed.to_string(),
            opt(f.row.success_rate.map(|s| s.to_string())),
            opt(f.solved_at.map(|(s, _)| s.to_string())),
            opt(f.solved_at.and_then(|(_, t)| t).map(|t| format!("{t:.1}"))),
            opt(f.env_steps.map(|s| s.to_string())),
            opt(f.wall_seconds.map(|t| format!("{t:.1}"))),
        ];
        for stat in f.row.metrics.0 {
            match stat {
                Some(s) => row.extend([s.mean, s.min, s.max].map(|v| v.to_string())),
                None => row.extend(std::iter::repeat_n(String::new(), 3)),
            }
        }
        w.write_record(&row)?;
    }
    w.flush()?;
    Ok(())
}

/// The seeds of one table row, pooled: `[min, max] ~ mean` over every seed's grid, and the
/// spread of the seed means (mean +- sample std) when there are several seeds.
fn pooled_cell(stats: &[Stat]) -> String {
    if stats.is_empty() {
        return "-".into();
    }
    let min = stats.iter().map(|s| s.min).fold(f64::INFINITY, f64::min);
    let max = stats
        .iter()
        .map(|s| s.max)
        .fold(f64::NEG_INFINITY, f64::max);
    let means: Vec<f64> = stats.iter().map(|s| s.mean).collect();
    let (mean, std) = mean_std(&means);
    if means.len() > 1 {
        format!("[{min:.3}, {max:.3}] ~ {mean:.3} ± {std:.3}")
    } else {
        format!("[{min:.3}, {max:.3}] ~ {mean:.3}")
    }
}

/// Mean and sample standard deviation (0 for one value).
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    if values.len() < 2 {
        return (mean, 0.0);
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

/// One Markdown row: the agent, its seeds, success (mean +- std) and each metric.
pub(crate) fn table_row(agent: &str, rows: &[&Row]) -> String {
    let successes: Vec<f64> = rows.iter().filter_map(|r| r.success_rate).collect();
    let success = match successes.len() {
        0 => "-".to_owned(),
        1 => format!("{:.0}%", 100.0 * successes[0]),
        _ => {
            let (m, s) = mean_std(&successes);
            format!("{:.0}% ± {:.0}", 100.0 * m, 100.0 * s)
        }
    };
    // The human row is the paper's reference, not a run: it has no seeds.
    let seeds = if agent == "human" {
        "-".to_owned()
    } else {
        rows.len().to_string()
    };
    let mut line = format!("| {agent} | {seeds} | {success} |");
    for i in 0..METRIC_NAMES.len() {
        let stats: Vec<Stat> = rows.iter().filter_map(|r| r.metrics.0[i]).collect();
        let _ = write!(line, " {} |", pooled_cell(&stats));
    }
    line + "\n"
}

/// The header of [`table_row`]'s table: agent, seeds, success and each metric.
pub(crate) fn table_header() -> String {
    let mut h = "| agent | seeds | success |".to_owned();
    let mut rule = "|---|---:|---:|".to_owned();
    for heading in METRIC_HEADINGS {
        let _ = write!(h, " {heading} |");
        rule.push_str("---|");
    }
    format!("{h}\n{rule}\n")
}

/// `table.md`: per weight, Table 1's rows (human, random, baseline, each cost at that weight).
pub fn table(spec: &SweepSpec, finished: &[Finished]) -> String {
    let mut md = format!(
        "# Sweep: {} {}, seeds {}\n\nEach metric is [min, max] ~ mean over the grid of every \
         seed, then ± the sample standard deviation of the seed means when there are several \
         seeds. Success is mean ± std over seeds (%).\n",
        spec.base.train.algo.name().to_uppercase(),
        spec.base.env.control,
        spec.seeds
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(", ")
    );
    let header = table_header();
    let human = Row::human();
    let random: Vec<&Row> = finished
        .iter()
        .filter_map(|f| f.random.as_ref())
        .take(1)
        .collect();
    let of = |pick: &dyn Fn(&Finished) -> bool| -> Vec<&Row> {
        finished
            .iter()
            .filter(|f| pick(f))
            .map(|f| &f.row)
            .collect()
    };
    let baseline = of(&|f| f.trial.cost == "none");
    let fixed_rows = |md: &mut String| {
        md.push_str(&header);
        md.push_str(&table_row("human", &[&human]));
        if !random.is_empty() {
            md.push_str(&table_row("random", &random));
        }
        if !baseline.is_empty() {
            md.push_str(&table_row("baseline", &baseline));
        }
    };
    let named: Vec<&String> = spec
        .costs
        .iter()
        .filter(|c| armprior_common::COST_NAMES.contains(&c.as_str()))
        .collect();
    for &w in &spec.weights {
        if named.is_empty() {
            break;
        }
        let _ = write!(md, "\n## w = {w}\n\n");
        fixed_rows(&mut md);
        for cost in &named {
            let rows = of(&|f| &f.trial.cost == *cost && f.trial.weight == Some(w));
            if !rows.is_empty() {
                md.push_str(&table_row(cost, &rows));
            }
        }
    }
    let mixes: Vec<&String> = spec.costs.iter().filter(|c| c.contains('=')).collect();
    if !mixes.is_empty() || named.is_empty() {
        md.push_str("\n## Mixes and the baseline\n\n");
        fixed_rows(&mut md);
        for mix in mixes {
            let rows = of(&|f| &f.trial.cost == mix);
            if !rows.is_empty() {
                md.push_str(&table_row(mix, &rows));
            }
        }
    }
    md.push_str(&timing(finished));
    md
}

/// How long the trials took, and how fast they first reached 95%.
fn timing(finished: &[Finished]) -> String {
    let walls: Vec<f64> = finished.iter().filter_map(|f| f.wall_seconds).collect();
    let solved: Vec<f64> = finished
        .iter()
        .filter_map(|f| f.solved_at.map(|(s, _)| s as f64))
        .collect();
    let trained = finished
        .iter()
        .filter(|f| f.trial.kind == TrialKind::Train)
        .count();
    let mut md = String::from("\n## Trials\n\n");
    if !walls.is_empty() {
        let (m, s) = mean_std(&walls);
        let _ = writeln!(
            md,
            "{} trials finished, wall time per trial {m:.0} ± {s:.0} s (last attempt).",
            finished.len()
        );
    }
    if trained > 0 {
        let _ = writeln!(
            md,
            "{} of {trained} training trials reached {:.0}% in an evaluation{}.",
            solved.len(),
            100.0 * SOLVED,
            if solved.is_empty() {
                String::new()
            } else {
                let (m, s) = mean_std(&solved);
                format!(", first after {m:.0} ± {s:.0} environment steps")
            }
        );
    }
    md
}

/// Per cost, the trials of each weight (for the plots).
pub fn by_cost(finished: &[Finished]) -> BTreeMap<String, Vec<&Finished>> {
    let mut map: BTreeMap<String, Vec<&Finished>> = BTreeMap::new();
    for f in finished {
        map.entry(f.trial.cost.clone()).or_default().push(f);
    }
    map
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pooled_cell_spans_every_seed_and_spreads_the_seed_means() {
        let stats = [
            Stat {
                min: 0.1,
                max: 0.5,
                mean: 0.2,
            },
            Stat {
                min: 0.05,
                max: 0.4,
                mean: 0.4,
            },
        ];
        // Means 0.2 and 0.4: mean 0.3, sample std sqrt(((0.1)^2 + (0.1)^2) / 1) = 0.1414.
        assert_eq!(pooled_cell(&stats), "[0.050, 0.500] ~ 0.300 ± 0.141");
        assert_eq!(pooled_cell(&stats[..1]), "[0.100, 0.500] ~ 0.200");
        assert_eq!(pooled_cell(&[]), "-");
    }

    #[test]
    fn mean_and_sample_std_by_hand() {
        // 1, 2, 3, 6: mean 3, squared deviations 4 + 1 + 0 + 9 = 14, / 3 -> std 2.1602.
        let (m, s) = mean_std(&[1.0, 2.0, 3.0, 6.0]);
        assert_eq!(m, 3.0);
        assert!((s - (14.0f64 / 3.0).sqrt()).abs() < 1e-12);
    }
}
