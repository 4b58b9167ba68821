//! The sweep's live table. The sweep opens a Zenoh peer session listening on a loopback port;
//! every local trial connects to it (`armprior train --connect`), so the scorecards each
//! trial's evaluator publishes (`armprior/<trial>/scorecards/*`) reach it. It keeps each
//! trial's latest, refuses (and counts) scorecards that do not parse or come from a run that
//! is not one of its trials, and publishes the table on `armprior-sweep/<name>/table` every
//! second it changes. `DIR/live.json` says where to connect while the sweep runs. On the
//! swarm backend the trials connect to a router in the stack instead, and the sweep reads
//! the table's scorecards through it ([`Live::through_router`]).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use armprior_bus::{self as bus, BusOptions, Mode, ScorecardMessage, SweepTable, SweepTrialStatus};
use armprior_common::METRIC_NAMES;
use serde::{Deserialize, Serialize};

/// `DIR/live.json`.
#[derive(Debug, Serialize, Deserialize)]
pub struct LiveFile {
    pub endpoint: String,
    pub key: String,
}

pub struct Live {
    endpoint: String,
    file: PathBuf,
    stop: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

/// The sweep's name on the bus: its folder's name, as one key chunk.
pub fn sweep_name(dir: &Path) -> String {
    let name = std::fs::canonicalize(dir)
        .ok()
        .and_then(|d| d.file_name().map(|n| n.to_string_lossy().into_owned()))
        .unwrap_or_else(|| "sweep".into());
    let mut name: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .collect();
    name.truncate(64);
    name
}

impl Live {
    /// Opens a peer session listening on a free loopback port (local trials connect to it)
    /// and starts collecting the scorecards of the trials in `ids`.
    pub fn start(dir: &Path, ids: Vec<String>) -> anyhow::Result<Self> {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .context("finding a free loopback port for the live table")?
            .port();
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let session = BusOptions {
            mode: Mode::Peer,
            listen: vec![endpoint.clone()],
            connect: Vec::new(),
            config_file: None,
        }
        .open()?;
        Self::collect(dir, ids, endpoint, Some(session))
    }

    /// Opens a peer session listening on `listen` (the slurm backend's: every interface, so
    /// compute nodes reach it) whose trials connect to `advertised`, and collects their
    /// scorecards.
    pub fn listen(
        dir: &Path,
        ids: Vec<String>,
        listen: String,
        advertised: String,
    ) -> anyhow::Result<Self> {
        let session = BusOptions {
            mode: Mode::Peer,
            listen: vec![listen],
            connect: Vec::new(),
            config_file: None,
        }
        .open()?;
        Self::collect(dir, ids, advertised, Some(session))
    }

    /// Collects the scorecards from the router at `endpoint` (the swarm stack's, which its
    /// trials connect to), connecting as a client once it is up.
    pub fn through_router(dir: &Path, ids: Vec<String>, endpoint: String) -> anyhow::Result<Self> {
        Self::collect(dir, ids, endpoint, None)
    }

    fn collect(
        dir: &Path,
        ids: Vec<String>,
        endpoint: String,
        session: Option<bus::Session>,
    ) -> anyhow::Result<Self> {
        let name = sweep_name(dir);
        let key = bus::sweep_table(&name)?;
        let file = dir.join("live.json");
        let live_file = serde_json::to_string_pretty(&LiveFile {
            endpoint: endpoint.clone(),
            key: key.clone(),
        })?;
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let stop = Arc::clone(&stop);
            let endpoint = endpoint.clone();
            let written = file.clone();
            std::thread::spawn(move || {
                // The router of a swarm stack comes up after the sweep: retry until it does.
                let session = session.or_else(|| loop {
                    if stop.load(Ordering::Relaxed) {
                        return None;
                    }
                    match BusOptions::client(&endpoint).open() {
                        Ok(session) => return Some(session),
                        Err(_) => std::thread::sleep(Duration::from_secs(1)),
                    }
                });
                let Some(session) = session else { return };
                // Written once there is a session to read the table from, so a watcher that
                // finds the file can connect.
                if let Err(e) = std::fs::write(&written, live_file) {
                    tracing::warn!("writing {}: {e}", written.display());
                }
                if let Err(e) = serve(&session, &key, Table::new(name, ids), &stop) {
                    tracing::warn!("the live table stopped: {e}");
                }
                bus::close(&session);
            })
        };
        Ok(Self {
            endpoint,
            file,
            stop,
            thread: Some(thread),
        })
    }

    pub fn endpoint(&self) -> &str {
        &self.endpoint
    }

    pub fn stop(mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
        let _ = std::fs::remove_file(&self.file);
    }
}

/// Takes scorecards and publishes the table until `stop`: at most every second while it
/// changes, at least every 5 s, and once at the end.
fn serve(
    session: &bus::Session,
    key: &str,
    mut table: Table,
    stop: &AtomicBool,
) -> bus::Result<()> {
    let cards = bus::subscribe(session, bus::EVERY_RUNS_SCORECARDS, 256)?;
    let announced = bus::subscribe(session, bus::EVERY_RUNS_PUBLISHED, 256)?;
    let mut published = Instant::now() - Duration::from_secs(10);
    let mut dirty = true;
    while !stop.load(Ordering::Relaxed) {
        while let Some((key, bytes)) = announced.try_recv() {
            dirty |= table.take_published(&key, &bytes);
        }
        if let Some((key, bytes)) = cards.recv_timeout(Duration::from_millis(200)) {
            dirty |= table.take(&key, &bytes);
        }
        if dirty && published.elapsed() >= Duration::from_secs(1)
            || published.elapsed() >= Duration::from_secs(5)
        {
            bus::put_json(session, key, &table.message());
            published = Instant::now();
            dirty = false;
        }
    }
    bus::put_json(session, key, &table.message());
    Ok(())
}

/// The live table's state. A trial's scorecard is shown only for a version its learner
/// published (`armprior/<trial>/learner/published`); one for a version not published yet
/// waits (at most [`Table::PENDING`]), and one for a version that was not is refused.
pub struct Table {
    name: String,
    trials: Vec<SweepTrialStatus>,
    rejected: u64,
    ledgers: BTreeMap<String, bus::Ledger>,
    pending: Vec<ScorecardMessage>,
}

impl Table {
    pub fn new(name: String, ids: Vec<String>) -> Self {
        Self {
            ledgers: ids
                .iter()
                .map(|id| (id.clone(), bus::Ledger::default()))
                .collect(),
            name,
            trials: ids
                .into_iter()
                .map(|id| SweepTrialStatus {
                    id,
                    seen: false,
                    policy_version: 0,
                    env_steps: 0,
                    success_rate: 0.0,
                    last: false,
                    metrics: BTreeMap::new(),
                })
                .collect(),
            rejected: 0,
            pending: Vec::new(),
        }
    }

    /// Scorecards held for a version not published yet.
    const PENDING: usize = 256;

    /// Takes one published-versions message of a trial's learner off the bus, and the
    /// scorecards it confirms; whether the table changed.
    pub fn take_published(&mut self, key: &str, bytes: &[u8]) -> bool {
        let run = key.split('/').nth(1).unwrap_or_default();
        let (Some(ledger), Ok(message)) = (
            self.ledgers.get_mut(run),
            bus::decode::<bus::PublishedVersions>(bytes),
        ) else {
            tracing::debug!(%key, "refused a published-versions message for the live table");
            return false;
        };
        ledger.record_all(&message);
        let mut changed = false;
        for card in std::mem::take(&mut self.pending) {
            changed |= self.judge(card);
        }
        changed
    }

    /// Takes one scorecard off the bus; whether the table changed.
    pub fn take(&mut self, key: &str, bytes: &[u8]) -> bool {
        let run = key.split('/').nth(1).unwrap_or_default();
        let card = ScorecardMessage::from_json(bytes)
            .filter(|c| c.run == run && self.trials.iter().any(|t| t.id == run));
        let Some(card) = card else {
            self.rejected += 1;
            tracing::debug!(%key, "refused a scorecard for the live table");
            return false;
        };
        self.judge(card)
    }

    /// Shows `card` if its trial's learner published its version, holds it if that may still
    /// come, refuses it otherwise; whether the table changed.
    fn judge(&mut self, card: ScorecardMessage) -> bool {
        let ledger = self.ledgers.entry(card.run.clone()).or_default();
        match ledger.judge(&card) {
            bus::Verdict::Published => self.show(card),
            bus::Verdict::NotYet => {
                self.pending.push(card);
                if self.pending.len() > Self::PENDING {
                    self.pending.remove(0);
                    self.rejected += 1;
                }
                false
            }
            bus::Verdict::BeforeJoining | bus::Verdict::NotPublished(_) => {
                tracing::debug!(run = %card.run, version = card.policy_version,
                    "refused a scorecard of a version its learner did not publish");
                self.rejected += 1;
                false
            }
        }
    }

    fn show(&mut self, card: ScorecardMessage) -> bool {
        let Some(trial) = self.trials.iter_mut().find(|t| t.id == card.run) else {
            return false;
        };
        // Decision-time scorecards of an evaluator are not the trial's own.
        if card.scored_with_planner_costs() {
            return false;
        }
        if trial.seen && card.env_steps < trial.env_steps {
            return false;
        }
        let row = card.scorecard.scored_row();
        trial.seen = true;
        trial.policy_version = card.policy_version;
        trial.env_steps = card.env_steps;
        trial.success_rate = card.success_rate;
        trial.last = card.last;
        trial.metrics = row
            .map(|r| {
                METRIC_NAMES
                    .iter()
                    .zip(r.metrics.0)
                    .filter_map(|(n, s)| Some(((*n).to_owned(), s?.mean)))
                    .filter(|(_, v)| v.is_finite())
                    .collect()
            })
            .unwrap_or_default();
        true
    }

    pub fn message(&self) -> SweepTable {
        SweepTable {
            schema: bus::JSON_SCHEMA,
            sweep: self.name.clone(),
            trials: self.trials.clone(),
            rejected: self.rejected,
            markdown: self.markdown(),
        }
    }

    fn markdown(&self) -> String {
        const SHOWN: [&str; 4] = [
            "normalised_duration",
            "distance_to_direct_path",
            "velocity_peaks",
            "control_mean",
        ];
        let mut md = String::from("| trial | env steps | success | final |");
        for m in SHOWN {
            let _ = write!(md, " {m} |");
        }
        md.push_str("\n|---|---:|---:|---|");
        md.push_str(&"---:|".repeat(SHOWN.len()));
        md.push('\n');
        for t in &self.trials {
            if !t.seen {
                let _ = writeln!(md, "| {} | - | - | |{}", t.id, " - |".repeat(SHOWN.len()));
                continue;
            }
            let _ = write!(
                md,
                "| {} | {} | {:.0}% | {} |",
                t.id,
                t.env_steps,
                100.0 * t.success_rate,
                if t.last { "yes" } else { "" }
            );
            for m in SHOWN {
                match t.metrics.get(m) {
                    Some(v) => {
                        let _ = write!(md, " {v:.3} |");
                    }
                    None => md.push_str(" - |"),
                }
            }
            md.push('\n');
        }
        let _ = writeln!(md, "\n{} scorecards refused", self.rejected);
        md
    }
}

/// `armprior watch --sweep DIR`: prints the sweep's live table each time it changes.
pub fn watch(dir: &Path, until_done: bool, stop: &AtomicBool) -> anyhow::Result<()> {
    let path = dir.join("live.json");
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!(
            "{} not found: is the sweep in {} running? (`armprior sweep --status {1}` shows \
             a stopped one)",
            path.display(),
            dir.display()
        )
    })?;
    let live: LiveFile =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))?;
    let session = BusOptions::client(&live.endpoint)
        .open()
        .with_context(|| format!("is the sweep listening on {}?", live.endpoint))?;
    let inbox = bus::subscribe(&session, &live.key, 16)?;
    eprintln!(
        "watching {} on {} (Ctrl-C to stop)",
        live.key, live.endpoint
    );
    let mut shown = String::new();
    while !stop.load(Ordering::Relaxed) {
        let Some((_, bytes)) = inbox.recv_timeout(Duration::from_millis(200)) else {
            continue;
        };
        let Ok(table) = serde_json::from_slice::<SweepTable>(&bytes) else {
            eprintln!("(a message on {} that is not a sweep table)", live.key);
            continue;
        };
        if table.markdown != shown {
            println!("{}", table.markdown);
            shown = table.markdown;
        }
        if until_done && table.trials.iter().all(|t| t.last) {
            break;
        }
    }
    bus::close(&session);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn card(run: &str, steps: u64, success: f64) -> Vec<u8> {
        serde_json::to_vec(&serde_json::json!({
            "schema": bus::JSON_SCHEMA, "run": run, "policy_version": steps / 10,
            "env_steps": steps, "last": false, "planner_costs": "none",
            "success_rate": success, "scorecard": {"rows": []}
        }))
        .unwrap()
    }

    /// A learner's published-versions message naming (steps / 10, steps) for each of `steps`.
    fn published(steps: &[u64]) -> Vec<u8> {
        let mut message = bus::PublishedVersions::default();
        for &s in steps {
            message.push(bus::PublishedVersion {
                version: s / 10,
                env_steps: s,
                last: false,
            });
        }
        bus::encode(&message)
    }

    #[test]
    fn the_live_table_keeps_each_trials_latest_and_counts_what_it_refuses() {
        let mut t = Table::new("s".into(), vec!["a".into(), "b".into()]);
        assert!(!t.take_published("armprior/a/learner/published", &published(&[1000])));
        assert!(t.take("armprior/a/scorecards/100", &card("a", 1000, 0.5)));
        // A scorecard that comes before its version's message waits for it.
        assert!(!t.take("armprior/a/scorecards/200", &card("a", 2000, 0.75)));
        assert!(t.take_published("armprior/a/learner/published", &published(&[1000, 2000])));
        // An older one arriving late does not overwrite the newer.
        assert!(!t.take("armprior/a/scorecards/100", &card("a", 1000, 0.5)));
        // Refused: a run that is not a trial, a card naming another run than its key, a
        // success rate that is not a rate, bytes that are not a scorecard, and a version
        // between two the learner published that it never published (a forged card).
        assert!(!t.take("armprior/x/scorecards/1", &card("x", 10, 0.1)));
        assert!(!t.take("armprior/b/scorecards/1", &card("a", 10, 0.1)));
        assert!(!t.take("armprior/b/scorecards/1", &card("b", 10, 1.5)));
        assert!(!t.take("armprior/b/scorecards/1", b"\xff not json"));
        assert!(!t.take("armprior/a/scorecards/150", &card("a", 1500, 1.0)));
        let m = t.message();
        assert_eq!(m.rejected, 5);
        assert_eq!(
            (m.trials[0].env_steps, m.trials[0].success_rate),
            (2000, 0.75)
        );
        assert!(!m.trials[1].seen);
        assert!(m.markdown.contains("| a | 2000 | 75% |"), "{}", m.markdown);
    }
}
