//! Slurm's own commands, run as a user would run them: `sbatch`, `squeue`, `scontrol` and
//! `scancel` from PATH, talking to whatever cluster they are configured for (`SLURM_CONF` and
//! the rest of the environment pass through untouched).

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use anyhow::{bail, Context as _};

/// Runs one Slurm command and returns its stdout.
fn slurm(program: &str, args: &[&str]) -> anyhow::Result<String> {
    let out = Command::new(program).args(args).output().map_err(|e| {
        if e.kind() == std::io::ErrorKind::NotFound {
            anyhow::anyhow!(
                "{program} is not on PATH: the slurm backend runs where Slurm's commands do \
                 (a login node of the cluster)"
            )
        } else {
            anyhow::anyhow!("running {program}: {e}")
        }
    })?;
    if !out.status.success() {
        bail!(
            "{program} {} failed ({}): {}",
            args.join(" "),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// Refuses to start when Slurm's commands are missing or no controller answers.
pub fn preflight() -> anyhow::Result<()> {
    slurm("sinfo", &["-h", "-o", "%P"])
        .map(|_| ())
        .context("asking the Slurm controller for its partitions (is the cluster up?)")
}

/// Submits a batch script; returns the job id sbatch gives (the array's job id).
pub fn submit(script: &Path) -> anyhow::Result<String> {
    let path = script.display().to_string();
    let out = slurm("sbatch", &["--parsable", &path])?;
    // `--parsable`: "JOBID" or "JOBID;CLUSTER".
    let id = out.trim().split(';').next().unwrap_or_default().to_owned();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        bail!("sbatch {path} answered {out:?}, not a job id");
    }
    Ok(id)
}

/// One array task in the queue.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Queued {
    /// Its state as squeue names it: PENDING, RUNNING, REQUEUED, COMPLETING, ...
    pub state: String,
    /// Why it waits, when it does (squeue's reason: Priority, Dependency, BeginTime, ...).
    pub reason: String,
    /// The job's comment (the backend's `armprior-<token>-<n>`).
    pub comment: String,
}

impl Queued {
    /// `JOB_TASK STATE (reason)`, the reason left out when squeue gives none.
    pub fn describe(&self, job: &str, task: usize) -> String {
        if self.reason.is_empty() || self.reason == "None" {
            format!("{job}_{task} {}", self.state)
        } else {
            format!("{job}_{task} {} ({})", self.state, self.reason)
        }
    }
}

/// The queued and running tasks of the jobs named `name`, by (array job id, task index).
/// Jobs that ended are not listed: the controller forgets them after `MinJobAge` (300 s by
/// default) and, without an accounting database, nothing remembers them after that.
pub fn queue(name: &str) -> anyhow::Result<BTreeMap<(String, usize), Queued>> {
    let name_arg = format!("--name={name}");
    let out = slurm("squeue", &["-h", "-r", &name_arg, "-o", "%F|%K|%T|%r|%k"])?;
    Ok(parse_queue(&out))
}

/// squeue's `%F|%K|%T|%r|%k` lines: array job id, task index, state, reason, comment.
pub fn parse_queue(out: &str) -> BTreeMap<(String, usize), Queued> {
    let mut tasks = BTreeMap::new();
    for line in out.lines() {
        let fields: Vec<&str> = line.trim().splitn(5, '|').collect();
        let [job, task, state, reason, comment] = fields.as_slice() else {
            continue;
        };
        let Ok(task) = task.parse::<usize>() else {
            continue;
        };
        tasks.insert(
            ((*job).to_owned(), task),
            Queued {
                state: (*state).to_owned(),
                reason: (*reason).to_owned(),
                comment: (*comment).to_owned(),
            },
        );
    }
    tasks
}

/// Cancels every task of the array job `job`.
pub fn cancel(job: &str) -> anyhow::Result<()> {
    slurm("scancel", &[job]).map(|_| ())
}

/// Cancels one task of an array job.
pub fn cancel_task(job: &str, task: usize) -> anyhow::Result<()> {
    slurm("scancel", &[&format!("{job}_{task}")]).map(|_| ())
}

/// Asks Slurm to requeue the job this process runs in (`SLURM_JOB_ID`).
pub fn requeue(job: &str) -> anyhow::Result<()> {
    slurm("scontrol", &["requeue", job]).map(|_| ())
}

/// The cluster's `MaxArraySize`: array task indices run from 0 to one below it.
pub fn max_array_size() -> anyhow::Result<usize> {
    let out = slurm("scontrol", &["show", "config"])?;
    Ok(parse_max_array_size(&out))
}

/// `MaxArraySize = N` from `scontrol show config`; Slurm's default, 1001, when it is not
/// listed.
pub fn parse_max_array_size(config: &str) -> usize {
    config
        .lines()
        .find_map(|line| {
            let (key, value) = line.split_once('=')?;
            (key.trim() == "MaxArraySize").then(|| value.trim().parse().ok())?
        })
        .unwrap_or(1001)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_queue_is_read_task_by_task() {
        // As squeue 22.05 prints it for `-h -r -o '%F|%K|%T|%r|%k'`.
        let out = "12|0|RUNNING|None|armprior-x-0\n12|3|PENDING|JobArrayTaskLimit|armprior-x-0\n\
                   14|1|PENDING|BeginTime|a|b\njunk line\n15|N/A|PENDING|Priority|(null)\n";
        let queue = parse_queue(out);
        assert_eq!(queue.len(), 3);
        assert_eq!(queue[&("12".into(), 0)].state, "RUNNING");
        assert_eq!(queue[&("12".into(), 3)].reason, "JobArrayTaskLimit");
        assert_eq!(queue[&("14".into(), 1)].reason, "BeginTime");
        assert_eq!(queue[&("14".into(), 1)].comment, "a|b");
        assert_eq!(queue[&("12".into(), 0)].comment, "armprior-x-0");
    }

    #[test]
    fn max_array_size_comes_from_the_config_or_slurms_default() {
        let config =
            "MaxJobCount             = 10000\nMaxArraySize            = 4\nMinJobAge = 300\n";
        assert_eq!(parse_max_array_size(config), 4);
        assert_eq!(parse_max_array_size("MinJobAge = 300\n"), 1001);
    }
}
