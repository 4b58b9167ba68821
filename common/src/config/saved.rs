//! Saved configs keep their meaning. Every config armprior writes (a run folder's
//! `config.toml`, a trial's `trial.toml`, a sweep's base, the config a learner serves) is
//! whole and starts with `config_version`. Reading one back never fills a missing field with
//! today's default: a field the writer's build did not have yet takes the value that build ran
//! with ([`MIGRATIONS`]), and any other missing field is an error naming it.
//!
//! Files written before versioning (version 0) are whole as well (`Config::to_toml` always
//! wrote every field), so what an old file lacks is exactly the fields added since its build;
//! each has one migration here, checked by a test of its own.
//!
//! A hand-written config (`--config`, a spec file's base) has no `config_version` and keeps
//! the documented rule: what it leaves out takes today's defaults.
//!
//! A field that moved (config version 3 put PlaNet's 36 flat fields into `[planet.model]`,
//! `[planet.train]`, `[planet.search]` and `[planet.objective]`) is moved back into place
//! first ([`MOVES`]), in hand-written configs too: an old name means one thing only.
//!
//! When a field is added, or a default changes in a way a whole file cannot carry (a field
//! renamed or its unit changed), raise [`CONFIG_VERSION`] and add a migration with
//! `since` = the new version (a move, to [`MOVES`]).

use crate::{Error, Result};

/// The version of the configs this build writes.
pub const CONFIG_VERSION: u32 = 3;

/// The top-level key that carries the version.
pub const VERSION_KEY: &str = "config_version";

/// What a field was, in builds before it existed.
#[derive(Debug, Clone, Copy)]
pub enum Before {
    /// This TOML value (the behaviour those builds had).
    Value(&'static str),
    /// The value of another field of the same file (the field split off from it).
    SameAs(&'static str),
}

/// A field a saved config of a version below `since` may lack, and the value it ran with.
#[derive(Debug, Clone, Copy)]
pub struct Migration {
    /// Dotted path, e.g. `sac.cost_warmup`.
    pub field: &'static str,
    /// The first config version whose files always hold it.
    pub since: u32,
    pub before: Before,
    /// The commit that added it and what the old builds did.
    pub why: &'static str,
}

/// The version whose files first hold PlaNet's fields in their sections.
pub const MOVED_IN: u32 = 3;

/// Every field that moved, as (its name in files before [`MOVED_IN`], its name since).
pub const MOVES: &[(&str, &str)] = &[
    ("planet.deterministic", "planet.model.deterministic"),
    ("planet.stochastic", "planet.model.stochastic"),
    ("planet.hidden", "planet.model.hidden"),
    ("planet.min_std", "planet.model.min_std"),
    ("planet.free_nats", "planet.model.free_nats"),
    ("planet.kl_scale", "planet.model.kl_scale"),
    ("planet.reward_scale", "planet.model.reward_scale"),
    ("planet.terminal_value", "planet.model.terminal_value"),
    ("planet.value_lambda", "planet.model.value_lambda"),
    ("planet.batch_size", "planet.train.batch_size"),
    ("planet.chunk_length", "planet.train.chunk_length"),
    ("planet.lr", "planet.train.lr"),
    ("planet.lr_decay_fraction", "planet.train.lr_decay_fraction"),
    ("planet.train_threads", "planet.train.threads"),
    ("planet.adam_eps", "planet.train.adam_eps"),
    ("planet.grad_clip", "planet.train.grad_clip"),
    ("planet.learning_starts", "planet.train.learning_starts"),
    (
        "planet.update_to_data_ratio",
        "planet.train.update_to_data_ratio",
    ),
    ("planet.replay_capacity", "planet.train.replay_capacity"),
    (
        "planet.weight_publish_period",
        "planet.train.weight_publish_period",
    ),
    ("planet.exploration_noise", "planet.train.exploration_noise"),
    ("planet.planner", "planet.search.planner"),
    ("planet.horizon", "planet.search.horizon"),
    ("planet.iterations", "planet.search.iterations"),
    ("planet.candidates", "planet.search.candidates"),
    ("planet.top_k", "planet.search.top_k"),
    ("planet.init_std", "planet.search.init_std"),
    ("planet.noise_beta", "planet.search.noise_beta"),
    ("planet.population_decay", "planet.search.population_decay"),
    ("planet.elite_fraction", "planet.search.elite_fraction"),
    ("planet.momentum", "planet.search.momentum"),
    ("planet.warm_start", "planet.search.warm_start"),
    ("planet.keep_best", "planet.search.keep_best"),
    ("planet.replan_every", "planet.search.replan_every"),
    ("planet.discount", "planet.objective.discount"),
    (
        "planet.imagined_termination",
        "planet.objective.imagined_termination",
    ),
];

/// Today's name of a field a config of any version may name (`planet.horizon` is
/// `planet.search.horizon`); a name that never moved is its own.
pub fn renamed(path: &str) -> &str {
    MOVES
        .iter()
        .find(|(from, _)| *from == path)
        .map_or(path, |(_, to)| to)
}

/// Moves every field a document of `version` names by its old name to its place today
/// ([`MOVES`]). An old name beside its new one is an error naming both.
pub fn move_fields(table: &mut toml::Table, version: u32) -> Result<()> {
    if version >= MOVED_IN {
        return Ok(());
    }
    for (from, to) in MOVES {
        let Some(value) = take(table, from) else {
            continue;
        };
        if get(table, to).is_some() {
            return Err(Error::Config(format!(
                "{from} and {to} are both given: {from} is {to}'s name before config version \
                 {MOVED_IN}; keep one"
            )));
        }
        set(table, to, value)?;
    }
    Ok(())
}

/// Every field added after the first saved configs, oldest first, by today's names (a file is
/// migrated after its fields are moved).
pub const MIGRATIONS: &[Migration] = &[
    Migration {
        field: "train.memory_limit_mb",
        since: 1,
        before: Before::Value("16384"),
        why: "f1afe4d; a guard that refuses a config, not a setting of the run: today's default",
    },
    Migration {
        field: "bus.inbox_bytes",
        since: 1,
        before: Before::Value("67108864"),
        why: "f24d2f8; a bound on the learner's inbox, not a setting of the run: today's default",
    },
    Migration {
        field: "sac.variant",
        since: 1,
        before: Before::Value("\"sac\""),
        why: "72944cd added CrossQ; before it every run trained the paper's SAC",
    },
    Migration {
        field: "sac.policy_average",
        since: 1,
        before: Before::Value("0.0"),
        why: "72944cd; before it actors were sent the actor itself",
    },
    Migration {
        field: "sac.adam_betas",
        since: 1,
        before: Before::Value("[0.9, 0.999]"),
        why: "72944cd; before it Adam ran with PyTorch's betas",
    },
    Migration {
        field: "sac.crossq",
        since: 1,
        before: Before::Value(
            "{ policy_delay = 3, adam_betas = [0.5, 0.999], momentum = 0.01, eps = 0.001, \
             warmup_updates = 100000, r_max = 3.0, d_max = 5.0 }",
        ),
        why: "72944cd; read only by the crossq variant, which no earlier run trained",
    },
    Migration {
        field: "eval.workers",
        since: 1,
        before: Before::Value("1"),
        why: "1e4e3be; the episodes are the same for any number of workers, and before it one \
              thread scored the grid",
    },
    Migration {
        field: "planet.search.planner",
        since: 1,
        before: Before::Value("\"cem\""),
        why: "1e4e3be added iCEM; before it PlaNet planned with plain CEM",
    },
    Migration {
        field: "planet.search.init_std",
        since: 1,
        before: Before::Value("1.0"),
        why: "1e4e3be; before it CEM sampled from N(0, 1) every step",
    },
    Migration {
        field: "planet.search.noise_beta",
        since: 1,
        before: Before::Value("3.0"),
        why: "1e4e3be; iCEM's, read by no earlier run",
    },
    Migration {
        field: "planet.search.population_decay",
        since: 1,
        before: Before::Value("1.25"),
        why: "1e4e3be; iCEM's, read by no earlier run",
    },
    Migration {
        field: "planet.search.elite_fraction",
        since: 1,
        before: Before::Value("0.3"),
        why: "1e4e3be; iCEM's, read by no earlier run",
    },
    Migration {
        field: "planet.search.momentum",
        since: 1,
        before: Before::Value("0.1"),
        why: "1e4e3be; iCEM's, read by no earlier run",
    },
    Migration {
        field: "planet.search.warm_start",
        since: 1,
        before: Before::Value("true"),
        why: "1e4e3be; iCEM's, read by no earlier run",
    },
    Migration {
        field: "planet.search.keep_best",
        since: 1,
        before: Before::Value("true"),
        why: "1e4e3be; iCEM's, read by no earlier run",
    },
    Migration {
        field: "planet.objective.discount",
        since: 1,
        before: Before::Value("1.0"),
        why: "1e4e3be; before it a plan scored the plain sum of its rewards",
    },
    Migration {
        field: "planet.objective.imagined_termination",
        since: 1,
        before: Before::Value("false"),
        why: "1e4e3be; before it imagined rollouts ran to the horizon",
    },
    Migration {
        field: "train.device",
        since: 1,
        before: Before::Value("\"cpu\""),
        why: "1e4e3be added CUDA; before it libtorch ran on the CPU",
    },
    Migration {
        field: "sac.n_step",
        since: 1,
        before: Before::Value("1"),
        why: "26be92e; before it every target was one-step",
    },
    Migration {
        field: "env.joint_velocity_tolerance",
        since: 1,
        before: Before::SameAs("env.velocity_tolerance"),
        why: "26be92e split the continuity cost's joint scale off d_velocity (SPEC.md's formula)",
    },
    Migration {
        field: "bus.final_scorecard_wait",
        since: 1,
        before: Before::Value("0.0"),
        why: "96e1792; before it a finished learner left at once",
    },
    Migration {
        field: "sac.cost_warmup",
        since: 1,
        before: Before::Value("0.0"),
        why: "fb3b893 added the ramp; before it the costs had their full weight from the first \
              update",
    },
    Migration {
        field: "planet.search.replan_every",
        since: 1,
        before: Before::Value("1"),
        why: "29c7a65; before it the planner searched at every step",
    },
    Migration {
        field: "planet.model.terminal_value",
        since: 1,
        before: Before::Value("false"),
        why: "36c5485; before it plans had no value at their end",
    },
    Migration {
        field: "planet.model.value_lambda",
        since: 1,
        before: Before::Value("0.95"),
        why: "36c5485; read only with terminal_value, which no earlier run had",
    },
    Migration {
        field: "planet.train.lr_decay_fraction",
        since: 1,
        before: Before::Value("0.0"),
        why: "62066a3; before it the learning rate was constant",
    },
    Migration {
        field: "planet.train.threads",
        since: 1,
        before: Before::Value("1"),
        why: "807e19a; before it a training step ran on one thread",
    },
    Migration {
        field: "env.plane",
        since: 2,
        before: Before::Value("\"horizontal\""),
        why: "config version 2 added the vertical plane; before it every arm moved in a \
              horizontal one, without gravity",
    },
    Migration {
        field: "env.gravity",
        since: 2,
        before: Before::Value("9.81"),
        why: "config version 2; read only in a vertical plane, which no earlier run had",
    },
];

/// The version a saved document declares (0 when it has none), removed from `table`.
pub fn take_version(table: &mut toml::Table) -> Result<u32> {
    let Some(value) = table.remove(VERSION_KEY) else {
        return Ok(0);
    };
    let version = value
        .as_integer()
        .and_then(|v| u32::try_from(v).ok())
        .ok_or_else(|| {
            Error::Config(format!(
                "{VERSION_KEY} = {value}: expected a whole number (this build writes \
                 {CONFIG_VERSION})"
            ))
        })?;
    if version > CONFIG_VERSION {
        return Err(Error::Config(format!(
            "{VERSION_KEY} = {version}: written by a newer armprior (this build reads configs \
             up to version {CONFIG_VERSION}); read it with that build"
        )));
    }
    Ok(version)
}

/// Brings a saved config of `version` to this build's meaning: every field its build lacked
/// gets the value that build ran with, then every field of a whole config must be there.
/// `whole` is this build's config as a table (the field list); the error names the first
/// field missing.
pub fn migrate(table: &mut toml::Table, version: u32, whole: &toml::Table) -> Result<()> {
    move_fields(table, version)?;
    for m in MIGRATIONS.iter().filter(|m| version < m.since) {
        if get(table, m.field).is_some() {
            continue;
        }
        let value = match m.before {
            Before::Value(text) => parse_value(text),
            Before::SameAs(other) => get(table, other).cloned().ok_or_else(|| {
                Error::Config(format!(
                    "a saved config (version {version}) lacks {other}, which {} is read from",
                    m.field
                ))
            })?,
        };
        set(table, m.field, value)?;
    }
    if let Some(missing) = first_missing(table, whole, "") {
        return Err(Error::Config(format!(
            "a saved config (version {version}) lacks {missing}: armprior writes every field, \
             so this file was cut or edited; restore the field, or pass the file as a \
             hand-written config without its {VERSION_KEY} line (today's defaults then fill \
             what it leaves out)"
        )));
    }
    Ok(())
}

fn parse_value(text: &str) -> toml::Value {
    let doc: toml::Table = toml::from_str(&format!("v = {text}"))
        .unwrap_or_else(|e| panic!("migration value {text:?} is not TOML: {e}"));
    doc["v"].clone()
}

/// The value at a dotted path (`planet.search.horizon`) of a TOML document.
pub fn get<'a>(table: &'a toml::Table, path: &str) -> Option<&'a toml::Value> {
    let mut parts = path.split('.');
    let mut value = table.get(parts.next()?)?;
    for part in parts {
        value = value.as_table()?.get(part)?;
    }
    Some(value)
}

/// Removes the field at `path`, leaving its sections (an emptied `[planet]` keeps its new
/// sections).
fn take(table: &mut toml::Table, path: &str) -> Option<toml::Value> {
    let (parents, leaf) = path.rsplit_once('.').unwrap_or(("", path));
    let mut at = table;
    for part in parents.split('.').filter(|p| !p.is_empty()) {
        at = at.get_mut(part)?.as_table_mut()?;
    }
    at.remove(leaf)
}

/// Sets the field at `path`, making its sections where they are missing; a section given as
/// a value (`search = 3`) is an error naming it.
fn set(table: &mut toml::Table, path: &str, value: toml::Value) -> Result<()> {
    let (parents, leaf) = path.rsplit_once('.').unwrap_or(("", path));
    let mut at = table;
    let mut walked = String::new();
    for part in parents.split('.').filter(|p| !p.is_empty()) {
        walked = if walked.is_empty() {
            part.to_owned()
        } else {
            format!("{walked}.{part}")
        };
        at = at
            .entry(part)
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .ok_or_else(|| {
                Error::Config(format!("{walked} is a section ([{walked}]), not a value"))
            })?;
    }
    at.insert(leaf.to_owned(), value);
    Ok(())
}

/// The first field of `whole` (depth first, in its order) that `table` lacks.
fn first_missing(table: &toml::Table, whole: &toml::Table, prefix: &str) -> Option<String> {
    for (key, value) in whole {
        let path = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        match (value, table.get(key)) {
            (_, None) => return Some(path),
            (toml::Value::Table(inner), Some(toml::Value::Table(given))) => {
                if let Some(missing) = first_missing(given, inner, &path) {
                    return Some(missing);
                }
            }
            _ => {}
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Config, PlannerKind, SacVariant};

    /// Today's whole config as a saved file, less `field`, as an unversioned (version 0)
    /// document: what a build before the field wrote.
    fn without(field: &str) -> String {
        let mut table = whole();
        let (parents, leaf) = field.rsplit_once('.').unwrap();
        let mut at = &mut table;
        for part in parents.split('.') {
            at = at.get_mut(part).unwrap().as_table_mut().unwrap();
        }
        assert!(
            at.remove(leaf).is_some(),
            "{field} is a field of today's config"
        );
        toml::to_string(&table).unwrap()
    }

    fn whole() -> toml::Table {
        let text = Config::default().to_toml();
        let mut table: toml::Table = toml::from_str(&text).unwrap();
        table.remove(VERSION_KEY);
        table
    }

    /// Reads `text` as a saved config, the way run folders are read.
    fn read(text: &str) -> Config {
        Config::parse_saved(text).unwrap()
    }

    #[test]
    fn a_saved_config_round_trips_with_its_version() {
        let mut c = Config::default();
        c.sac.cost_warmup = 0.25;
        let text = c.to_toml();
        assert!(
            text.starts_with(&format!("{VERSION_KEY} = {CONFIG_VERSION}\n")),
            "{text}"
        );
        assert_eq!(read(&text), c);
        // Parsed as any --config file, the version marks it saved and it reads the same.
        assert_eq!(Config::parse(&text, None).unwrap(), c);
    }

    #[test]
    fn every_migration_names_a_field_of_todays_config() {
        let table = whole();
        for m in MIGRATIONS {
            assert!(get(&table, m.field).is_some(), "{} is not a field", m.field);
            if let Before::SameAs(other) = m.before {
                assert!(get(&table, other).is_some(), "{other} is not a field");
            }
            let _ = parse_value(match m.before {
                Before::Value(v) => v,
                Before::SameAs(_) => "0",
            });
        }
    }

    // One test per migrated field that changes what a run does; the fields that change
    // nothing a run computes (guards, iCEM's numbers under CEM, CrossQ's under SAC) are
    // covered by the round trip of `every_field_missing_from_an_old_file_takes_its_old_value`.

    #[test]
    fn an_old_file_without_sac_variant_trained_the_papers_sac() {
        assert_eq!(read(&without("sac.variant")).sac.variant, SacVariant::Sac);
    }

    #[test]
    fn an_old_file_without_cost_warmup_had_fixed_weights() {
        assert_eq!(read(&without("sac.cost_warmup")).sac.cost_warmup, 0.0);
    }

    #[test]
    fn an_old_file_without_a_joint_scale_used_d_velocity_for_continuity() {
        let mut table: toml::Table =
            toml::from_str(&without("env.joint_velocity_tolerance")).unwrap();
        set(
            &mut table,
            "env.velocity_tolerance",
            toml::Value::Float(0.3),
        )
        .unwrap();
        let c = read(&toml::to_string(&table).unwrap());
        assert_eq!(c.env.joint_velocity_tolerance, 0.3);
    }

    #[test]
    fn an_old_file_without_the_planner_planned_with_the_papers_objective_and_cem() {
        let mut table = whole();
        for field in [
            "planet.search.planner",
            "planet.search.init_std",
            "planet.objective.discount",
            "planet.objective.imagined_termination",
            "planet.search.noise_beta",
            "planet.search.population_decay",
            "planet.search.elite_fraction",
            "planet.search.momentum",
            "planet.search.warm_start",
            "planet.search.keep_best",
        ] {
            take(&mut table, field).unwrap();
        }
        let p = read(&toml::to_string(&table).unwrap()).planet;
        assert_eq!(p.search.planner, PlannerKind::Cem);
        assert_eq!((p.search.init_std, p.objective.discount), (1.0, 1.0));
        assert!(!p.objective.imagined_termination);
    }

    #[test]
    fn an_old_file_without_n_step_had_one_step_targets() {
        assert_eq!(read(&without("sac.n_step")).sac.n_step, 1);
    }

    #[test]
    fn an_old_file_without_lr_decay_had_a_constant_rate() {
        assert_eq!(
            read(&without("planet.train.lr_decay_fraction"))
                .planet
                .train
                .lr_decay_fraction,
            0.0
        );
    }

    #[test]
    fn an_old_file_without_replan_every_searched_every_step() {
        assert_eq!(
            read(&without("planet.search.replan_every"))
                .planet
                .search
                .replan_every,
            1
        );
    }

    #[test]
    fn an_old_file_without_terminal_value_planned_without_one() {
        assert!(
            !read(&without("planet.model.terminal_value"))
                .planet
                .model
                .terminal_value
        );
    }

    #[test]
    fn an_old_file_without_train_threads_trained_on_one_thread() {
        assert_eq!(
            read(&without("planet.train.threads")).planet.train.threads,
            1
        );
    }

    #[test]
    fn an_old_file_without_final_scorecard_wait_left_at_once() {
        assert_eq!(
            read(&without("bus.final_scorecard_wait"))
                .bus
                .final_scorecard_wait,
            0.0
        );
    }

    #[test]
    fn an_old_file_without_device_ran_on_the_cpu() {
        assert_eq!(
            read(&without("train.device")).train.device,
            crate::config::DeviceChoice::Cpu
        );
    }

    #[test]
    fn an_old_file_without_policy_average_or_betas_sent_the_actor_with_pytorchs_betas() {
        assert_eq!(read(&without("sac.policy_average")).sac.policy_average, 0.0);
        assert_eq!(
            read(&without("sac.adam_betas")).sac.adam_betas,
            [0.9, 0.999]
        );
    }

    #[test]
    fn an_old_file_without_a_plane_moved_in_a_horizontal_one() {
        use crate::config::Plane;
        assert_eq!(read(&without("env.plane")).env.plane, Plane::Horizontal);
        // A file of version 1 (every field but the plane's) is migrated the same way.
        let text = format!("{VERSION_KEY} = 1\n{}", without("env.plane"));
        let text = text.replace("gravity = 9.81\n", "");
        let c = Config::parse_saved(&text).unwrap();
        assert_eq!((c.env.plane, c.env.gravity), (Plane::Horizontal, 9.81));
    }

    #[test]
    fn an_old_file_without_eval_workers_scored_on_one_thread() {
        assert_eq!(read(&without("eval.workers")).eval.workers, 1);
    }

    #[test]
    fn every_field_missing_from_an_old_file_takes_its_old_value() {
        // An unversioned file lacking every migrated field (the oldest build's) reads, and
        // each field holds its migration's value.
        let mut table = whole();
        for m in MIGRATIONS {
            take(&mut table, m.field).unwrap();
        }
        let text = toml::to_string(&table).unwrap();
        let c = read(&text);
        let back: toml::Table = toml::from_str(&c.to_toml()).unwrap();
        for m in MIGRATIONS {
            let expected = match m.before {
                Before::Value(v) => parse_value(v),
                Before::SameAs(other) => get(&back, other).unwrap().clone(),
            };
            assert_eq!(get(&back, m.field), Some(&expected), "{}", m.field);
        }
    }

    #[test]
    fn a_saved_file_missing_a_field_that_always_existed_is_refused_naming_it() {
        let err = Config::parse_saved(&without("sac.hidden"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("lacks sac.hidden"), "{err}");
        // A versioned file gets no migrations: one of this version lacking a field is cut.
        let text = format!(
            "{VERSION_KEY} = {CONFIG_VERSION}\n{}",
            without("sac.cost_warmup")
        );
        let err = Config::parse(&text, None).unwrap_err().to_string();
        assert!(err.contains("lacks sac.cost_warmup"), "{err}");
    }

    #[test]
    fn a_config_from_a_newer_build_is_refused() {
        let text = Config::default().to_toml().replacen(
            &format!("{VERSION_KEY} = {CONFIG_VERSION}"),
            &format!("{VERSION_KEY} = 99"),
            1,
        );
        let err = Config::parse_saved(&text).unwrap_err().to_string();
        assert!(err.contains("newer armprior"), "{err}");
    }

    #[test]
    fn a_hand_written_partial_config_still_takes_todays_defaults() {
        let c = Config::parse("[sac]\nhidden = 64\n", None).unwrap();
        assert_eq!(c.sac.hidden, 64);
        assert_eq!(c.sac.cost_warmup, Config::default().sac.cost_warmup);
    }

    /// Today's whole config laid out as version 2 wrote it: PlaNet's fields flat in `[planet]`.
    fn flat(version: u32) -> String {
        let mut table = whole();
        for (from, to) in MOVES {
            let value = take(&mut table, to).unwrap();
            set(&mut table, from, value).unwrap();
        }
        let planet = table["planet"].as_table().unwrap();
        for section in ["model", "train", "search", "objective"] {
            assert!(planet[section].as_table().unwrap().is_empty(), "{section}");
        }
        let planet = table["planet"].as_table_mut().unwrap();
        planet.retain(|_, v| !v.is_table());
        format!(
            "{VERSION_KEY} = {version}\n{}",
            toml::to_string(&table).unwrap()
        )
    }

    #[test]
    fn the_moves_are_the_36_flat_fields_of_version_2_each_to_a_field_of_today() {
        // PlaNet's fields as version 2 spelled them (the `[planet]` table of any committed
        // config.toml of that version).
        let flat_names = [
            "deterministic",
            "stochastic",
            "hidden",
            "min_std",
            "free_nats",
            "kl_scale",
            "reward_scale",
            "batch_size",
            "chunk_length",
            "lr",
            "lr_decay_fraction",
            "train_threads",
            "adam_eps",
            "grad_clip",
            "learning_starts",
            "update_to_data_ratio",
            "replay_capacity",
            "weight_publish_period",
            "planner",
            "horizon",
            "iterations",
            "candidates",
            "top_k",
            "init_std",
            "noise_beta",
            "population_decay",
            "elite_fraction",
            "momentum",
            "warm_start",
            "keep_best",
            "discount",
            "imagined_termination",
            "replan_every",
            "terminal_value",
            "value_lambda",
            "exploration_noise",
        ];
        let mut from: Vec<&str> = MOVES.iter().map(|(f, _)| *f).collect();
        let mut expected: Vec<String> = flat_names.iter().map(|n| format!("planet.{n}")).collect();
        from.sort_unstable();
        expected.sort_unstable();
        assert_eq!(from, expected);
        // Every field of today's [planet] is where one of them went.
        let table = whole();
        let mut today = Vec::new();
        for (section, fields) in table["planet"].as_table().unwrap() {
            for field in fields.as_table().unwrap().keys() {
                today.push(format!("planet.{section}.{field}"));
            }
        }
        let mut to: Vec<String> = MOVES.iter().map(|(_, t)| (*t).to_owned()).collect();
        today.sort_unstable();
        to.sort_unstable();
        assert_eq!(to, today);
        assert_eq!(renamed("planet.train_threads"), "planet.train.threads");
        assert_eq!(renamed("sac.hidden"), "sac.hidden");
    }

    #[test]
    fn a_version_2_file_reads_each_planet_field_in_its_section() {
        let mut c = Config::default();
        c.planet.search.horizon = 12;
        c.planet.train.threads = 1;
        c.planet.model.reward_scale = 1.0;
        let text = flat(2)
            .replace("horizon = 8\n", "horizon = 12\n")
            .replace("train_threads = 2\n", "train_threads = 1\n")
            .replace("reward_scale = 10.0\n", "reward_scale = 1.0\n");
        assert!(text.contains("\n[planet]\n"), "{text}");
        assert_eq!(read(&text), c);
        // Version 0 and 1 files were flat as well.
        assert_eq!(read(&flat(1)), Config::default());
        assert_eq!(
            read(&flat(2).replacen(&format!("{VERSION_KEY} = 2\n"), "", 1)),
            Config::default()
        );
    }

    #[test]
    fn a_hand_written_config_may_still_name_planet_fields_flat() {
        let c = Config::parse("[planet]\nhorizon = 12\ntrain_threads = 1\n", None).unwrap();
        assert_eq!((c.planet.search.horizon, c.planet.train.threads), (12, 1));
        let mut expected = Config::default();
        expected.planet.search.horizon = 12;
        expected.planet.train.threads = 1;
        assert_eq!(c, expected);
        // Beside fields of the new sections, as an overlay too.
        let c =
            Config::parse("[planet]\nhorizon = 12\n[planet.search]\ntop_k = 5\n", None).unwrap();
        assert_eq!((c.planet.search.horizon, c.planet.search.top_k), (12, 5));
        let o = Config::default()
            .overlay("[planet]\ndiscount = 1.0\n")
            .unwrap();
        assert_eq!(o.planet.objective.discount, 1.0);
    }

    #[test]
    fn an_old_name_beside_its_new_one_is_refused_naming_both() {
        let err = Config::parse(
            "[planet]\nhorizon = 12\n[planet.search]\nhorizon = 8\n",
            None,
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains(
                "planet.horizon and planet.search.horizon are both given: planet.horizon is \
                 planet.search.horizon's name before config version 3; keep one"
            ),
            "{err}"
        );
        // A section given as a value is an error, not a panic.
        let err = Config::parse("[planet]\nsearch = 3\nhorizon = 12\n", None)
            .unwrap_err()
            .to_string();
        assert!(err.contains("planet.search is a section"), "{err}");
        // Files of version 3 on are not moved: an old name there is an unknown field.
        let text = format!("{VERSION_KEY} = {CONFIG_VERSION}\n[planet]\nhorizon = 12\n");
        assert!(Config::parse_saved(&text).is_err());
    }
}
