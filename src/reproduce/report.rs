//! `DIR/report.md`: what was run, where the time went, both Table 1s, the weight tables, the
//! figures and the claims table, from whatever trials are done (a partial report says what is
//! missing).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context as _;
use armprior_common::config::SacVariant;
use armprior_common::scorecard::Row;
use armprior_common::COST_NAMES;
use time::format_description::well_known::Rfc3339;
use time::OffsetDateTime;

use super::claims::{claims, Trials, Verdict};
use super::{figures, sweeps, ReproduceSpec, MODEL_BASED, MODEL_FREE, PAPER_WEIGHTS, TABLE_WEIGHT};
use crate::sweep::ledger::{Ledger, Record, State};
use crate::sweep::results::{finished, mean_std, table_header, table_row, Finished};
use crate::sweep::spec::{SweepSpec, TrialKind};

/// Writes the figures and `DIR/report.md`; returns the report's path.
pub fn write(dir: &Path, spec: &ReproduceSpec) -> anyhow::Result<PathBuf> {
    let [free_spec, based_spec] = sweeps(dir)?;
    let free_dir = dir.join(MODEL_FREE);
    let based_dir = dir.join(MODEL_BASED);
    let free_ledger = Ledger::open(&free_dir)?;
    let based_ledger = Ledger::open(&based_dir)?;
    let free = finished(&free_dir, &free_spec, &free_ledger)?;
    let based = finished(&based_dir, &based_spec, &based_ledger)?;
    let figures = figures::write(dir, &free_dir, &free_spec)?;

    let mut md = String::from(
        "# The paper's experiments, reproduced\n\n\
         *Incorporating Human Priors into Deep Reinforcement Learning for Robotic Control*: \
         the model-free agents (the costs in SAC's reward) and the model-based ones (the costs \
         in PlaNet's planner at decision time), scored on the grid of test targets with the \
         movement metrics, and the paper's claims tested over seeds. Written by `armprior \
         reproduce`; `armprior reproduce --report DIR` rewrites it.\n\n",
    );
    if spec.quick {
        md.push_str(
            "> **Quick run (`--quick`)**: tiny networks and budgets, to check the pipeline. \
             Its numbers say nothing about the paper.\n\n",
        );
    }
    settings(&mut md, spec, &free_spec, &based_spec);
    progress(
        &mut md,
        &[(MODEL_FREE, &free_ledger), (MODEL_BASED, &based_ledger)],
    );
    timing(&mut md, &free, &based, &free_ledger, &based_ledger);

    let _ = write!(
        md,
        "\n## Table 1: model-free agents, w = {TABLE_WEIGHT}\n\n{}",
        CELLS
    );
    table1(&mut md, &free);
    let _ = write!(
        md,
        "\n## Table 1, model-based: the costs at decision time, w = {TABLE_WEIGHT}\n\n\
         One model per seed, trained on the task reward alone; each row plans with its cost \
         added to the planner's objective. {CELLS}"
    );
    table1(&mut md, &based);

    md.push_str(
        "\n## The weights\n\nEach cost at the paper's three weights against the baseline, \
         cells as in Table 1.\n",
    );
    for (title, results) in [("Model-free", &free), ("Model-based", &based)] {
        let _ = write!(md, "\n### {title}\n");
        for cost in COST_NAMES {
            let _ = write!(md, "\n**{cost}**\n\n{}", table_header());
            let baseline = rows_of(results, "none", None);
            if !baseline.is_empty() {
                md.push_str(&table_row("baseline", &baseline));
            }
            for w in PAPER_WEIGHTS {
                let rows = rows_of(results, cost, Some(w));
                if !rows.is_empty() {
                    md.push_str(&table_row(&format!("{cost} w = {w}"), &rows));
                }
            }
        }
    }

    md.push_str("\n## Figures\n");
    for figure in &figures {
        let _ = write!(md, "\n### {}\n\n", figure.title);
        match &figure.drawn {
            Ok(from) => {
                let _ = writeln!(
                    md,
                    "![{}](figures/{})\n\nThe trained policies of {from}, run again on their grid.",
                    figure.title, figure.file
                );
            }
            Err(why) => {
                let _ = writeln!(md, "Not drawn: {why}.");
            }
        }
    }

    claims_section(&mut md, spec, &free, &based);
    let path = dir.join("report.md");
    std::fs::write(&path, md).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

const CELLS: &str = "Each metric is [min, max] ~ mean over every seed's grid, ± the sample \
                     standard deviation of the seed means; success is mean ± std over seeds. \
                     Lower is better on every metric.\n\n";

fn rows_of<'a>(results: &'a [Finished], cost: &str, weight: Option<f64>) -> Vec<&'a Row> {
    results
        .iter()
        .filter(|f| f.trial.cost == cost && f.trial.weight == weight)
        .map(|f| &f.row)
        .collect()
}

/// Human, random, the baseline and each cost at the table's weight.
fn table1(md: &mut String, results: &[Finished]) {
    md.push_str(&table_header());
    md.push_str(&table_row("human", &[&Row::human()]));
    let random: Vec<&Row> = results
        .iter()
        .filter_map(|f| f.random.as_ref())
        .take(1)
        .collect();
    if !random.is_empty() {
        md.push_str(&table_row("random", &random));
    }
    let baseline = rows_of(results, "none", None);
    if !baseline.is_empty() {
        md.push_str(&table_row("baseline", &baseline));
    }
    for cost in COST_NAMES {
        let rows = rows_of(results, cost, Some(TABLE_WEIGHT));
        if !rows.is_empty() {
            md.push_str(&table_row(cost, &rows));
        }
    }
}

fn settings(md: &mut String, spec: &ReproduceSpec, free: &SweepSpec, based: &SweepSpec) {
    let seeds: Vec<String> = spec.seeds.iter().map(u64::to_string).collect();
    let variant = match free.base.sac.variant {
        SacVariant::Crossq => {
            "CrossQ (`sac.variant = \"crossq\"`, the README's default: it learns the task in \
             fewer steps; `--sac-variant sac` reproduces with the paper's SAC)"
        }
        SacVariant::Sac => {
            "the paper's SAC (`--sac-variant sac`: twin critics with target networks)"
        }
    };
    let f = free.base.sac.cost_warmup;
    let warmup = if f == 0.0 {
        "with fixed cost weights from the first update, as the paper trained \
         (`--cost-warmup 0`)"
            .to_owned()
    } else {
        format!(
            "each cost ramped in over the first {:.0}% of the updates (`sac.cost_warmup`; \
             `--cost-warmup 0` trains with fixed weights, as the paper did)",
            100.0 * f
        )
    };
    let grid = |s: &SweepSpec| format!("{}x{}", s.base.eval.rings, s.base.eval.sectors);
    let p = &based.base.planet;
    let _ = write!(
        md,
        "## What ran\n\n\
         - Seeds {} (each experiment once per seed), torque control, the weights {:?}.\n\
         - Model-free: {variant}, {} environment steps per agent, {warmup}, scored on the {} \
         grid.\n\
         - Model-based: PlaNet, one model per seed trained for {} environment steps on the task \
         reward; it plans with {}, in training and on the {} grid. The paper planned with \
         CEM, 10 iterations of 1000 (`--planner paper`; `armprior planbench` times both).\n\
         - Claims: percentile bootstrap over seeds, {} resamples, {:.0}% intervals.\n\
         - The sweeps: `{MODEL_FREE}/` and `{MODEL_BASED}/` (`armprior sweep --status` on \
         either; each has its own `table.md`, `results.csv` and plots).\n",
        seeds.join(", "),
        PAPER_WEIGHTS,
        free.base.train.steps,
        grid(free),
        based.base.train.steps,
        p.planner_label(),
        grid(based),
        spec.bootstrap.resamples,
        100.0 * spec.bootstrap.confidence,
    );
}

/// How many trials are done, and which are not.
fn progress(md: &mut String, ledgers: &[(&str, &Ledger)]) {
    let mut missing = Vec::new();
    let (mut done, mut all) = (0, 0);
    for (part, ledger) in ledgers {
        done += ledger.count(State::Done);
        all += ledger.records.len();
        for r in &ledger.records {
            if r.state != State::Done {
                let why = if r.reason.is_empty() {
                    String::new()
                } else {
                    format!(": {}", r.reason)
                };
                missing.push(format!("`{part}/{}` ({}{why})", r.id, r.state.name()));
            }
        }
    }
    if missing.is_empty() {
        let _ = writeln!(md, "- All {all} trials are done.");
    } else {
        let _ = writeln!(
            md,
            "- **Incomplete**: {done} of {all} trials are done; the tables and claims leave out \
             {}. `armprior reproduce --resume DIR` runs them.",
            missing.join(", ")
        );
    }
}

fn parse(t: &str) -> Option<OffsetDateTime> {
    OffsetDateTime::parse(t, &Rfc3339).ok()
}

/// Minutes from the first start to the last end of `records`.
fn span<'a>(records: impl Iterator<Item = &'a Record> + Clone) -> Option<f64> {
    let starts = records.clone().filter_map(|r| parse(&r.started));
    let ends = records.filter_map(|r| parse(&r.ended));
    let (first, last) = (starts.min()?, ends.max()?);
    Some((last - first).as_seconds_f64() / 60.0)
}

fn timing(
    md: &mut String,
    free: &[Finished],
    based: &[Finished],
    free_ledger: &Ledger,
    based_ledger: &Ledger,
) {
    md.push_str(
        "\n## Where the time went\n\nTrial time is each trial's last attempt, start to end; \
         the span runs from the part's first start to its last end, trials overlapping \
         (`--parallel`).\n\n| part | trials done | trial time, sum (min) | per trial (s) | span (min) |\n|---|---:|---:|---:|---:|\n",
    );
    let model = |f: &&Finished| f.trial.kind == TrialKind::Train;
    let parts: [(&str, Vec<&Finished>, &Ledger); 3] = [
        (
            "SAC agents (model-free)",
            free.iter().collect(),
            free_ledger,
        ),
        (
            "PlaNet models",
            based.iter().filter(model).collect(),
            based_ledger,
        ),
        (
            "decision-time evaluations",
            based.iter().filter(|f| !model(f)).collect(),
            based_ledger,
        ),
    ];
    let mut total = 0.0;
    for (name, trials, ledger) in &parts {
        let walls: Vec<f64> = trials.iter().filter_map(|f| f.wall_seconds).collect();
        let sum: f64 = walls.iter().sum();
        total += sum;
        let per = if walls.is_empty() {
            "-".to_owned()
        } else {
            let (m, s) = mean_std(&walls);
            format!("{m:.0} ± {s:.0}")
        };
        let ids: Vec<&str> = trials.iter().map(|f| f.trial.id.as_str()).collect();
        let span = span(
            ledger
                .records
                .iter()
                .filter(|r| ids.contains(&r.id.as_str())),
        )
        .map_or("-".to_owned(), |m| format!("{m:.1}"));
        let _ = writeln!(
            md,
            "| {name} | {} | {:.1} | {per} | {span} |",
            trials.len(),
            sum / 60.0
        );
    }
    let whole = span(free_ledger.records.iter().chain(&based_ledger.records))
        .map_or("-".to_owned(), |m| format!("{m:.1}"));
    let _ = writeln!(
        md,
        "| all | {} | {:.1} | | {whole} |",
        free.len() + based.len(),
        total / 60.0
    );
}

fn claims_section(md: &mut String, spec: &ReproduceSpec, free: &[Finished], based: &[Finished]) {
    let (free, based) = (Trials::new(free), Trials::new(based));
    let lines = claims(&spec.bootstrap, &free, &based);
    let count = |v: fn(&Verdict) -> bool| lines.iter().filter(|l| v(&l.verdict)).count();
    let holds = count(|v| *v == Verdict::Holds);
    let fails = count(|v| *v == Verdict::Fails);
    let _ = write!(
        md,
        "\n## The paper's claims\n\n\
         Each claim in each of its cases, and whether it holds here: **yes** only when the \
         whole {:.0}% bootstrap interval (over seeds, {} resamples) lies on the claimed side. \
         The numbers: the agent's seed-mean against the baseline's (or the other agent's), \
         then the difference (agent - baseline) with its interval and the seeds it rests on. \
         With few seeds an interval is coarse (three seeds resample into ten multisets).\n\n\
         {holds} cases hold, {fails} do not, {} were not tested.\n\n\
         | claim | case | holds here | numbers |\n|---|---|---|---|\n",
        100.0 * spec.bootstrap.confidence,
        spec.bootstrap.resamples,
        lines.len() - holds - fails
    );
    for line in &lines {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} |",
            line.claim,
            line.case,
            line.verdict.text(),
            line.numbers
        );
    }
}
