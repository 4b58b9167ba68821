//! The batch script of one submission: an array of the submission's trials, each task running
//! `armprior slurm-task DIR N`. Written into `DIR/slurm/sub-N.sbatch`, so that a user can read
//! it and resubmit it by hand (`sbatch DIR/slurm/sub-N.sbatch`). No trial id and no user text
//! is spliced into it: the trials are listed in `sub-N.trials` beside it, the options were
//! checked one by one ([`super::options`]), and the two paths are quoted for the shell.

use std::path::Path;

use anyhow::bail;

use super::options::SlurmOptions;

/// What one submission asks for.
pub struct Submission<'a> {
    /// Its number in the sweep (`sub-N`).
    pub n: usize,
    /// How many trials (array tasks 0 to count - 1).
    pub count: usize,
    /// At most this many at once (`%N`); none: as many as the scheduler gives.
    pub throttle: Option<usize>,
    /// `afterok:JOB_TASK:...`: the model tasks its evaluations wait for.
    pub after: Vec<String>,
    /// `afterany:JOB`: the piece of the same array before this one, when a throttled array
    /// was split at `MaxArraySize`, so that the pieces run one after the other and the
    /// array's trials stay within its throttle.
    pub follows: Option<String>,
    /// The job's name, the sweep's (squeue --name finds its jobs).
    pub name: &'a str,
    /// The job's comment, `armprior-<sweep token>-<n>`, which finds a submission whose job id
    /// was not recorded.
    pub comment: String,
    pub cpus: usize,
    pub mem_mib: Option<u64>,
    pub mem: Option<&'a str>,
}

impl Submission<'_> {
    /// Its `--dependency` value, every condition required (`,`); none without one.
    pub fn dependency(&self) -> Option<String> {
        let after = (!self.after.is_empty()).then(|| format!("afterok:{}", self.after.join(":")));
        let follows = self.follows.as_ref().map(|job| format!("afterany:{job}"));
        let all: Vec<String> = after.into_iter().chain(follows).collect();
        (!all.is_empty()).then(|| all.join(","))
    }
}

/// A path as a single-quoted shell word.
pub fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// A path that goes into an `#SBATCH` line, which sbatch splits at whitespace and where `%`
/// starts a file-name pattern: refused with what to do when it holds either.
fn sbatch_path(path: &Path) -> anyhow::Result<String> {
    let s = path.display().to_string();
    if s.chars()
        .any(|c| c.is_whitespace() || c.is_control() || matches!(c, '%' | '\'' | '"'))
    {
        bail!(
            "{s}: the slurm backend needs a sweep folder whose path holds no spaces, quotes or \
             '%' (it names the jobs' output files in #SBATCH lines); give another --out"
        );
    }
    Ok(s)
}

/// The script's text. `exe` and `dir` are absolute.
pub fn write(
    sub: &Submission,
    options: &SlurmOptions,
    exe: &Path,
    dir: &Path,
) -> anyhow::Result<String> {
    let slurm_dir = sbatch_path(&dir.join("slurm"))?;
    let mut lines = vec![
        "#!/bin/bash".to_owned(),
        format!(
            "# Written by `armprior sweep --backend slurm`: submission {n} of the sweep in {dir}.",
            n = sub.n,
            dir = dir.display()
        ),
        format!(
            "# Task i runs the trial on line i of sub-{}.trials (0 the first); resubmit by hand \
             with `sbatch` of this file.",
            sub.n
        ),
        format!("#SBATCH --job-name={}", sub.name),
        format!("#SBATCH --comment={}", sub.comment),
        format!(
            "#SBATCH --array=0-{}{}",
            sub.count - 1,
            sub.throttle.map_or(String::new(), |p| format!("%{p}"))
        ),
        format!("#SBATCH --output={slurm_dir}/sub-{}-%a.out", sub.n),
        "#SBATCH --open-mode=append".to_owned(),
        "#SBATCH --requeue".to_owned(),
        format!("#SBATCH --signal=B:USR1@{}", options.signal_before()),
        format!("#SBATCH --cpus-per-task={}", sub.cpus),
    ];
    match (sub.mem, sub.mem_mib) {
        (Some(mem), _) => lines.push(format!("#SBATCH --mem={mem}")),
        (None, Some(mib)) => lines.push(format!("#SBATCH --mem={mib}M")),
        (None, None) => {}
    }
    for (flag, value) in [
        ("partition", &options.partition),
        ("time", &options.time),
        ("account", &options.account),
        ("qos", &options.qos),
    ] {
        if let Some(v) = value {
            lines.push(format!("#SBATCH --{flag}={v}"));
        }
    }
    if let Some(dependency) = sub.dependency() {
        lines.push(format!("#SBATCH --dependency={dependency}"));
    }
    for line in &options.sbatch {
        lines.push(format!("#SBATCH {line}"));
    }
    lines.push(format!(
        "exec {} slurm-task {} {}",
        shell_quote(&exe.display().to_string()),
        shell_quote(&dir.display().to_string()),
        sub.n
    ));
    Ok(lines.join("\n") + "\n")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn submission(name: &str) -> Submission<'_> {
        Submission {
            n: 3,
            count: 4,
            throttle: Some(2),
            after: vec!["17_0".into(), "17_2".into()],
            follows: None,
            name,
            comment: "armprior-abc-3".into(),
            cpus: 1,
            mem_mib: Some(1280),
            mem: None,
        }
    }

    #[test]
    fn the_script_lists_its_options_and_runs_one_quoted_command() {
        let options = SlurmOptions {
            partition: Some("cpu".into()),
            time: Some("4:00:00".into()),
            sbatch: vec!["--constraint=avx2".into()],
            ..SlurmOptions::default()
        };
        let text = write(
            &submission("armprior-s1"),
            &options,
            Path::new("/opt/it's/armprior"),
            Path::new("/shared/sweeps/s1"),
        )
        .unwrap();
        let expected = "#!/bin/bash\n\
            # Written by `armprior sweep --backend slurm`: submission 3 of the sweep in /shared/sweeps/s1.\n\
            # Task i runs the trial on line i of sub-3.trials (0 the first); resubmit by hand with `sbatch` of this file.\n\
            #SBATCH --job-name=armprior-s1\n\
            #SBATCH --comment=armprior-abc-3\n\
            #SBATCH --array=0-3%2\n\
            #SBATCH --output=/shared/sweeps/s1/slurm/sub-3-%a.out\n\
            #SBATCH --open-mode=append\n\
            #SBATCH --requeue\n\
            #SBATCH --signal=B:USR1@300\n\
            #SBATCH --cpus-per-task=1\n\
            #SBATCH --mem=1280M\n\
            #SBATCH --partition=cpu\n\
            #SBATCH --time=4:00:00\n\
            #SBATCH --dependency=afterok:17_0:17_2\n\
            #SBATCH --constraint=avx2\n\
            exec '/opt/it'\\''s/armprior' slurm-task '/shared/sweeps/s1' 3\n";
        assert_eq!(text, expected);
    }

    #[test]
    fn a_piece_of_a_split_array_runs_after_the_piece_before_it_and_after_its_models() {
        let mut sub = submission("n");
        assert_eq!(sub.dependency().as_deref(), Some("afterok:17_0:17_2"));
        sub.follows = Some("18".into());
        assert_eq!(
            sub.dependency().as_deref(),
            Some("afterok:17_0:17_2,afterany:18")
        );
        sub.after.clear();
        assert_eq!(sub.dependency().as_deref(), Some("afterany:18"));
        sub.follows = None;
        assert_eq!(sub.dependency(), None);
    }

    #[test]
    fn a_folder_sbatch_would_split_is_refused() {
        let options = SlurmOptions::default();
        let exe = Path::new("/bin/armprior");
        for dir in ["/shared/my sweeps/s1", "/shared/100%/s1", "/shared/a\nb"] {
            let e = write(&submission("n"), &options, exe, Path::new(dir)).unwrap_err();
            assert!(format!("{e}").contains("give another --out"), "{e}");
        }
    }
}
