//! The swarm backend: the sweep becomes a Docker stack (`docker stack deploy`, the compose
//! file format). Each running trial is one service in replicated-job mode, named
//! `trial-<index>` (its index in the sweep's trial list, passed explicitly: a task's slot is
//! not a reliable index), running the `armprior` image on the sweep folder, which is
//! bind-mounted at `/sweep` (on several nodes that folder must be a shared volume; see
//! docs/sweeps.md). Each service has its own compose file in `DIR/stack/`, deployed into the
//! stack once per attempt, because redeploying a job runs it again; the sweep's loop
//! ([`super::run`]) admits at most `parallel` at a time, so the concurrency limit is the
//! sweep's, and Swarm's scheduler places each job on a node. A finished job's output is copied
//! into its `trial.log` and its service removed. A router in the stack carries the trials'
//! scorecards to the live table. The jobs' states come from `docker stack ps`; done, retried
//! or failed is decided exactly as for local trials.

use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use anyhow::{bail, Context as _};

use armprior_bus as bus_keys;

use super::ledger::Ledger;
use super::run::{Ended, Executor, Launch, Sweep};
use super::spec::{SweepSpec, Trial};

/// Where the sweep folder is mounted in every trial's container.
const MOUNT: &str = "/sweep";

/// The stack's name: `armprior-<sweep name>`, in the characters a stack name may hold.
pub fn stack_name(dir: &Path) -> String {
    let name: String = super::live::sweep_name(dir)
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .collect();
    let mut stack = format!("armprior-{}", name.to_ascii_lowercase());
    stack.truncate(40);
    stack
}

fn quote(s: &str) -> String {
    serde_json::to_string(s).expect("a string serialises")
}

fn docker(args: &[&str]) -> anyhow::Result<String> {
    let out = Command::new("docker")
        .args(args)
        .output()
        .context("running docker (is Docker installed and on PATH?)")?;
    if !out.status.success() {
        bail!(
            "docker {} failed: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// Refuses to start without an active swarm manager or without the image.
pub fn preflight(image: &str) -> anyhow::Result<()> {
    let state = docker(&[
        "info",
        "--format",
        "{{.Swarm.LocalNodeState}} {{.Swarm.ControlAvailable}}",
    ])?;
    if state.trim() != "active true" {
        bail!(
            "the swarm backend needs this machine to be a swarm manager (docker reports \
             {:?}): run `docker swarm init`, or run the sweep on a manager",
            state.trim()
        );
    }
    if docker(&["image", "inspect", "--format", "{{.Id}}", image]).is_err() {
        bail!(
            "image {image} is not on this machine: build it with deploy/build-image.sh (and \
             load it on every node: docker save {image} | ssh NODE docker load)"
        );
    }
    Ok(())
}

/// The port of the stack's router inside the stack's network.
const ROUTER: &str = "tcp/router:7447";

/// The stack's router config: plain TCP, and an access-control list that lets anyone who
/// reaches the published port put and subscribe to scorecards, the learners' published
/// versions (what the live table checks scorecards against) and the sweep's table, and
/// nothing else. The trials' transitions and weights stay inside their own processes: no
/// one can subscribe to them through this router, nor put anything into a trial (no trial
/// subscribes to these keys).
fn router_config() -> String {
    let config = serde_json::json!({
        "mode": "router",
        "scouting": { "multicast": { "enabled": false }, "gossip": { "enabled": false } },
        "access_control": {
            "enabled": true,
            "default_permission": "deny",
            "rules": [{
                "id": "scorecards and the sweep table",
                "permission": "allow",
                "flows": ["ingress", "egress"],
                "messages": ["put", "declare_subscriber"],
                "key_exprs": [
                    bus_keys::EVERY_RUNS_SCORECARDS,
                    bus_keys::EVERY_RUNS_PUBLISHED,
                    "armprior-sweep/*/table",
                ],
            }],
            "subjects": [{ "id": "every tcp link", "link_protocols": ["tcp"] }],
            "policies": [{
                "rules": ["scorecards and the sweep table"],
                "subjects": ["every tcp link"],
            }],
        },
    });
    format!(
        "// Written by `armprior sweep --backend swarm`: the stack's router (the live table).\n{}\n",
        serde_json::to_string_pretty(&config).expect("JSON serialises")
    )
}

/// The `armprior` arguments of a trial inside its container.
fn container_arguments(trial: &Trial, resume: bool) -> Vec<String> {
    super::run::trial_arguments(trial, resume, &Path::new(MOUNT).join("runs"), Some(ROUTER))
}

struct Job {
    service: String,
    args: Vec<String>,
    attempt: u32,
}

struct Swarm {
    stack: String,
    image: String,
    /// The sweep folder, absolute (the bind mount's source).
    source: PathBuf,
    /// `DIR/stack/`: the stack's compose files, one per service.
    stack_dir: PathBuf,
    /// Trial id -> its service while it should run.
    jobs: BTreeMap<String, Job>,
    /// The host port the stack's router is published on (the live table connects there).
    router_port: u16,
    index: BTreeMap<String, usize>,
    stopping: bool,
}

impl Swarm {
    /// The compose file of one trial's job: the stack file `docker stack deploy` adds to
    /// the stack, leaving its other services as they are.
    fn trial_compose(&self, id: &str, job: &Job) -> String {
        let args: Vec<String> = job.args.iter().map(|a| quote(a)).collect();
        format!(
            "# Written by `armprior sweep --backend swarm`: trial {id}, attempt {attempt}.\n\
             version: \"3.9\"\nservices:\n  {service}:\n    image: {image}\n    \
             command: [{args}]\n    volumes:\n      - type: bind\n        source: {source}\n        \
             target: {MOUNT}\n    stop_grace_period: 60s\n    deploy:\n      \
             mode: replicated-job\n      replicas: 1\n      restart_policy:\n        \
             condition: none\n      labels:\n        armprior.trial: {id_quoted}\n        \
             armprior.attempt: \"{attempt}\"\n",
            service = job.service,
            image = quote(&self.image),
            args = args.join(", "),
            source = quote(&self.source.display().to_string()),
            id_quoted = quote(id),
            attempt = job.attempt,
        )
    }

    /// The compose file of the live table's router, on the manager this sweep runs on; the
    /// trials find it by its service name on the stack's network. `dnsrr`: the name resolves
    /// to the task's own address. Through the default virtual IP, connections failed here with
    /// "No route to host" (the VIP's IPVS routing does not work on every host).
    fn router_compose(&self) -> String {
        format!(
            "# Written by `armprior sweep --backend swarm`: the router of the live table.\n\
             version: \"3.9\"\nservices:\n  router:\n    image: {image}\n    command: \
             [\"router\", \"--listen\", \"tcp/0.0.0.0:7447\", \"--zenoh-config\", \
             \"{MOUNT}/live-router.json5\"]\n    volumes:\n      - type: bind\n        \
             source: {source}\n        target: {MOUNT}\n    ports:\n      - target: 7447\n        \
             published: {port}\n        protocol: tcp\n        mode: host\n    deploy:\n      \
             endpoint_mode: dnsrr\n      placement:\n        constraints: [node.role == manager]\n",
            image = quote(&self.image),
            source = quote(&self.source.display().to_string()),
            port = self.router_port,
        )
    }

    /// `docker stack deploy` of one compose file into the stack. Without `--prune`, the
    /// stack's other services are left alone: a redeploy of a replicated job runs it again,
    /// even unchanged (seen here with Docker 20.10: a new JobIteration, a second task), so
    /// each service is deployed once per attempt, from its own file.
    fn deploy(&self, name: &str, compose: &str) -> anyhow::Result<()> {
        std::fs::create_dir_all(&self.stack_dir)?;
        let file = self.stack_dir.join(format!("{name}.yml"));
        std::fs::write(&file, compose)?;
        let file = file.display().to_string();
        docker(&["stack", "deploy", "--detach=true", "-c", &file, &self.stack])?;
        Ok(())
    }

    fn remove(&self) -> anyhow::Result<()> {
        let stacks = docker(&["stack", "ls", "--format", "{{.Name}}"])?;
        if stacks.lines().any(|s| s == self.stack) {
            docker(&["stack", "rm", &self.stack])?;
        }
        Ok(())
    }

    /// The states of the stack's tasks, by service: the newest task of each.
    fn states(&self) -> anyhow::Result<BTreeMap<String, (String, String)>> {
        task_states(&self.stack)
    }
}

/// `service -> (current state, error)` of each service's newest task in `stack`.
fn task_states(stack: &str) -> anyhow::Result<BTreeMap<String, (String, String)>> {
    let stacks = docker(&["stack", "ls", "--format", "{{.Name}}"])?;
    if !stacks.lines().any(|s| s == stack) {
        return Ok(BTreeMap::new());
    }
    let out = docker(&[
        "stack",
        "ps",
        stack,
        "--no-trunc",
        "--format",
        "{{.Name}}\t{{.CurrentState}}\t{{.DesiredState}}\t{{.Error}}",
    ])?;
    let mut states = BTreeMap::new();
    // Newest first within a service: the first line seen for a service is its newest task.
    for line in out.lines() {
        let mut f = line.split('\t');
        let (Some(name), Some(current)) = (f.next(), f.next()) else {
            continue;
        };
        let error = f.nth(1).unwrap_or_default();
        let service = name
            .strip_prefix(&format!("{stack}_"))
            .unwrap_or(name)
            .split('.')
            .next()
            .unwrap_or_default()
            .to_owned();
        states
            .entry(service)
            .or_insert_with(|| (current.to_owned(), error.to_owned()));
    }
    Ok(states)
}

impl Executor for Swarm {
    fn start(&mut self, launch: &Launch) -> anyhow::Result<()> {
        let index = self.index[&launch.id];
        let job = Job {
            service: format!("trial-{index}"),
            args: launch.args.clone(),
            attempt: launch.attempt,
        };
        self.deploy(&job.service, &self.trial_compose(&launch.id, &job))?;
        self.jobs.insert(launch.id.clone(), job);
        Ok(())
    }

    fn poll(&mut self) -> Vec<(String, Ended)> {
        let states = match self.states() {
            Ok(s) => s,
            Err(e) => {
                tracing::warn!("reading the stack's state: {e:#}");
                return Vec::new();
            }
        };
        let mut ended = Vec::new();
        for (id, job) in &self.jobs {
            let state = states.get(&job.service);
            let outcome = match state.map(|(s, e)| (s.split_whitespace().next(), e)) {
                Some((Some("Complete"), _)) => Ended::Exited,
                Some((Some("Failed" | "Rejected"), error)) => Ended::Failed(format!(
                    "swarm task {}: {error}",
                    state.map_or("", |s| s.0.as_str())
                )),
                // Stopped by the sweep's own stop: the container got SIGTERM and checkpointed.
                Some((Some("Shutdown"), _)) | None if self.stopping => Ended::Exited,
                _ => continue,
            };
            ended.push((id.clone(), outcome));
        }
        for (id, outcome) in &mut ended {
            let job = &self.jobs[id.as_str()];
            let service = format!("{}_{}", self.stack, job.service);
            let log = self.source.join("runs").join(id.as_str()).join("trial.log");
            if let Ok(out) = Command::new("docker")
                .args(["service", "logs", "--raw", &service])
                .output()
            {
                if let Ok(mut file) = std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(&log)
                {
                    let _ = writeln!(file, "--- attempt {} on swarm ({service})", job.attempt);
                    let _ = file.write_all(&out.stdout);
                    let _ = file.write_all(&out.stderr);
                }
                let text = String::from_utf8_lossy(&out.stderr).into_owned()
                    + &String::from_utf8_lossy(&out.stdout);
                if let (Ended::Failed(reason), Some(line)) = (
                    &mut *outcome,
                    text.lines().rev().find(|l| l.starts_with("error:")),
                ) {
                    *reason = format!("{} ({reason})", line.trim());
                }
            }
        }
        for (id, _) in &ended {
            if let Some(job) = self.jobs.remove(id) {
                if !self.stopping {
                    let service = format!("{}_{}", self.stack, job.service);
                    if let Err(e) = docker(&["service", "rm", &service]) {
                        tracing::warn!("removing {service}: {e:#}");
                    }
                }
            }
        }
        ended
    }

    fn stop_all(&mut self) {
        self.stopping = true;
        // Removing the stack sends each container SIGTERM (then SIGKILL after its 60 s
        // grace): the trials checkpoint, and --resume continues them.
        if let Err(e) = self.remove() {
            tracing::warn!("removing the stack: {e:#}");
        }
    }

    fn running(&self) -> usize {
        self.jobs.len()
    }
}

/// Runs the sweep's pending trials as a Docker stack.
pub fn run(
    dir: &Path,
    spec: &SweepSpec,
    trials: Vec<Trial>,
    ledger: Ledger,
    before: &BTreeMap<String, u32>,
    stop: &AtomicBool,
) -> anyhow::Result<()> {
    preflight(&spec.image)?;
    let source = std::fs::canonicalize(dir)
        .with_context(|| format!("finding the absolute path of {}", dir.display()))?;
    let mut swarm = Swarm {
        stack: stack_name(dir),
        image: spec.image.clone(),
        stack_dir: source.join("stack"),
        source,
        jobs: BTreeMap::new(),
        index: trials
            .iter()
            .enumerate()
            .map(|(i, t)| (t.id.clone(), i))
            .collect(),
        stopping: false,
        router_port: std::net::TcpListener::bind("0.0.0.0:0")
            .and_then(|l| l.local_addr())
            .context("finding a free port for the stack's router")?
            .port(),
    };
    // A stack left by an earlier run of this sweep (killed before it cleaned up).
    swarm.remove()?;
    wait_until_gone(&swarm.stack)?;
    std::fs::write(swarm.source.join("live-router.json5"), router_config())?;
    swarm.deploy("router", &swarm.router_compose())?;
    // The router first: a trial's peer session that finds no router at its start does not
    // come back for it (seen here: "Scouting delay elapsed"), and its scorecards would miss
    // the live table.
    let deadline = Instant::now() + Duration::from_secs(120);
    while std::net::TcpStream::connect(("127.0.0.1", swarm.router_port)).is_err() {
        if Instant::now() > deadline {
            swarm.remove()?;
            bail!(
                "the stack's router did not come up on port {} within 120 s: see `docker \
                 service logs {}_router`",
                swarm.router_port,
                swarm.stack
            );
        }
        std::thread::sleep(Duration::from_millis(250));
    }
    let live = super::live::Live::through_router(
        dir,
        swarm.index.keys().cloned().collect(),
        format!("tcp/127.0.0.1:{}", swarm.router_port),
    )?;
    let arguments = container_arguments;
    let mut sweep = Sweep {
        dir,
        spec,
        trials,
        ledger,
        arguments: &arguments,
        before: before.clone(),
    };
    let result = sweep.run(&mut swarm, stop);
    live.stop();
    swarm.stopping = true;
    swarm.remove()?;
    wait_until_gone(&swarm.stack)?;
    result
}

/// Waits until no container of `stack` runs, so its trials have saved their checkpoints,
/// then removes the stopped ones: Docker 20.10 leaves a finished job's container behind when
/// its service is removed (seen here), and a sweep should leave nothing.
fn wait_until_gone(stack: &str) -> anyhow::Result<()> {
    let filter = format!("label=com.docker.stack.namespace={stack}");
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let running = docker(&["ps", "-q", "--filter", &filter])?;
        let networks = docker(&["network", "ls", "-q", "--filter", &filter])?;
        if running.trim().is_empty() && networks.trim().is_empty() {
            break;
        }
        if Instant::now() > deadline {
            bail!("the stack {stack} still has running containers 120 s after its removal");
        }
        std::thread::sleep(Duration::from_millis(500));
    }
    let stopped = docker(&["ps", "-aq", "--filter", &filter])?;
    let ids: Vec<&str> = stopped.split_whitespace().collect();
    if !ids.is_empty() {
        let mut args = vec!["rm"];
        args.extend(ids);
        docker(&args)?;
    }
    Ok(())
}

/// `trial id -> state` of the sweep's swarm jobs, for `--status`; empty when Docker or the
/// stack is not there.
pub fn service_states(dir: &Path, spec: &SweepSpec) -> BTreeMap<String, String> {
    let Ok(trials) = spec.trials() else {
        return BTreeMap::new();
    };
    let Ok(states) = task_states(&stack_name(dir)) else {
        return BTreeMap::new();
    };
    trials
        .iter()
        .enumerate()
        .filter_map(|(i, t)| {
            let (state, error) = states.get(&format!("trial-{i}"))?;
            Some((
                t.id.clone(),
                if error.is_empty() {
                    state.clone()
                } else {
                    format!("{state}: {error}")
                },
            ))
        })
        .collect()
}
