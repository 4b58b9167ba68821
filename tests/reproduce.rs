//! `armprior reproduce --quick`: the paper's whole pipeline at tiny budgets, run as a user runs
//! it, and its report checked section by section; bad requests refused before anything runs.

mod support;

use std::process::Command;

use support::armprior_ok;

fn trials(dir: &std::path::Path) -> Vec<(String, String)> {
    let mut reader = csv::Reader::from_path(dir.join("trials.csv")).unwrap();
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            (r[0].to_owned(), r[1].to_owned())
        })
        .collect()
}

/// Copies folder `from` into `to`, recursively.
fn copy_tree(from: &std::path::Path, to: &std::path::Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_tree(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

/// The report `armprior reproduce --report` writes anew for the reproduction in `dir`.
fn rebuilt(dir: &std::path::Path) -> String {
    std::fs::remove_file(dir.join("report.md")).unwrap();
    armprior_ok(&["reproduce", "--report", dir.to_str().unwrap()]);
    std::fs::read_to_string(dir.join("report.md")).unwrap()
}

/// The rows of the markdown table whose header line starts with `header`, after `heading`.
fn table_after<'a>(report: &'a str, heading: &str, header: &str) -> Vec<&'a str> {
    let start = report
        .find(heading)
        .unwrap_or_else(|| panic!("no {heading:?} in:\n{report}"));
    report[start..]
        .lines()
        .skip_while(|l| !l.starts_with(header))
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .collect()
}

#[test]
fn a_quick_reproduction_in_both_settings_reports_them_side_by_side_and_rebuilds_from_its_export() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("repro");
    let dir_arg = dir.to_str().unwrap();
    armprior_ok(&[
        "reproduce",
        "--setting",
        "both",
        "--quick",
        "--seeds",
        "2",
        "--parallel",
        "2",
        "--out",
        dir_arg,
    ]);

    // Per setting: the baseline and five costs at three weights per seed; PlaNet adds its
    // model per seed. The paper's setting adds its planner's subset: seed 0's model (copied,
    // not trained) and the baseline and each cost at 0.1.
    for setting in ["paper", "armprior"] {
        let free = trials(&dir.join(setting).join("model-free"));
        let based = trials(&dir.join(setting).join("model-based"));
        assert_eq!(free.len(), 2 * 16, "{free:?}");
        assert_eq!(based.len(), 2 * 17, "{based:?}");
        assert!(free.iter().chain(&based).all(|t| t.1 == "done"));
    }
    let subset = trials(&dir.join("paper/paper-planner"));
    assert_eq!(subset.len(), 7, "{subset:?}");
    assert!(subset.iter().all(|t| t.1 == "done"), "{subset:?}");
    assert!(!dir.join("armprior/paper-planner").exists());
    // Each setting's trials ran its own config: the paper's SAC without a ramp, armprior's
    // CrossQ with one; the paper's planner on the subset.
    let recorded = |path: &str| -> toml::Table {
        toml::from_str(&std::fs::read_to_string(dir.join(path)).unwrap()).unwrap()
    };
    let paper = recorded("paper/model-free/runs/sac-torque-energy0.1-seed1/config.toml");
    let ours = recorded("armprior/model-free/runs/sac-torque-energy0.1-seed1/config.toml");
    assert_eq!(paper["sac"]["variant"].as_str(), Some("sac"));
    assert_eq!(paper["sac"]["cost_warmup"].as_float(), Some(0.0));
    assert_eq!(
        paper["env"]["joint_velocity_tolerance"].as_float(),
        Some(0.2)
    );
    assert_eq!(ours["sac"]["variant"].as_str(), Some("crossq"));
    assert_eq!(ours["sac"]["cost_warmup"].as_float(), Some(0.4));
    let cem = recorded("paper/paper-planner/runs/planet-torque-none-seed0/config.toml");
    assert_eq!(cem["planet"]["search"]["planner"].as_str(), Some("cem"));
    assert_eq!(cem["planet"]["search"]["horizon"].as_integer(), Some(12));

    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    for section in [
        "**Quick run (`--quick`)**",
        "## What ran",
        "### The paper's setting",
        "### Armprior's setting",
        "the paper's SAC (`sac.variant = \"sac\"`",
        "CrossQ (`sac.variant = \"crossq\"`)",
        "fixed cost weights from the first update",
        "each cost ramped in over the first 40% of the updates",
        "The paper's planner (`paper/paper-planner/`)",
        "(From each finished trial's own config.toml.)",
        "## Where the settings differ",
        "| `sac.variant` | sac | crossq | The paper, section 3",
        "| `env.joint_velocity_tolerance` | 0.2 | 0.5 | SPEC.md",
        "All 139 trials are done.",
        "## Where the time went",
        "| `paper/model-free`: SAC agents | 32 |",
        "| `armprior/model-based`: PlaNet models | 2 |",
        "| `paper/paper-planner`: decision-time evaluations | 6 |",
        "## Table 1, the paper's setting",
        "## Table 1, armprior's setting",
        "### The paper's planner at decision time, w = 0.1",
        "## The weights, the paper's setting",
        "| energy w = 0.5 | 2 |",
        "## Figures, the paper's setting",
        "![Fig. 1b: end-effector paths, energy agent (blue) against the baseline (grey)](paper/figures/fig1b-paths.svg)",
        "![Fig. 1c",
        "## The paper's claims",
        "verdicts differ between the settings",
        "### The numbers, the paper's setting",
        "### The numbers, armprior's setting",
    ] {
        assert!(report.contains(section), "no {section:?} in:\n{report}");
    }
    // Each Table 1: human, random, baseline and the five costs, each over two seeds.
    let agents = |text: &str, heading: &str| -> Vec<String> {
        table_after(text, heading, "| agent")
            .iter()
            .map(|l| l.split('|').nth(1).unwrap().trim().to_owned())
            .collect()
    };
    let all = [
        "human",
        "random",
        "baseline",
        "duration",
        "energy",
        "directness",
        "smoothness",
        "continuity",
    ];
    for setting in ["the paper's setting", "armprior's setting"] {
        let at = report.find(&format!("## Table 1, {setting}")).unwrap();
        let section = &report[at..];
        assert_eq!(agents(section, "### Model-free agents"), all);
        assert_eq!(agents(section, "### Model-based: the costs"), all);
    }
    // The paper's planner's subset: one seed of each.
    let subset_rows = table_after(
        &report,
        "### The paper's planner at decision time",
        "| agent",
    );
    assert_eq!(subset_rows.len(), all.len(), "{subset_rows:#?}");
    assert!(
        subset_rows[2].starts_with("| baseline | 1 |"),
        "{subset_rows:#?}"
    );

    // The side-by-side table: both settings' verdicts of every case of every claim: 5 costs
    // for each per-cost claim (learns the task, own metric, all metrics, grows with the
    // weight, decision-time own metric, less than model-free), the two single claims, and
    // the paper's planner's 5 own-metric cases and its duration case.
    let side = table_after(
        &report,
        "## The paper's claims",
        "| claim | case | the paper's setting",
    );
    assert_eq!(side.len(), 6 * 5 + 2 + 6, "{side:#?}");
    for line in &side[..32] {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        for verdict in &cells[3..5] {
            assert!(
                *verdict == "**yes**" || *verdict == "**no**",
                "two seeds of every trial, so every case is tested in both settings: {line}"
            );
        }
    }
    // The paper's planner runs one seed: its cases are untested there, and armprior's
    // setting has none.
    for line in &side[32..] {
        assert!(line.contains("the paper's planner"), "{line}");
        assert!(
            line.contains("not tested") && line.ends_with("| - |"),
            "{line}"
        );
    }
    // Under the paper's objective (the plain sum of rewards to the horizon) the duration
    // cost is the same for every plan, so the planner picks the same actions: the same
    // scores on both seeds, and every interval of a difference of 0 holds 0.
    let numbers = table_after(
        &report,
        "### The numbers, the paper's setting",
        "| claim | case",
    );
    let duration = numbers
        .iter()
        .find(|l| l.contains("| model-based duration |"))
        .unwrap();
    assert!(
        duration.contains("**yes**")
            && duration.contains("the same scores as the baseline on 2 of 2 seeds"),
        "{duration}"
    );

    // The report is rewritten from the folder alone, to the same text.
    assert_eq!(rebuilt(&dir), report);

    // The committable copy holds no checkpoint, replay or policy, and rewrites the same
    // report byte for byte.
    let copy = tmp.path().join("copy");
    let copy_arg = copy.to_str().unwrap();
    armprior_ok(&["reproduce", "--export", dir_arg, "--out", copy_arg]);
    let mut stack = vec![copy.clone()];
    while let Some(folder) = stack.pop() {
        for entry in std::fs::read_dir(&folder).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            assert!(
                ![
                    "policy.json",
                    "replay.bin",
                    "model.safetensors",
                    "trial.log"
                ]
                .contains(&name.as_str())
                    && !name.starts_with("events"),
                "{} was exported",
                path.display()
            );
            if path.is_dir() {
                stack.push(path);
            }
        }
    }
    assert_eq!(rebuilt(&copy), report);

    // A plan estimated from the copy's times: the same quick configs, so they carry over.
    // The model-free part of three seeds is 48 SAC trials of the same 1200 steps: 1.5 times
    // the two seeds' 32 trials' time (results.csv's wall_seconds, the ledger's to 0.1 s).
    let plan = tmp.path().join("plan");
    let out = Command::new(env!("CARGO_BIN_EXE_armprior"))
        .args([
            "reproduce",
            "--plan",
            "--quick",
            "--seeds",
            "3",
            "--parallel",
            "2",
        ])
        .args(["--times-from", copy_arg, "--out", plan.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains(&format!(
            "estimate from the trial times of {copy_arg} (made on "
        )),
        "{stderr}"
    );
    assert!(!stderr.contains("untimed"), "{stderr}");
    let mut reader = csv::Reader::from_path(dir.join("paper/model-free/results.csv")).unwrap();
    let wall = reader
        .headers()
        .unwrap()
        .iter()
        .position(|h| h == "wall_seconds")
        .unwrap();
    let seconds: f64 = reader
        .records()
        .map(|r| r.unwrap()[wall].parse::<f64>().unwrap())
        .sum();
    let line = stderr
        .lines()
        .find(|l| l.trim_start().starts_with("paper/model-free: 48 trials, "))
        .unwrap_or_else(|| panic!("{stderr}"));
    let minutes: f64 = line
        .split(", ")
        .nth(1)
        .and_then(|m| m.strip_suffix(" min of trial time"))
        .unwrap()
        .parse()
        .unwrap();
    let expected = 1.5 * seconds / 60.0;
    assert!(
        (minutes - expected).abs() <= 0.1,
        "{minutes} against {expected}: {line}"
    );
    // The plan keeps its estimate, and its report shows it; a second is refused.
    assert!(plan.join("estimate.toml").is_file());
    armprior_ok(&["reproduce", "--report", plan.to_str().unwrap()]);
    let planned = std::fs::read_to_string(plan.join("report.md")).unwrap();
    assert!(
        planned.contains("### The estimate made before the run")
            && planned.contains("when 0 of the plan's trials were done"),
        "{planned}"
    );
    let again = Command::new(env!("CARGO_BIN_EXE_armprior"))
        .args(["reproduce", "--estimate", plan.to_str().unwrap()])
        .args(["--times-from", copy_arg])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&again.stderr);
    assert!(
        !again.status.success() && stderr.contains("already holds the estimate made on"),
        "{stderr}"
    );

    // A finished reproduction, and its copy, resume to nothing left to run.
    armprior_ok(&["reproduce", "--resume", copy_arg]);
    assert!(trials(&copy.join("paper/model-free"))
        .iter()
        .all(|t| t.1 == "done"));
    assert_eq!(
        std::fs::read_to_string(copy.join("report.md")).unwrap(),
        report
    );

    // A copy made while a trial ran holds only that trial's trial.toml, and its ledger says
    // running: resuming it runs that trial again and no other.
    let id = "sac-torque-none-seed1";
    let runs = copy.join("armprior/model-free/runs");
    std::fs::remove_dir_all(runs.join(id)).unwrap();
    std::fs::create_dir_all(runs.join(id)).unwrap();
    std::fs::copy(
        dir.join("armprior/model-free/runs")
            .join(id)
            .join("trial.toml"),
        runs.join(id).join("trial.toml"),
    )
    .unwrap();
    let ledger = copy.join("armprior/model-free/trials.csv");
    let edited: String = std::fs::read_to_string(&ledger)
        .unwrap()
        .lines()
        .map(|l| {
            if l.starts_with(&format!("{id},")) {
                // id, state, attempts, started, ended, reason, requeues
                format!("{id},running,1,,,,0\n")
            } else {
                format!("{l}\n")
            }
        })
        .collect();
    std::fs::write(&ledger, edited).unwrap();
    armprior_ok(&["reproduce", "--resume", copy_arg]);
    let mut reader = csv::Reader::from_path(&ledger).unwrap();
    for record in reader.records() {
        let r = record.unwrap();
        let expected = if &r[0] == id { "2" } else { "1" };
        assert_eq!((&r[1], &r[2]), ("done", expected), "{r:?}");
    }
    assert!(runs.join(id).join("scorecard.json").is_file());

    the_experiments_run_after_the_parts_and_rebuild_from_their_export(tmp.path(), &dir);
}

/// `--why` on a finished quick reproduction of two seeds: each arm a sweep of its part with
/// one change, run by `--resume`, tested in the report, exported with the training runs'
/// episodes, and rebuilt byte for byte.
fn the_experiments_run_after_the_parts_and_rebuild_from_their_export(
    tmp: &std::path::Path,
    dir: &std::path::Path,
) {
    let dir_arg = dir.to_str().unwrap();
    let why = |args: &[&str]| {
        let out = Command::new(env!("CARGO_BIN_EXE_armprior"))
            .args(args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
        assert!(out.status.success(), "{args:?}: {stderr}");
        stderr
    };
    let planned = why(&["reproduce", "--why", dir_arg]);
    // (arm, its trials on the two seeds): the costs of each arm times two, PlaNet's with a
    // model a seed.
    let arms = [
        ("both-reach/paper", 2 * 2),
        ("both-reach/armprior", 2 * 2),
        ("vertical-plane/horizontal", 3 * 2),
        ("vertical-plane/vertical", 3 * 2),
        ("longer-budget/twice", 3 * 2),
        ("continuity-scale/joint-scale", 2),
        ("planet-updates/ratio-0.5", 2 * 2),
        // The baseline and duration at three weights.
        ("top-speed/twice-torque", 4 * 2),
    ];
    for (arm, n) in arms {
        assert!(
            planned.contains(&format!("why/{arm}: {n} trials, about ")),
            "{arm}: {planned}"
        );
    }
    assert!(why(&["reproduce", "--why", dir_arg]).contains("is planned already"));
    why(&["reproduce", "--resume", dir_arg]);
    for (arm, n) in arms {
        let done = trials(&dir.join("why").join(arm));
        assert_eq!(done.len(), n, "{arm}");
        assert!(done.iter().all(|t| t.1 == "done"), "{arm}: {done:?}");
    }
    // Each arm ran its part's config with its one change.
    let recorded = |path: &str| -> toml::Table {
        toml::from_str(&std::fs::read_to_string(dir.join("why").join(path)).unwrap()).unwrap()
    };
    let up = recorded("vertical-plane/vertical/runs/sac-torque-energy0.1-seed1/config.toml");
    assert_eq!(up["env"]["plane"].as_str(), Some("vertical"));
    assert_eq!(up["sac"]["variant"].as_str(), Some("crossq"));
    let twice = recorded("longer-budget/twice/runs/sac-torque-energy0.5-seed0/config.toml");
    assert_eq!(twice["train"]["steps"].as_integer(), Some(2 * 1200));
    let scale =
        recorded("continuity-scale/joint-scale/runs/sac-torque-continuity0.1-seed0/config.toml");
    assert_eq!(
        scale["env"]["joint_velocity_tolerance"].as_float(),
        Some(0.5)
    );
    assert_eq!(scale["sac"]["variant"].as_str(), Some("sac"));
    let model = recorded("planet-updates/ratio-0.5/runs/planet-torque-model-seed0/config.toml");
    assert_eq!(
        model["planet"]["train"]["update_to_data_ratio"].as_float(),
        Some(0.5)
    );
    let report = std::fs::read_to_string(dir.join("report.md")).unwrap();
    for section in [
        "## Why a claim fails here",
        "### both-reach",
        "| the energy agent beats the duration agent on the targets both reach (w = 0.1) | the paper's setting, targets both reach |",
        "- `why/vertical-plane/vertical`: armprior/model-free's config with `env.plane = \"vertical\"`, `env.torque_limits = [12.0, 5.0, 1.5]`, the baseline, energy, duration at w = 0.1: 6 of 6 trials done",
        "### baselines",
        "| the baseline is already at or past the human row | armprior's setting: velocity peaks |",
        "### longer-budget",
        "### continuity-scale",
        "### planet-updates",
        "| the decision-time continuity agent is not shown smoother than the model-free one (w = 0.1; the interval of decision-time - model-free holds 0 or lies above it) | armprior's setting |",
        "### top-speed",
        "- `why/top-speed/twice-torque`: armprior/model-free's config with `env.torque_limits = [12.0, 6.0, 2.0]`, the baseline, duration at w = 0.01, 0.1, 0.5: 8 of 8 trials done",
    ] {
        assert!(report.contains(section), "no {section:?} in:\n{report}");
    }
    // The export keeps each finished training run's final episodes; the copy rebuilds the
    // report with its experiments byte for byte.
    let copy = tmp.join("copy-with-experiments");
    armprior_ok(&[
        "reproduce",
        "--export",
        dir_arg,
        "--out",
        copy.to_str().unwrap(),
    ]);
    let runs = copy.join("why/both-reach/paper/runs");
    assert!(runs
        .join("sac-torque-energy0.1-seed0/episodes.csv")
        .is_file());
    assert!(!runs.join("sac-torque-energy0.1-seed0/policy.json").exists());
    assert_eq!(rebuilt(&copy), report);
}

/// The reproduction committed in docs/results/ rewrites its own report byte for byte: every
/// number in it comes from the files beside it, none from this build's defaults.
#[test]
fn the_committed_reproduction_rebuilds_its_report_byte_for_byte() {
    let committed = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(COMMITTED);
    let tmp = tempfile::tempdir().unwrap();
    let copy = tmp.path().join("copy");
    copy_tree(&committed, &copy);
    let again = rebuilt(&copy);
    let original = std::fs::read_to_string(committed.join("report.md")).unwrap();
    assert!(again == original, "the rebuilt report differs:\n{again}");
}

/// The committed reproduction (docs/results.md says how it was made).
const COMMITTED: &str = "docs/results/reproduce-quick";

/// A reproduction folder of the first layout (one setting, no `format`), as the half-budget
/// one committed before settings existed: refused with what it is, not misread.
#[test]
fn a_reproduction_of_the_old_layout_is_refused_naming_what_it_is() {
    let tmp = tempfile::tempdir().unwrap();
    let old = tmp.path().join("old");
    std::fs::create_dir_all(old.join("model-free")).unwrap();
    std::fs::write(
        old.join("reproduce.toml"),
        "quick = false\nseeds = [0, 1, 2]\n\n[bootstrap]\nresamples = 10000\nconfidence = 0.95\nseed = 0\n",
    )
    .unwrap();
    for flag in ["--report", "--resume"] {
        let out = Command::new(env!("CARGO_BIN_EXE_armprior"))
            .args(["reproduce", flag, old.to_str().unwrap()])
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{flag} read it");
        assert!(
            stderr.contains("a reproduction of an older armprior (format 1"),
            "{flag}: {stderr}"
        );
    }
    assert!(!old.join("report.md").exists());
}

/// A copy made without the trials' files (the old way of committing one) cannot be reported
/// on: refused, naming the first trial whose files are missing.
#[test]
fn a_copy_without_its_trials_files_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("r");
    armprior_ok(&[
        "reproduce",
        "--plan",
        "--quick",
        "--seeds",
        "1",
        "--setting",
        "armprior",
        "--out",
        dir.to_str().unwrap(),
    ]);
    let ledger = dir.join("armprior/model-free/trials.csv");
    let text = std::fs::read_to_string(&ledger).unwrap();
    std::fs::write(&ledger, text.replace(",pending,0,", ",done,1,")).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_armprior"))
        .args(["reproduce", "--report", dir.to_str().unwrap()])
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("armprior/model-free: 16 trials are done in trials.csv but their run folders hold no scorecard.json"),
        "{stderr}"
    );
}

#[test]
fn bad_reproduction_requests_are_refused_before_anything_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let refused = |args: &[&str], needle: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_armprior"))
            .args(args)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} ran");
        assert!(stderr.contains(needle), "{args:?}: {stderr}");
    };
    let out = tmp.path().join("r");
    let out_arg = out.to_str().unwrap();
    refused(
        &["reproduce", "--seeds", "0", "--out", out_arg],
        "--seeds 0",
    );
    refused(
        &[
            "reproduce",
            "--quick",
            "--confidence",
            "1.5",
            "--out",
            out_arg,
        ],
        "--confidence 1.5",
    );
    refused(
        &[
            "reproduce",
            "--quick",
            "--resamples",
            "10",
            "--out",
            out_arg,
        ],
        "at least 100 resamples",
    );
    refused(
        &["reproduce", "--quick", "--sac-steps", "0", "--out", out_arg],
        "train.steps",
    );
    refused(
        &["reproduce", "--quick", "--threads", "0", "--out", out_arg],
        "--threads 0",
    );
    refused(
        &[
            "reproduce",
            "--quick",
            "--cost-warmup",
            "1.5",
            "--out",
            out_arg,
        ],
        "sac.cost_warmup = 1.5",
    );
    assert!(!out.exists(), "a refused request made its folder");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("notes.txt"), "mine").unwrap();
    refused(&["reproduce", "--quick", "--out", out_arg], "is not empty");
    refused(&["reproduce", "--resume", out_arg], "holds no reproduction");
    refused(&["reproduce", "--report", out_arg], "holds no reproduction");
    assert_eq!(
        std::fs::read_to_string(out.join("notes.txt")).unwrap(),
        "mine"
    );
}

/// `reproduce` shared the cores out with no way to say otherwise, so two reproductions (or a
/// reproduction beside a sweep) on one machine oversubscribed it as two sweeps did; `--threads`
/// reaches every trial of both sweeps, and `--plan` writes them without running any.
#[test]
fn reproduce_threads_sets_every_trials_libtorch_threads_and_plan_runs_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let plan = |name: &str, flags: &str| -> std::path::PathBuf {
        let dir = tmp.path().join(name);
        let mut args = vec![
            "reproduce",
            "--plan",
            "--quick",
            "--seeds",
            "1",
            "--setting",
            "armprior",
        ];
        args.extend(flags.split_whitespace());
        args.extend(["--out", dir.to_str().unwrap()]);
        armprior_ok(&args);
        dir
    };
    // Each trial's (train.torch_threads, planet.train.threads, eval.workers), over both
    // sweeps.
    let threads = |dir: &std::path::Path| -> Vec<(i64, i64, i64)> {
        let mut found = Vec::new();
        for part in ["model-free", "model-based"] {
            for entry in std::fs::read_dir(dir.join("armprior").join(part).join("runs")).unwrap() {
                let text =
                    std::fs::read_to_string(entry.unwrap().path().join("trial.toml")).unwrap();
                let config: toml::Table = toml::from_str(&text).unwrap();
                found.push((
                    config["train"]["torch_threads"].as_integer().unwrap(),
                    config["planet"]["train"]["threads"].as_integer().unwrap(),
                    config["eval"]["workers"].as_integer().unwrap(),
                ));
            }
        }
        found
    };
    // SAC's trials spend their threads inside libtorch, PlaNet's on the training step's
    // shares of the batch (at most the quick preset's 8 sequences), each with one libtorch
    // thread.
    let expected = |n: i64| {
        // The model-free trials keep the default, which they do not read.
        let untouched = armprior_common::PlanetConfig::default().train.threads as i64;
        let mut all = vec![(n, untouched, n); 16];
        all.extend(vec![(1, n.min(8), n); 17]);
        all
    };

    let given = plan("given", "--parallel 1 --threads 3");
    // One seed: the baseline and five costs at three weights (16), PlaNet with its model (17).
    assert_eq!(threads(&given), expected(3));
    let mut ledgers = trials(&given.join("armprior/model-free"));
    ledgers.extend(trials(&given.join("armprior/model-based")));
    assert!(ledgers.iter().all(|t| t.1 == "pending"), "{ledgers:?}");
    assert!(
        !given.join("report.md").exists(),
        "a plan wrote a report of nothing"
    );

    // Without it, the cores shared out: at --parallel 1 every core.
    let cores = std::thread::available_parallelism().unwrap().get() as i64;
    let shared = plan("shared", "--parallel 1");
    assert_eq!(threads(&shared), expected(cores));
}
