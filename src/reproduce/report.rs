//! `DIR/report.md`: what ran (read from every trial's own recorded config, never from this
//! build's defaults), the settings side by side, where the time went, the Table 1s, the weight
//! tables, the figures and the claims, each claim's verdict in each setting, and the
//! experiments of "Why a claim fails here" ([`super::why`]), from whatever trials are done (a partial report says what is missing). It reads only the files
//! [`super::export`] keeps, so a committed copy rewrites the same report.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context as _};
use armprior_common::config::{saved, SacVariant};
use armprior_common::scorecard::Row;
use armprior_common::{Config, COST_NAMES};
use time::format_description::well_known::Rfc3339;
use time::OffsetDateTime;

use super::claims::{claims, decision_time_claims, Evidence, Line, Trials, Verdict};
use super::{figures, sweep_of, Half, Part, ReproduceSpec, Setting, TABLE_WEIGHT};
use crate::sweep::ledger::{Ledger, Record, State};
use crate::sweep::results::{finished, mean_std, table_header, table_row, Finished};
use crate::sweep::spec::{SweepSpec, TrialKind};

/// One sweep of the reproduction, read.
struct Data {
    part: Part,
    sweep: SweepSpec,
    ledger: Ledger,
    finished: Vec<Finished>,
    /// The config its trials ran, as they recorded it.
    ran: Recorded,
}

/// Writes the figures and `DIR/report.md`; returns the report's path.
pub fn write(dir: &Path, spec: &ReproduceSpec) -> anyhow::Result<PathBuf> {
    let data = read_parts(dir, spec)?;
    let mut md = heading(spec);
    what_ran(&mut md, spec, &data);
    if spec.settings.contains(&Setting::Paper) {
        let get = |setting, half| part_of(&data, setting, half);
        side_by_side(
            &mut md,
            dir,
            [
                (
                    "model-free",
                    get(Setting::Paper, Half::ModelFree),
                    get(Setting::Armprior, Half::ModelFree),
                ),
                (
                    "model-based",
                    get(Setting::Paper, Half::ModelBased),
                    get(Setting::Armprior, Half::ModelBased),
                ),
            ],
        )?;
    }
    progress(&mut md, &data);
    timing(&mut md, &data);
    if let Some(estimate) = super::estimate::Estimate::read(dir)? {
        md.push_str(&estimate.markdown());
    }
    for &setting in &spec.settings {
        table1_section(&mut md, &data, setting);
    }
    for &setting in &spec.settings {
        weights_section(&mut md, &data, setting);
    }
    for &setting in &spec.settings {
        figures_section(&mut md, dir, &data, setting)?;
    }
    claims_section(&mut md, spec, &data);
    let parts = data
        .iter()
        .map(|d| {
            (
                (d.part.setting, d.part.half.dir_name()),
                d.finished.as_slice(),
            )
        })
        .collect();
    let evidence = super::why::Evidence::read(dir, &spec.bootstrap, parts)?;
    super::why::section(&mut md, &evidence);
    let path = dir.join("report.md");
    std::fs::write(&path, md).with_context(|| format!("writing {}", path.display()))?;
    Ok(path)
}

/// Every part's sweep, ledger, finished trials and recorded config.
fn read_parts(dir: &Path, spec: &ReproduceSpec) -> anyhow::Result<Vec<Data>> {
    let mut data = Vec::new();
    for part in spec.parts(dir) {
        let sub = part.dir(dir);
        let sweep = sweep_of(dir, part)?;
        let ledger = Ledger::open(&sub)?;
        without_files(&sub, part, &ledger)?;
        let finished = finished(&sub, &sweep, &ledger)?;
        let ran = recorded(&sub, part, &sweep, &ledger)?;
        data.push(Data {
            part,
            sweep,
            ledger,
            finished,
            ran,
        });
    }
    Ok(data)
}

fn part_of(data: &[Data], setting: Setting, half: Half) -> Option<&Data> {
    data.iter()
        .find(|d| d.part.setting == setting && d.part.half == half)
}

/// The title, what the report is, and the warning of a quick run.
fn heading(spec: &ReproduceSpec) -> String {
    let mut md = String::from(
        "# The paper's experiments, reproduced\n\n\
         *Incorporating Human Priors into Deep Reinforcement Learning for Robotic Control*: \
         the model-free agents (the costs in SAC's reward) and the model-based ones (the costs \
         in PlaNet's planner at decision time), scored on the grid of test targets with the \
         movement metrics, and the paper's claims tested over seeds. Written by `armprior \
         reproduce`; `armprior reproduce --report DIR` rewrites it from the trials' own \
         files.\n\n",
    );
    if spec.quick {
        md.push_str(
            "> **Quick run (`--quick`)**: tiny networks and budgets, to check the pipeline. \
             Its numbers say nothing about the paper.\n\n",
        );
    }
    md
}

/// A setting's Table 1s: the model-free agents, the costs at decision time, and the paper's
/// planner.
fn table1_section(md: &mut String, data: &[Data], setting: Setting) {
    let _ = write!(md, "\n## Table 1, {}\n\n{CELLS}", setting.title());
    if let Some(d) = part_of(data, setting, Half::ModelFree) {
        let _ = write!(md, "### Model-free agents, w = {TABLE_WEIGHT}\n\n");
        table1(md, &d.finished);
    }
    if let Some(d) = part_of(data, setting, Half::ModelBased) {
        let _ = write!(
            md,
            "\n### Model-based: the costs at decision time, w = {TABLE_WEIGHT}\n\n\
             One model per seed, trained on the task reward alone; each row plans with its \
             cost added to the planner's objective.\n\n"
        );
        table1(md, &d.finished);
    }
    if let Some(d) = part_of(data, setting, Half::PaperPlanner) {
        let _ = write!(
            md,
            "\n### The paper's planner at decision time, w = {TABLE_WEIGHT}\n\n\
             {} of the model-based sweep planning with {} on the {} grid.\n\n",
            capitalised(&models_of(&d.sweep)),
            d.ran.config.planet.planner_label(),
            grid(&d.ran.config)
        );
        table1(md, &d.finished);
    }
}

/// A setting's weight tables: each cost at each weight against the baseline, per half.
fn weights_section(md: &mut String, data: &[Data], setting: Setting) {
    let _ = write!(
        md,
        "\n## The weights, {}\n\nEach cost at each weight against the baseline, cells as \
         in Table 1.\n",
        setting.title()
    );
    for (title, half) in [
        ("Model-free", Half::ModelFree),
        ("Model-based", Half::ModelBased),
    ] {
        let Some(d) = part_of(data, setting, half) else {
            continue;
        };
        let _ = write!(md, "\n### {title}\n");
        for cost in COST_NAMES {
            let _ = write!(md, "\n**{cost}**\n\n{}", table_header());
            let baseline = rows_of(&d.finished, "none", None);
            if !baseline.is_empty() {
                md.push_str(&table_row("baseline", &baseline));
            }
            for &w in &d.sweep.weights {
                let rows = rows_of(&d.finished, cost, Some(w));
                if !rows.is_empty() {
                    md.push_str(&table_row(&format!("{cost} w = {w}"), &rows));
                }
            }
        }
    }
}

/// A setting's figures, redrawn from its model-free policies where they are there.
fn figures_section(
    md: &mut String,
    dir: &Path,
    data: &[Data],
    setting: Setting,
) -> anyhow::Result<()> {
    let Some(d) = part_of(data, setting, Half::ModelFree) else {
        return Ok(());
    };
    let _ = write!(md, "\n## Figures, {}\n", setting.title());
    let folder = dir.join(setting.name());
    for figure in figures::write(&folder, &d.part.dir(dir), &d.sweep)? {
        let _ = write!(md, "\n### {}\n\n", figure.title);
        match &figure.drawn {
            Ok(from) => {
                let _ = writeln!(
                    md,
                    "![{}]({}/figures/{})\n\nThe trained policies of {from}, run again on \
                     their grid.",
                    figure.title,
                    setting.name(),
                    figure.file
                );
            }
            Err(why) => {
                let _ = writeln!(md, "Not drawn: {}.", inside(&why.to_string(), dir));
            }
        }
    }
    Ok(())
}

const CELLS: &str = "Each metric is [min, max] ~ mean over every seed's grid, ± the sample \
                     standard deviation of the seed means; success is mean ± std over seeds. \
                     Lower is better on every metric.\n\n";

/// Refuses a part whose done trials have no files: a folder copied without them (before
/// `--export`) cannot be reported on, and a report that silently left them out would
/// mislead.
fn without_files(sub: &Path, part: Part, ledger: &Ledger) -> anyhow::Result<()> {
    let missing: Vec<&str> = ledger
        .records
        .iter()
        .filter(|r| r.state == State::Done)
        .filter(|r| {
            !sub.join("runs")
                .join(&r.id)
                .join("scorecard.json")
                .is_file()
        })
        .map(|r| r.id.as_str())
        .collect();
    if let Some(first) = missing.first() {
        bail!(
            "{}: {} trials are done in trials.csv but their run folders hold no scorecard.json \
             (the first: runs/{first}): this copy was made without its trials' files. \
             `armprior reproduce --export` copies what the report needs",
            part.label(),
            missing.len()
        );
    }
    Ok(())
}

/// The config a part's trials ran, as they recorded it: the first finished trial's
/// `config.toml` (read with the meaning it was saved with), costs and seed aside; the trials
/// whose own config differs from it in anything else; or, before any trial finished, the
/// sweep's spec.
struct Recorded {
    config: Config,
    /// Where it was read from.
    source: &'static str,
    /// Trials whose recorded config differs from the first's.
    differing: Vec<String>,
}

fn recorded(
    sub: &Path,
    part: Part,
    sweep: &SweepSpec,
    ledger: &Ledger,
) -> anyhow::Result<Recorded> {
    let normal = |mut c: Config| {
        c.costs = Default::default();
        c.train.seed = 0;
        c
    };
    let mut first: Option<Config> = None;
    let mut differing = Vec::new();
    for trial in sweep.trials()? {
        // The paper's planner's models are the model-based sweep's own, copied in.
        if part.half == Half::PaperPlanner && trial.kind == TrialKind::Train {
            continue;
        }
        if ledger.get(&trial.id).map(|r| r.state) != Some(State::Done) {
            continue;
        }
        let path = sub.join("runs").join(&trial.id).join("config.toml");
        let config = normal(Config::read_saved(&path)?);
        match &first {
            None => first = Some(config),
            Some(f) if *f != config => differing.push(trial.id.clone()),
            Some(_) => {}
        }
    }
    Ok(match first {
        Some(config) => Recorded {
            config,
            source: "each finished trial's own config.toml",
            differing,
        },
        None => Recorded {
            config: normal(sweep.base.clone()),
            source: "the sweep's sweep.toml (no trial has finished)",
            differing,
        },
    })
}

fn rows_of<'a>(results: &'a [Finished], cost: &str, weight: Option<f64>) -> Vec<&'a Row> {
    results
        .iter()
        .filter(|f| f.trial.cost == cost && f.trial.weight == weight)
        .map(|f| &f.row)
        .collect()
}

/// "seed 0's model", "the models of seeds 0, 1".
fn models_of(sweep: &SweepSpec) -> String {
    let seeds: Vec<String> = sweep.seeds.iter().map(u64::to_string).collect();
    match seeds.as_slice() {
        [one] => format!("seed {one}'s model"),
        _ => format!("the models of seeds {}", seeds.join(", ")),
    }
}

fn grid(config: &Config) -> String {
    if config.eval.targets.is_empty() {
        format!("{}x{}", config.eval.rings, config.eval.sectors)
    } else {
        format!("{}-target", config.eval.targets.len())
    }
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

/// The section that says what ran: the seeds and the statistics, then a sentence per part
/// from the trials' recorded configs.
fn what_ran(md: &mut String, spec: &ReproduceSpec, data: &[Data]) {
    let _ = write!(
        md,
        "## What ran\n\n\
         Read from the trials' own recorded configs. {}, torque control. Claims: \
         percentile bootstrap over seeds, {} resamples, {:.0}% intervals. Made on {}.\n",
        seeds_sentence(spec),
        spec.bootstrap.resamples,
        100.0 * spec.bootstrap.confidence,
        spec.machine
    );
    if !spec.overrides.is_empty() {
        let _ = writeln!(
            md,
            "\n**Overridden in every setting** by the command line: `{}`.",
            spec.overrides.join("`, `")
        );
    }
    for &setting in &spec.settings {
        let _ = write!(md, "\n### {}\n\n", capitalised(setting.title()));
        for d in data.iter().filter(|d| d.part.setting == setting) {
            let _ = writeln!(md, "- {}", part_sentence(d));
            let _ = writeln!(md, "  (From {}.)", d.ran.source);
            if !d.ran.differing.is_empty() {
                let _ = writeln!(
                    md,
                    "  **These trials recorded another config than the first**: {}.",
                    d.ran.differing.join(", ")
                );
            }
        }
    }
    md.push_str(
        "\nEach sweep is an ordinary sweep folder (`armprior sweep --status DIR/PART` on any \
         of them; each has its own `table.md` and `results.csv`).\n",
    );
}

/// Which seeds ran which experiments.
fn seeds_sentence(spec: &ReproduceSpec) -> String {
    let list = |seeds: &[u64]| {
        let seeds: Vec<String> = seeds.iter().map(u64::to_string).collect();
        seeds.join(", ")
    };
    match &spec.weight_seeds {
        None => format!(
            "Seeds {} (each experiment once per seed)",
            list(&spec.seeds)
        ),
        Some(fewer) => format!(
            "Seeds {} for the baseline and the costs at w = {TABLE_WEIGHT} (Table 1), seeds {} \
             for the other weights (each experiment once per seed)",
            list(&spec.seeds),
            list(fewer)
        ),
    }
}

/// What one part ran, from its first trial's recorded config.
fn part_sentence(d: &Data) -> String {
    let c = &d.ran.config;
    match d.part.half {
        Half::ModelFree => format!(
            "Model-free (`{}/`): {}, {} hidden units, {} environment steps per agent, {}, \
             discount {}, {}, continuity's joint scale {} rad/s, the weights {:?}, scored on \
             the {} grid.",
            d.part.label(),
            variant(c.sac.variant),
            c.sac.hidden,
            c.train.steps,
            warmup(c.sac.cost_warmup),
            c.sac.gamma,
            if c.sac.bootstrap_truncated {
                "bootstrapping at the time limit"
            } else {
                "no bootstrapping at the time limit"
            },
            c.env.joint_velocity_tolerance,
            d.sweep.weights,
            grid(c)
        ),
        Half::ModelBased => format!(
            "Model-based (`{}/`): PlaNet, one model per seed trained for {} environment steps on \
             the task reward ({} training steps per environment step, chunks of {}, reward \
             scale {}); it plans with {}, in training and on the {} grid, the weights {:?}.",
            d.part.label(),
            c.train.steps,
            c.planet.train.update_to_data_ratio,
            c.planet.train.chunk_length,
            c.planet.model.reward_scale,
            c.planet.planner_label(),
            grid(c),
            d.sweep.weights
        ),
        Half::PaperPlanner => format!(
            "The paper's planner (`{}/`): the paper planned with CEM, 10 iterations of 1000 \
             candidates (top 100) at every step, too slow here to train every model with or to \
             score every grid (`armprior planbench` times it), so the runs above plan with a \
             cheaper planner and this one scores {} with {} on the {} grid, the baseline and \
             each cost at w = {TABLE_WEIGHT}.",
            d.part.label(),
            models_of(&d.sweep),
            c.planet.planner_label(),
            grid(c)
        ),
    }
}

fn capitalised(s: &str) -> String {
    let mut c = s.chars();
    c.next()
        .map(|f| f.to_uppercase().chain(c).collect())
        .unwrap_or_default()
}

fn variant(v: SacVariant) -> &'static str {
    match v {
        SacVariant::Crossq => "CrossQ (`sac.variant = \"crossq\"`)",
        SacVariant::Sac => {
            "the paper's SAC (`sac.variant = \"sac\"`: twin critics with target networks)"
        }
    }
}

fn warmup(f: f64) -> String {
    if f == 0.0 {
        "fixed cost weights from the first update".to_owned()
    } else {
        format!(
            "each cost ramped in over the first {:.0}% of the updates (`sac.cost_warmup`)",
            100.0 * f
        )
    }
}

/// Fields that set how fast a trial computes, not what it computes.
const COMPUTE: [&str; 7] = [
    "train.torch_threads",
    "train.device",
    "train.memory_limit_mb",
    "eval.workers",
    "planet.train.threads",
    "train.seed",
    "bus.",
];

/// The sections each half's algorithm reads.
fn read_by(half: &str) -> [&'static str; 5] {
    match half {
        "model-free" => ["env.", "sac.", "train.", "eval.", "metrics."],
        _ => ["env.", "planet.", "train.", "eval.", "metrics."],
    }
}

fn leaves(config: &Config) -> BTreeMap<String, String> {
    fn walk(prefix: &str, value: &toml::Value, out: &mut BTreeMap<String, String>) {
        match value {
            toml::Value::Table(t) => {
                for (k, v) in t {
                    let path = if prefix.is_empty() {
                        k.clone()
                    } else {
                        format!("{prefix}.{k}")
                    };
                    walk(&path, v, out);
                }
            }
            toml::Value::String(s) => {
                out.insert(prefix.to_owned(), s.clone());
            }
            other => {
                out.insert(prefix.to_owned(), other.to_string());
            }
        }
    }
    let mut out = BTreeMap::new();
    if let Ok(value) = toml::Value::try_from(config) {
        walk("", &value, &mut out);
    }
    out
}

/// Each line's source in the paper's `setting.toml`: the comment lines right above it.
fn sources(text: &str) -> BTreeMap<String, String> {
    let (mut section, mut pending) = (String::new(), Vec::new());
    let mut out = BTreeMap::new();
    for line in text.lines().map(str::trim) {
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            section = name.to_owned();
            pending.clear();
        } else if let Some(comment) = line.strip_prefix('#') {
            pending.push(comment.trim().to_owned());
        } else if line.is_empty() {
            pending.clear();
        } else if let Some((key, _)) = line.split_once('=') {
            // A setting.toml written before PlaNet's fields had sections names them flat.
            let field = format!("{section}.{}", key.trim());
            out.insert(saved::renamed(&field).to_owned(), pending.join(" "));
            pending.clear();
        }
    }
    out
}

/// "Where the settings differ": per half, every field the algorithm reads whose recorded
/// value differs between the settings, with its source in the paper's `setting.toml`. With the
/// paper's setting alone, the fields its overlay sets.
fn side_by_side(
    md: &mut String,
    dir: &Path,
    halves: [(&str, Option<&Data>, Option<&Data>); 2],
) -> anyhow::Result<()> {
    let path = dir.join(Setting::Paper.name()).join("setting.toml");
    let text = std::fs::read_to_string(&path).unwrap_or_default();
    let sources = sources(&text);
    md.push_str(
        "\n## Where the settings differ\n\n\
         Every field the algorithm reads whose recorded value differs between the paper's \
         setting and armprior's, with its source (the comment above its line in \
         `paper/setting.toml`, the overlay the paper's setting was made with; a field without \
         one differs by the command line or `--quick`). Fields that set only the speed \
         (threads, device) are left out.\n",
    );
    for (half, paper, ours) in halves {
        let Some(paper) = paper else {
            continue;
        };
        let a = leaves(&paper.ran.config);
        let b = ours.map(|d| leaves(&d.ran.config));
        let _ = write!(md, "\n### {}\n\n", capitalised(half));
        let mut rows = String::new();
        for (field, value) in &a {
            if !read_by(half).iter().any(|p| field.starts_with(p))
                || COMPUTE.iter().any(|p| field.starts_with(p))
            {
                continue;
            }
            let theirs = b.as_ref().and_then(|b| b.get(field));
            let differs = match theirs {
                Some(t) => t != value,
                // The paper's setting alone: the fields its overlay sets.
                None => b.is_none() && sources.contains_key(field),
            };
            if differs {
                let _ = writeln!(
                    rows,
                    "| `{field}` | {value} | {} | {} |",
                    theirs.map_or("-", String::as_str),
                    // A `|` in a cell would end it.
                    sources
                        .get(field)
                        .map_or(String::new(), |s| s.replace('|', "\\|"))
                );
            }
        }
        if rows.is_empty() {
            md.push_str("None.\n");
        } else {
            md.push_str("| field | the paper's | armprior's | source |\n|---|---|---|---|\n");
            md.push_str(&rows);
        }
    }
    departures(md, &text);
    Ok(())
}

/// `text` with the reproduction's folder left out of the paths it names, so that a report
/// rebuilt on a copy of the folder reads the same. Only where a path starts: with `--report r`
/// the `r/` inside `paper/model-free` is not the folder.
fn inside(text: &str, dir: &Path) -> String {
    let prefix = format!("{}/", dir.display());
    let in_path = |c: char| c.is_alphanumeric() || "_-./".contains(c);
    let mut out = String::with_capacity(text.len());
    let mut rest = text;
    while let Some(i) = rest.find(&prefix) {
        out.push_str(&rest[..i]);
        if out.chars().next_back().is_some_and(in_path) {
            out.push_str(&prefix);
        }
        rest = &rest[i + prefix.len()..];
    }
    out.push_str(rest);
    out
}

/// How a line of the paper's `setting.toml` that is not the sources' own choice begins its
/// comment: the paper's setting departs from them only where it must, and says why.
const DEPARTS: &str = "Departs from";

/// "Where the paper's setting departs from its sources": its lines whose source begins with
/// [`DEPARTS`], which the table above misses where armprior's default is the same. Nothing
/// where there are none.
fn departures(md: &mut String, text: &str) {
    let mut table: toml::Table = toml::from_str(text).unwrap_or_default();
    // Today's names, as `sources` gives them; a file it cannot move is shown without values.
    if saved::move_fields(&mut table, 0).is_err() {
        table.clear();
    }
    let lines: Vec<String> = sources(text)
        .into_iter()
        .filter(|(_, source)| source.starts_with(DEPARTS))
        .map(|(field, source)| {
            let value = saved::get(&table, &field).map_or_else(String::new, |v| format!(" = {v}"));
            format!("- `{field}{value}`: {source}\n")
        })
        .collect();
    if !lines.is_empty() {
        md.push_str(
            "\n### Where the paper's setting departs from its sources\n\n\
             Where what the paper, SPEC.md or the original papers specify was measured not to \
             learn the task here, or not to keep it learned to the end of the budget, the \
             paper's setting departs from it, in these fields alone:\n\n",
        );
        md.push_str(&lines.concat());
    }
}

/// How many trials are done, and which are not.
fn progress(md: &mut String, data: &[Data]) {
    let mut missing = Vec::new();
    let (mut done, mut all) = (0, 0);
    for d in data {
        done += d.ledger.count(State::Done);
        all += d.ledger.records.len();
        for r in &d.ledger.records {
            if r.state != State::Done {
                let why = if r.reason.is_empty() {
                    String::new()
                } else {
                    format!(": {}", r.reason)
                };
                missing.push(format!(
                    "`{}/{}` ({}{why})",
                    d.part.label(),
                    r.id,
                    r.state.name()
                ));
            }
        }
    }
    md.push('\n');
    if missing.is_empty() {
        let _ = writeln!(md, "All {all} trials are done.");
    } else {
        let _ = writeln!(
            md,
            "**Incomplete**: {done} of {all} trials are done; the tables and claims leave out \
             {}. `armprior reproduce --resume DIR` runs them.",
            missing.join(", ")
        );
    }
}

fn parse(t: &str) -> Option<OffsetDateTime> {
    OffsetDateTime::parse(t, &Rfc3339).ok()
}

/// The sum of `walls`: 0 for none, where an empty f64 sum is -0.0 (printed "-0.0" for a part
/// not run yet).
pub(super) fn seconds_sum(walls: &[f64]) -> f64 {
    walls.iter().sum::<f64>() + 0.0
}

/// Minutes during which any of `records` was running: the union of their start-to-end
/// intervals, so trials side by side count once and the pauses between sittings not at all
/// (a first-start-to-last-end span of a reproduction run over days counts the days).
pub(super) fn wall<'a>(records: impl Iterator<Item = &'a Record>) -> Option<f64> {
    let mut runs: Vec<(OffsetDateTime, OffsetDateTime)> = records
        .filter_map(|r| Some((parse(&r.started)?, parse(&r.ended)?)))
        .collect();
    runs.sort();
    let mut runs = runs.into_iter();
    let (mut from, mut to) = runs.next()?;
    let mut seconds = 0.0;
    for (start, end) in runs {
        if start > to {
            seconds += (to - from).as_seconds_f64();
            from = start;
        }
        to = to.max(end);
    }
    Some((seconds + (to - from).as_seconds_f64()) / 60.0)
}

fn timing(md: &mut String, data: &[Data]) {
    md.push_str(
        "\n## Where the time went\n\nTrial time is each trial's last attempt, start to end; \
         the wall time is the time any of them was running, so trials side by side \
         (`--parallel`) count once and the pauses between sittings not at all. The paper's \
         planner plans with copies of the model-based sweep's models, so it trains none.\n\n\
         | part | trials done | trial time, sum (min) | per trial (s) | wall (min) |\n\
         |---|---|---:|---:|---:|\n",
    );
    let mut total = 0.0;
    let mut count = 0;
    for d in data {
        let model = |f: &&Finished| f.trial.kind == TrialKind::Train;
        let kinds: Vec<(&str, Vec<&Finished>)> = match d.part.half {
            Half::ModelFree => vec![("SAC agents", d.finished.iter().collect())],
            Half::ModelBased => vec![
                ("PlaNet models", d.finished.iter().filter(model).collect()),
                (
                    "decision-time evaluations",
                    d.finished.iter().filter(|f| !model(f)).collect(),
                ),
            ],
            Half::PaperPlanner => vec![(
                "decision-time evaluations",
                d.finished.iter().filter(|f| !model(f)).collect(),
            )],
        };
        for (name, trials) in kinds {
            let walls: Vec<f64> = trials.iter().filter_map(|f| f.wall_seconds).collect();
            let sum = seconds_sum(&walls);
            total += sum;
            count += trials.len();
            let per = if walls.is_empty() {
                "-".to_owned()
            } else {
                let (m, s) = mean_std(&walls);
                format!("{m:.0} ± {s:.0}")
            };
            let ids: Vec<&str> = trials.iter().map(|f| f.trial.id.as_str()).collect();
            let wall = wall(
                d.ledger
                    .records
                    .iter()
                    .filter(|r| ids.contains(&r.id.as_str())),
            )
            .map_or("-".to_owned(), |m| format!("{m:.1}"));
            let _ = writeln!(
                md,
                "| `{}`: {name} | {} | {:.1} | {per} | {wall} |",
                d.part.label(),
                trials.len(),
                sum / 60.0
            );
        }
    }
    let whole = wall(data.iter().flat_map(|d| d.ledger.records.iter()))
        .map_or("-".to_owned(), |m| format!("{m:.1}"));
    let _ = writeln!(md, "| all | {count} | {:.1} | | {whole} |", total / 60.0);
}

/// Each setting's claims, in the report's order.
fn setting_claims(spec: &ReproduceSpec, data: &[Data], setting: Setting) -> Vec<Line> {
    let get = |half: Half| {
        data.iter()
            .find(|d| d.part.setting == setting && d.part.half == half)
    };
    let empty: Vec<Finished> = Vec::new();
    let free = get(Half::ModelFree);
    let based = get(Half::ModelBased);
    let mut weights = free.map(|d| d.sweep.weights.clone()).unwrap_or_default();
    weights.sort_by(f64::total_cmp);
    let evidence = Evidence {
        free: Trials::new(free.map_or(&empty, |d| &d.finished)),
        based: Trials::new(based.map_or(&empty, |d| &d.finished)),
        weights,
    };
    let mut lines = claims(&spec.bootstrap, &evidence);
    if let Some(d) = get(Half::PaperPlanner) {
        lines.extend(decision_time_claims(
            &spec.bootstrap,
            "the paper's planner",
            &Trials::new(&d.finished),
        ));
    }
    lines
}

fn counts(lines: &[Line]) -> String {
    let count = |v: fn(&Verdict) -> bool| lines.iter().filter(|l| v(&l.verdict)).count();
    let holds = count(|v| *v == Verdict::Holds);
    let fails = count(|v| *v == Verdict::Fails);
    format!(
        "{holds} cases hold, {fails} do not, {} were not tested",
        lines.len() - holds - fails
    )
}

fn claims_section(md: &mut String, spec: &ReproduceSpec, data: &[Data]) {
    let _ = write!(
        md,
        "\n## The paper's claims\n\n\
         Each claim in each of its cases, and whether it holds here: **yes** only when the \
         whole {:.0}% bootstrap interval (over seeds, {} resamples) lies on the claimed side. \
         The numbers: the agent's seed-mean against the baseline's (or the other agent's), \
         then the difference (agent - baseline) with its interval and the seeds it rests on. \
         With few seeds an interval is coarse (three seeds resample into ten multisets).\n\n",
        100.0 * spec.bootstrap.confidence,
        spec.bootstrap.resamples,
    );
    let by_setting: Vec<(Setting, Vec<Line>)> = spec
        .settings
        .iter()
        .map(|&s| (s, setting_claims(spec, data, s)))
        .collect();
    for (setting, lines) in &by_setting {
        let _ = writeln!(md, "- {}: {}.", capitalised(setting.title()), counts(lines));
    }
    if let [(_, paper), (_, ours)] = by_setting.as_slice() {
        // One row per (claim, case), in the order they first appear.
        let mut keys: Vec<(&str, &str)> = Vec::new();
        for l in paper.iter().chain(ours) {
            if !keys.contains(&(l.claim, l.case.as_str())) {
                keys.push((l.claim, l.case.as_str()));
            }
        }
        let verdict = |lines: &[Line], key: (&str, &str)| {
            lines
                .iter()
                .find(|l| (l.claim, l.case.as_str()) == key)
                .map_or("-".to_owned(), |l| l.verdict.text())
        };
        let differ = keys
            .iter()
            .filter(|k| verdict(paper, **k) != verdict(ours, **k))
            .count();
        let _ = write!(
            md,
            "\n{differ} of {} verdicts differ between the settings: those depend on \
             armprior's changes.\n\n\
             | claim | case | the paper's setting | armprior's setting |\n|---|---|---|---|\n",
            keys.len()
        );
        for key in &keys {
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} |",
                key.0,
                key.1,
                verdict(paper, *key),
                verdict(ours, *key)
            );
        }
    }
    for (setting, lines) in &by_setting {
        let _ = write!(
            md,
            "\n### The numbers, {}\n\n| claim | case | holds here | numbers |\n|---|---|---|---|\n",
            setting.title()
        );
        for line in lines {
            md.push_str(&line.row());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ran(started: &str, ended: &str) -> Record {
        Record {
            id: "t".into(),
            state: State::Done,
            attempts: 1,
            started: format!("2026-12-24T{started}:00Z"),
            ended: if ended.is_empty() {
                String::new()
            } else {
                format!("2026-12-24T{ended}:00Z")
            },
            reason: String::new(),
            requeues: 0,
        }
    }

    #[test]
    fn the_wall_time_counts_overlapping_trials_once_and_skips_the_pauses() {
        // 10:00-10:30 and 10:10-10:40 side by side are 40 minutes; 12:00-12:20 after a pause
        // 20 more; 12:05-12:10 inside it nothing; a trial still running (no end) nothing.
        let records = [
            ran("10:10", "10:40"),
            ran("10:00", "10:30"),
            ran("12:00", "12:20"),
            ran("12:05", "12:10"),
            ran("13:00", ""),
        ];
        assert_eq!(wall(records.iter()), Some(60.0));
        // Touching intervals join: 10:00-10:30 and 10:30-11:00 are one hour.
        let touching = [ran("10:00", "10:30"), ran("10:30", "11:00")];
        assert_eq!(wall(touching.iter()), Some(60.0));
        assert_eq!(wall([ran("13:00", "")].iter()), None);
    }

    #[test]
    fn a_part_not_run_yet_took_zero_minutes_not_minus_zero() {
        assert_eq!(format!("{:.1}", seconds_sum(&[]) / 60.0), "0.0");
        assert_eq!(seconds_sum(&[60.0, 30.0]), 90.0);
    }

    #[test]
    fn paths_in_the_report_are_relative_to_the_reproduction() {
        let why = "reading /work/r/armprior/model-free/runs/x/policy.json (is /work/r/armprior/\
                   model-free/runs/x a training run?)";
        assert_eq!(
            inside(why, Path::new("/work/r")),
            "reading armprior/model-free/runs/x/policy.json (is armprior/model-free/runs/x a \
             training run?)"
        );
        // A relative folder whose name ends another path's component: only path starts go.
        assert_eq!(
            inside(
                "reading r/paper/model-free/x (is r/paper/model-free/x ...)",
                Path::new("r")
            ),
            "reading paper/model-free/x (is paper/model-free/x ...)"
        );
        assert_eq!(inside("r/paper/x", Path::new("r")), "paper/x");
    }

    #[test]
    fn a_departure_from_the_sources_is_listed_with_its_value_and_reason() {
        let text = "[sac]\n# The SAC paper, Table 1: discount 0.99.\ngamma = 0.99\n\
                    # Departs from SPEC.md: it does not learn.\nbootstrap_truncated = false\n";
        let mut md = String::new();
        departures(&mut md, text);
        assert!(md.contains("departs from its sources"), "{md}");
        assert!(
            md.contains(
                "- `sac.bootstrap_truncated = false`: Departs from SPEC.md: it does not learn.\n"
            ),
            "{md}"
        );
        assert!(!md.contains("gamma"), "{md}");
        // None: nothing is written, so a report without departures reads as before.
        let mut md = String::new();
        departures(&mut md, "[sac]\n# The SAC paper.\ngamma = 0.99\n");
        assert_eq!(md, "");
    }

    #[test]
    fn each_line_of_the_paper_setting_has_its_source() {
        let text = super::super::paper_setting_file();
        let sources = sources(&text);
        assert!(
            sources["env.joint_velocity_tolerance"].starts_with("SPEC.md"),
            "{sources:?}"
        );
        assert!(sources["sac.hidden"].contains("hidden size of 128"));
        // Every line of the overlay has a comment above it.
        for (field, source) in &sources {
            assert!(!source.is_empty(), "{field} has no source");
        }
        // Both overlays in one file are one TOML document: no table is set twice.
        fn fields(table: &toml::Table) -> usize {
            table.values().map(|v| v.as_table().map_or(1, fields)).sum()
        }
        let table: toml::Table = toml::from_str(&text).unwrap();
        assert_eq!(sources.len(), fields(&table));
    }
}
