//! What a Slurm sweep asks of the scheduler: partition, time limit, CPUs and memory per trial,
//! account, QOS, and free extra `#SBATCH` lines. From flags (`armprior sweep --partition ...`)
//! or the spec file's `[slurm]` table, kept in `sweep.toml` so that a resumed sweep submits
//! what it first submitted. Every value goes into a batch script as an `#SBATCH` line, so each
//! is checked here, before anything is written: one line each, nothing a shell or sbatch would
//! read as a second option or a command.

use anyhow::bail;
use serde::{Deserialize, Serialize};

use armprior_common::Config;

/// Seconds before its time limit a trial is signalled by default: time to save a checkpoint
/// (a SAC checkpoint at the defaults is written in well under a second here, a PlaNet replay of
/// 1e6 frames in a few) and for `scontrol requeue`, with room for a slow shared filesystem.
pub const DEFAULT_SIGNAL_BEFORE: u32 = 300;

/// The sbatch options of a sweep's trials (`[slurm]` in a spec file and in `sweep.toml`).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SlurmOptions {
    /// `--partition`; the cluster's default partition when unset.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub partition: Option<String>,
    /// `--time`, in sbatch's syntax (`MM`, `HH:MM:SS`, `D-HH[:MM[:SS]]`); the partition's
    /// default when unset.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time: Option<String>,
    /// `--cpus-per-task`; default: the trial's libtorch threads (`--threads`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpus_per_trial: Option<usize>,
    /// `--mem`, in sbatch's syntax (`4096`, `4096M`, `4G`); default: the trial config's own
    /// memory estimate with a margin ([`default_memory_mib`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mem_per_trial: Option<String>,
    /// `--account`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub account: Option<String>,
    /// `--qos`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub qos: Option<String>,
    /// Seconds before the time limit the trial is told to checkpoint and requeue itself
    /// (`--signal=B:USR1@SECONDS`); default [`DEFAULT_SIGNAL_BEFORE`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub signal_before: Option<u32>,
    /// Further `#SBATCH` lines, one option each, e.g. `--constraint=avx2`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sbatch: Vec<String>,
    /// Where the trials reach the sweep's live table, e.g. `tcp/login1:7448`: the watcher
    /// listens on that port on every interface. Default: this host's name and a free port.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub live_endpoint: Option<String>,
}

/// The options the backend sets itself: a free `#SBATCH` line may not set them too.
const OWN_OPTIONS: [(&str, &str); 14] = [
    ("--array", "--parallel throttles the array"),
    ("--output", "each trial's output goes to its trial.log"),
    ("--error", "each trial's output goes to its trial.log"),
    ("--open-mode", "the backend appends"),
    ("--requeue", "the backend requeues"),
    ("--no-requeue", "the backend requeues on a time limit"),
    ("--signal", "give [slurm] signal_before (--signal-before)"),
    ("--job-name", "the backend names each job after the sweep"),
    (
        "--dependency",
        "the backend orders evaluations after their models",
    ),
    ("--parsable", "the backend reads sbatch's answer itself"),
    ("--wrap", "the trial's command is the script's"),
    ("--partition", "give --partition"),
    ("--time", "give --time"),
    ("--mem", "give --mem-per-trial"),
];

impl SlurmOptions {
    pub fn is_unset(&self) -> bool {
        *self == Self::default()
    }

    /// Checks every value before it can reach a batch script; the error names the flag.
    pub fn validate(&self) -> anyhow::Result<()> {
        for (flag, value) in [
            ("partition", &self.partition),
            ("account", &self.account),
            ("qos", &self.qos),
        ] {
            if let Some(v) = value {
                plain_value(flag, v)?;
            }
        }
        if let Some(time) = &self.time {
            let limit = time_limit_seconds(time)?;
            let before = self.signal_before();
            if u64::from(before) >= limit {
                bail!(
                    "--signal-before {before} s is not inside --time {time} ({limit} s): a trial \
                     would be told to stop as it starts; give a shorter --signal-before"
                );
            }
        }
        if let Some(mem) = &self.mem_per_trial {
            memory_mib(mem)?;
        }
        if self.cpus_per_trial == Some(0) {
            bail!("--cpus-per-trial 0: a trial needs at least one CPU");
        }
        if self.signal_before == Some(0) {
            bail!("--signal-before 0: the trial needs time to checkpoint before its time limit");
        }
        for line in &self.sbatch {
            sbatch_line(line)?;
        }
        if let Some(endpoint) = &self.live_endpoint {
            live_endpoint_port(endpoint)?;
        }
        Ok(())
    }

    pub fn signal_before(&self) -> u32 {
        self.signal_before.unwrap_or(DEFAULT_SIGNAL_BEFORE)
    }
}

/// The characters a partition, account or QOS name may hold here: Slurm's own names use
/// letters, digits, `-`, `_` and `.`; `,` lists several partitions.
fn plain_value(flag: &str, value: &str) -> anyhow::Result<()> {
    let ok = !value.is_empty()
        && value
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.' | ','));
    if !ok {
        bail!(
            "--{flag} {value:?}: give a name of letters, digits, '-', '_', '.' (and ',' between \
             several); it goes into the batch script as an #SBATCH line"
        );
    }
    Ok(())
}

/// One free `#SBATCH` line: one option (`--name=value` or `--name`), no whitespace, quote,
/// backslash or control character, and none of the options the backend sets itself.
fn sbatch_line(line: &str) -> anyhow::Result<()> {
    let ok = line.starts_with("--")
        && line.len() > 2
        && line
            .chars()
            .all(|c| c.is_ascii_graphic() && !matches!(c, '\'' | '"' | '`' | '\\'));
    if !ok {
        bail!(
            "--sbatch {line:?}: give one sbatch option a line, as --name=value (no spaces, \
             quotes or backslashes), e.g. --constraint=avx2"
        );
    }
    let name = line.split('=').next().unwrap_or(line);
    if let Some((_, why)) = OWN_OPTIONS.iter().find(|(own, _)| *own == name) {
        bail!("--sbatch {line:?}: the slurm backend sets {name} itself ({why})");
    }
    Ok(())
}

/// sbatch's `--time` in seconds: `MM`, `MM:SS`, `HH:MM:SS`, `D-HH`, `D-HH:MM`, `D-HH:MM:SS`.
pub fn time_limit_seconds(time: &str) -> anyhow::Result<u64> {
    let bad = || {
        anyhow::anyhow!(
            "--time {time:?}: give a time limit as sbatch takes it: MM, MM:SS, HH:MM:SS, D-HH, \
             D-HH:MM or D-HH:MM:SS"
        )
    };
    let number = |s: &str| -> anyhow::Result<u64> {
        if s.is_empty() || !s.chars().all(|c| c.is_ascii_digit()) || s.len() > 6 {
            return Err(bad());
        }
        s.parse().map_err(|_| bad())
    };
    let (days, rest) = match time.split_once('-') {
        Some((d, rest)) => (Some(number(d)?), rest),
        None => (None, time),
    };
    let fields: Vec<u64> = rest.split(':').map(number).collect::<anyhow::Result<_>>()?;
    let seconds = match (days, fields.as_slice()) {
        (None, [m]) => m * 60,
        (None, [m, s]) => m * 60 + s,
        (None, [h, m, s]) => h * 3600 + m * 60 + s,
        (Some(d), [h]) => d * 86_400 + h * 3600,
        (Some(d), [h, m]) => d * 86_400 + h * 3600 + m * 60,
        (Some(d), [h, m, s]) => d * 86_400 + h * 3600 + m * 60 + s,
        _ => return Err(bad()),
    };
    if seconds == 0 {
        bail!("--time {time:?}: a time limit of zero runs nothing");
    }
    Ok(seconds)
}

/// sbatch's `--mem` in MiB: a number with an optional unit K, M (the default), G or T.
pub fn memory_mib(mem: &str) -> anyhow::Result<u64> {
    let bad = || {
        anyhow::anyhow!(
            "--mem-per-trial {mem:?}: give memory as sbatch takes it, e.g. 4096, 4096M or 4G"
        )
    };
    let (digits, unit) = match mem.char_indices().last() {
        Some((i, c)) if c.is_ascii_alphabetic() => (&mem[..i], c.to_ascii_uppercase()),
        _ => (mem, 'M'),
    };
    if digits.is_empty() || !digits.chars().all(|c| c.is_ascii_digit()) {
        return Err(bad());
    }
    let n: u64 = digits.parse().map_err(|_| bad())?;
    let mib = match unit {
        'K' => n.div_ceil(1024),
        'M' => n,
        'G' => n.saturating_mul(1024),
        'T' => n.saturating_mul(1024 * 1024),
        _ => return Err(bad()),
    };
    if mib == 0 {
        bail!("--mem-per-trial {mem:?}: a trial needs some memory");
    }
    Ok(mib)
}

/// The memory a trial asks for when `--mem-per-trial` is not given: its config's estimate of
/// its large buffers ([`Config::memory_estimate`]), half as much again, and 1 GiB for libtorch
/// and the process itself (a default SAC trial's resident set was about 0.5 GiB here), in MiB
/// rounded up to 256.
pub fn default_memory_mib(config: &Config) -> u64 {
    let buffers = config.memory_estimate().total() as f64 / (1024.0 * 1024.0);
    let mib = (1.5 * buffers).ceil() as u64 + 1024;
    mib.div_ceil(256) * 256
}

/// The port of a live endpoint `tcp/HOST:PORT`.
pub fn live_endpoint_port(endpoint: &str) -> anyhow::Result<u16> {
    let port = endpoint
        .strip_prefix("tcp/")
        .and_then(|rest| rest.rsplit_once(':'))
        .filter(|(host, _)| {
            !host.is_empty()
                && host
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '.' | '_'))
        })
        .and_then(|(_, port)| port.parse::<u16>().ok())
        .filter(|&p| p != 0);
    port.ok_or_else(|| {
        anyhow::anyhow!(
            "--live-endpoint {endpoint:?}: give tcp/HOST:PORT, a host name or address the \
             compute nodes reach this machine by and a free port, e.g. tcp/login1:7448"
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_limits_read_as_sbatch_reads_them() {
        // sbatch(1): "minutes", "minutes:seconds", "hours:minutes:seconds", "days-hours",
        // "days-hours:minutes" and "days-hours:minutes:seconds".
        assert_eq!(time_limit_seconds("30").unwrap(), 1800);
        assert_eq!(time_limit_seconds("10:30").unwrap(), 630);
        assert_eq!(time_limit_seconds("4:00:00").unwrap(), 14_400);
        assert_eq!(time_limit_seconds("1-2").unwrap(), 86_400 + 7200);
        assert_eq!(time_limit_seconds("1-2:30").unwrap(), 86_400 + 9000);
        assert_eq!(time_limit_seconds("2-00:00:10").unwrap(), 172_810);
        for bad in [
            "",
            "1:2:3:4",
            "a",
            "1-",
            "-5",
            "5 ",
            "0",
            "1-2-3",
            "4:00\n#SBATCH",
        ] {
            assert!(time_limit_seconds(bad).is_err(), "{bad:?} was read");
        }
    }

    #[test]
    fn memory_reads_with_sbatchs_units() {
        assert_eq!(memory_mib("4096").unwrap(), 4096);
        assert_eq!(memory_mib("4096M").unwrap(), 4096);
        assert_eq!(memory_mib("4G").unwrap(), 4096);
        assert_eq!(memory_mib("2048K").unwrap(), 2);
        assert_eq!(memory_mib("1t").unwrap(), 1 << 20);
        for bad in ["", "G", "4X", "-4G", "4.5G", "0"] {
            assert!(memory_mib(bad).is_err(), "{bad:?} was read");
        }
    }

    #[test]
    fn nothing_but_one_option_reaches_an_sbatch_line() {
        let with = |f: fn(&mut SlurmOptions)| {
            let mut o = SlurmOptions::default();
            f(&mut o);
            o.validate()
        };
        assert!(with(|o| o.partition = Some("gpu,cpu".into())).is_ok());
        assert!(with(|o| o.partition = Some("cpu\n#SBATCH --uid=0".into())).is_err());
        assert!(with(|o| o.account = Some("lab; rm -rf ~".into())).is_err());
        assert!(with(|o| o.qos = Some(String::new())).is_err());
        assert!(with(|o| o.sbatch = vec!["--constraint=avx2&ib".into()]).is_ok());
        assert!(with(|o| o.sbatch = vec!["--comment=a b".into()]).is_err());
        assert!(with(|o| o.sbatch = vec!["--comment='x'".into()]).is_err());
        assert!(with(|o| o.sbatch = vec!["--mail-type=END\nsrun evil".into()]).is_err());
        assert!(with(|o| o.sbatch = vec!["constraint=avx2".into()]).is_err());
        let own = with(|o| o.sbatch = vec!["--array=0-9".into()]).unwrap_err();
        assert!(format!("{own}").contains("sets --array itself"), "{own}");
        // The signal must come inside the limit.
        assert!(with(|o| o.time = Some("10".into())).is_ok());
        assert!(with(|o| o.time = Some("5".into())).is_err());
        assert!(with(|o| {
            o.time = Some("5".into());
            o.signal_before = Some(60);
        })
        .is_ok());
        assert!(with(|o| o.live_endpoint = Some("tcp/login1:7448".into())).is_ok());
        assert!(with(|o| o.live_endpoint = Some("login1:7448".into())).is_err());
        assert!(with(|o| o.live_endpoint = Some("tcp/a b:1".into())).is_err());
    }

    #[test]
    fn a_default_trial_asks_for_its_estimate_and_a_margin() {
        let config = Config::default();
        let buffers = config.memory_estimate().total() as f64 / 1048576.0;
        let mib = default_memory_mib(&config);
        assert_eq!(mib % 256, 0);
        assert!(
            mib as f64 >= 1.5 * buffers + 1024.0,
            "{mib} MiB for {buffers} MiB"
        );
        assert!((mib as f64) < 1.5 * buffers + 1024.0 + 256.0);
    }
}
