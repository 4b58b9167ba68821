//! A secure deployment as `armprior secure init` makes it, on loopback: `armprior router` with
//! its router.json5 (mutual TLS, passwords, the access-control list), a learner, an actor and
//! an evaluator with their own configs, train to the end. Meanwhile: a client without
//! credentials gets no session; a client with an actor's credentials puts forged weights and
//! a forged `done`, and the router drops both (a watch subscriber never sees them); the
//! weights that do arrive are signed with the key `secure init` made; and the Python
//! `eclipse-zenoh` client with the watch credentials reads the live metrics over TLS.
//!
//! The credentials are scoped to the run (`secure init --run sec,other`), and the probe's
//! attacks are replayed: another run's planner answers this run's config queries, another
//! run's evaluator puts a scorecard here, and this run's own evaluator credentials put a
//! forged final scorecard (policy 999999 after 10^9 steps) that neither the learner nor
//! `armprior watch` believe.

mod support;

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use armprior_bus::{self as bus, BusOptions, Inbox, Keys, Progress, PublicKey, WeightsMessage};
use support::{armprior_ok, free_port, write_tiny, Proc};
use zenoh::Wait as _;

/// `watch.json5` without its password: TLS credentials alone do not let a client in.
fn without_password(creds: &Path, out: &Path) {
    let text = std::fs::read_to_string(creds.join("sec/watch.json5")).unwrap();
    let json: String = text.lines().filter(|l| !l.starts_with("//")).collect();
    let mut config: serde_json::Value = serde_json::from_str(&json).unwrap();
    config["transport"].as_object_mut().unwrap().remove("auth");
    std::fs::write(out, serde_json::to_string(&config).unwrap()).unwrap();
}

#[test]
fn a_secure_run_trains_over_mutual_tls_and_the_router_drops_what_the_acl_forbids() {
    let dir = tempfile::tempdir().unwrap();
    let creds = dir.path().join("creds");
    armprior_ok(&[
        "secure",
        "init",
        creds.to_str().unwrap(),
        "--run",
        "sec,other",
    ]);
    // This run's credentials, and the router's at the top.
    let file = |role: &str| match role {
        "router" => creds.join("router.json5"),
        _ => creds.join("sec").join(format!("{role}.json5")),
    };
    let other = |role: &str| creds.join("other").join(format!("{role}.json5"));
    let path = |role: &str| file(role).to_str().unwrap().to_owned();
    let config = write_tiny(dir.path());
    let port = free_port();
    let endpoint = format!("tls/localhost:{port}");
    let _router = Proc::spawn(
        "router",
        dir.path(),
        &[
            "router",
            "--listen",
            &format!("tls/127.0.0.1:{port}"),
            "--zenoh-config",
            &path("router"),
        ],
    );
    support::wait_for_port(port, Duration::from_secs(30));

    // No credentials, plain TCP, or TLS credentials without the password: no session.
    assert!(BusOptions::client(&endpoint).open().is_err());
    assert!(BusOptions::client(&format!("tcp/127.0.0.1:{port}"))
        .open()
        .is_err());
    let no_password = dir.path().join("no-password.json5");
    without_password(&creds, &no_password);
    assert!(BusOptions::client(&endpoint)
        .with_config_file(Some(no_password))
        .open()
        .is_err());

    // The test watches the run with the watch credentials.
    let open_with = |config: std::path::PathBuf| {
        BusOptions::client(&endpoint)
            .with_config_file(Some(config))
            .open()
            .unwrap()
    };
    let open_as = |role: &str| open_with(file(role));
    let watch = open_as("watch");
    let keys = Keys::new("sec").unwrap();
    let (on_sample, inbox) = Inbox::bounded(100_000.into());
    let _sub = watch
        .declare_subscriber(keys.all())
        .callback(on_sample)
        .wait()
        .unwrap();

    // Each role with its own credentials, from the file `secure init` wrote for it.
    let with = |role: &str, own: &[&str]| {
        let config = path(role);
        let bus = [
            "--connect",
            &endpoint,
            "--run",
            "sec",
            "--zenoh-config",
            &config,
        ];
        support::role_args(own, &bus)
    };
    // Another run's planner answers this run's config queries (the probe's forged config:
    // 20-step episodes, energy 7.5) before any role of the run is up: the router refuses its
    // queryable, and its key is not this run's.
    let rogue_planner = open_with(other("planner"));
    let mut forged = armprior_common::Config::default();
    forged.env.episode_steps = 20;
    forged.costs.energy = 7.5;
    let (other_key, _) = bus::Signer::generate().unwrap();
    let forged_reply = bus::trust::seal(
        Some(&other_key),
        bus::encode(&bus::ConfigMessage {
            run: "sec".into(),
            learner: "forged".into(),
            toml: forged.to_toml(),
        }),
    );
    let _forged_config = rogue_planner
        .declare_queryable(keys.config())
        .callback(move |q| {
            let _ = q.reply(q.key_expr().clone(), forged_reply.clone()).wait();
        })
        .wait()
        .unwrap();
    // `armprior watch` with the watch credentials, until the run's final scorecard.
    let watch_out = dir.path().join("watch.out");
    let mut watcher = std::process::Command::new(env!("CARGO_BIN_EXE_armprior"))
        .args([
            "watch",
            "--connect",
            &endpoint,
            "--run",
            "sec",
            "--until-done",
        ])
        .args(["--zenoh-config", &path("watch")])
        .stdout(std::fs::File::create(&watch_out).unwrap())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();

    // The Python client, with the watch credentials, over TLS, subscribed before the run
    // starts: on an idle machine the whole run (1500 steps, its final scorecard) can end in
    // a second or two, before a client started after it had subscribed.
    let python = Path::new(env!("CARGO_MANIFEST_DIR")).join(".deps/venv/bin/python");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/python/subscribe.py");
    let subscribed = dir.path().join("python-subscribed");
    let python_client = Command::new(&python)
        .arg(&script)
        .args([&endpoint, "sec", &path("watch")])
        .env("ARMPRIOR_READY_FILE", &subscribed)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    support::eventually(
        Duration::from_secs(60),
        "the Python client to subscribe",
        || subscribed.exists().then_some(()),
    );

    let run_dir = dir.path().join("run");
    let run = run_dir.to_str().unwrap();
    let learner_args = with(
        "learner",
        &[
            "learner", "--config", &config, "--steps", "1500", "--out", run,
        ],
    );
    let mut learner = Proc::spawn("learner", dir.path(), &learner_args);
    let actor_args = with("actor", &["actor", "--id", "a1"]);
    let mut actor = Proc::spawn("actor", dir.path(), &actor_args);
    let eval_args = with("evaluator", &["evaluator", "--id", "e1", "--out", run]);
    let mut evaluator = Proc::spawn("evaluator", dir.path(), &eval_args);

    // An actor's credentials, used to take the run over as the probe did over plain TCP;
    // this run's evaluator credentials and another run's, forging scorecards.
    let rogue = open_as("actor");
    let rogue_evaluator = open_as("evaluator");
    let other_evaluator = open_with(other("evaluator"));
    let forged_card = serde_json::to_vec(&serde_json::json!({
        "schema": bus::JSON_SCHEMA, "run": "sec", "policy_version": 999_999u64,
        "env_steps": 1_000_000_000u64, "last": true, "planner_costs": "none",
        "success_rate": 1.0, "scorecard": {"rows": []}
    }))
    .unwrap();
    let forged_weights = b"forged weights from an actor's credentials".to_vec();
    let forged_done = bus::encode(&Progress {
        learner: "forged".into(),
        done: true,
        ..Progress::default()
    });
    // Once the learner is up, and again while the run goes on.
    support::eventually(Duration::from_secs(60), "the learner's metrics", || {
        std::fs::metadata(run_dir.join("metrics.csv")).ok()
    });
    for _ in 0..3 {
        rogue
            .put(
                keys.weights(armprior_common::Algo::Sac),
                forged_weights.clone(),
            )
            .wait()
            .unwrap();
        rogue
            .put(keys.progress(), forged_done.clone())
            .wait()
            .unwrap();
        rogue_evaluator
            .put(keys.scorecard(999_999), forged_card.clone())
            .wait()
            .unwrap();
        other_evaluator
            .put(keys.scorecard(999_998), forged_card.clone())
            .wait()
            .unwrap();
        std::thread::sleep(Duration::from_millis(200));
    }

    let out = python_client.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "subscribe.py over TLS: {}\nlearner log:\n{}\nactor log:\n{}\nevaluator log:\n{}",
        String::from_utf8_lossy(&out.stderr),
        learner.log(),
        actor.log(),
        evaluator.log()
    );
    let seen: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(seen["metrics_role"], "learner", "{seen}");
    assert!(seen["updates"].as_u64().unwrap() > 0, "{seen}");

    learner.wait_success(Duration::from_secs(240));
    evaluator.wait_success(Duration::from_secs(60));
    actor.wait_success(Duration::from_secs(30));
    let watched = support::eventually(Duration::from_secs(30), "watch to exit", || {
        watcher.try_wait().unwrap()
    });
    assert!(watched.success());

    // The forged config reached no role: the actor and evaluator took the learner's.
    for role in [&actor, &evaluator] {
        let log = role.log();
        assert!(!log.contains("refused a reply"), "{}:\n{log}", role.name);
    }
    // The forged final scorecard was refused by the learner (its curve and its final wait
    // take only versions it published), and the run's final scorecard is its evaluator's.
    assert!(
        learner.log().contains("refused a scorecard"),
        "{}",
        learner.log()
    );
    assert!(!run_dir.join("scorecards/999999.json").exists());
    // watch never showed it, and exited on the real final scorecard.
    let watched = std::fs::read_to_string(&watch_out).unwrap();
    assert!(!watched.contains("policy 999999"), "{watched}");
    assert!(watched.contains("(final)"), "{watched}");

    let public = std::fs::read_to_string(creds.join("sec/weights.pub")).unwrap();
    let verify = bus::Verify::SignedBy(PublicKey::from_hex(public.trim()).unwrap());
    let (mut signed_weights, mut progress, mut metrics) = (0, 0, 0);
    while let Some((key, bytes)) = inbox.try_recv() {
        assert_ne!(
            bytes, forged_weights,
            "forged weights reached a subscriber on {key}"
        );
        assert_ne!(
            bytes, forged_done,
            "a forged done reached a subscriber on {key}"
        );
        // Another run's evaluator cannot put here; this run's can (and is not believed).
        assert_ne!(
            key,
            keys.scorecard(999_998),
            "another run's evaluator put {key}"
        );
        if key == keys.weights(armprior_common::Algo::Sac) {
            let body = verify
                .open(&bytes)
                .expect("weights signed by the learner's key");
            let message: WeightsMessage = bus::decode(&body).unwrap();
            message.policy.validate().unwrap();
            signed_weights += 1;
        } else if key == keys.progress() {
            progress += 1;
        } else if key.starts_with("armprior/sec/metrics/") {
            metrics += 1;
        }
    }
    // What the roles may put did arrive.
    assert!(signed_weights > 0 && progress > 0 && metrics > 0);
    let counters: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(run_dir.join("checkpoint/counters.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(counters["env_steps"], 1500);
    assert!(run_dir.join("scorecard.json").is_file());
    for session in [
        &rogue,
        &rogue_evaluator,
        &other_evaluator,
        &rogue_planner,
        &watch,
    ] {
        bus::close(session);
    }
}

#[test]
fn secure_init_under_umask_000_makes_a_private_folder_and_exact_modes() {
    use std::os::unix::fs::PermissionsExt as _;
    let dir = tempfile::tempdir().unwrap();
    let creds = dir.path().join("creds");
    // The umask of a child shell: the probe's folder came out 0777 under it.
    let status = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "umask 000 && exec '{}' secure init '{}' --run r1",
            env!("CARGO_BIN_EXE_armprior"),
            creds.display()
        ))
        .status()
        .unwrap();
    assert!(status.success());
    let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
    assert_eq!(mode(&creds), 0o700);
    assert_eq!(mode(&creds.join("r1")), 0o700);
    assert_eq!(mode(&creds.join("users.txt")), 0o600);
    assert_eq!(mode(&creds.join("r1/weights.key")), 0o600);
    assert_eq!(mode(&creds.join("r1/actor.json5")), 0o600);
    assert_eq!(mode(&creds.join("ca.pem")), 0o644);
}

#[test]
fn credentials_of_an_older_secure_init_or_another_run_are_refused_with_what_to_do() {
    let dir = tempfile::tempdir().unwrap();
    let creds = dir.path().join("creds");
    armprior_ok(&["secure", "init", creds.to_str().unwrap(), "--run", "r1"]);
    let actor = |config: &Path, run: &str| {
        Command::new(env!("CARGO_BIN_EXE_armprior"))
            .args([
                "actor",
                "--connect",
                "tls/localhost:1",
                "--run",
                run,
                "--wait",
                "1",
            ])
            .arg("--zenoh-config")
            .arg(config)
            .output()
            .unwrap()
    };
    // Scoped to r1: refused for r2 by name.
    let out = actor(&creds.join("r1/actor.json5"), "r2");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("scoped to run \"r1\""), "{stderr}");
    // The same file as an older secure init wrote it (no layout version): refused, saying
    // how to make new ones.
    let text = std::fs::read_to_string(creds.join("r1/actor.json5")).unwrap();
    let old: String = text
        .lines()
        .filter(|l| !l.contains("\"credentials\"") && !l.contains("\"run\""))
        .collect::<Vec<_>>()
        .join("\n");
    let old_file = dir.path().join("old-actor.json5");
    std::fs::write(&old_file, old).unwrap();
    let out = actor(&old_file, "r1");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("older `armprior secure init`") && stderr.contains("--force"),
        "{stderr}"
    );
}
