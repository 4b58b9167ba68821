//! `armprior sweep --backend swarm` end to end on a single-node Docker swarm: the image from
//! `deploy/build-image.sh` (packing the binary under test), a stack of replicated jobs, the
//! results in the bind-mounted sweep folder, and the machine left as it was found: a swarm
//! this test initialised is left again, its image and stack are removed.

mod support;

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use support::{armprior_ok, eventually, write_tiny, Proc};

fn docker(args: &[&str]) -> (bool, String) {
    let out = Command::new("docker")
        .args(args)
        .output()
        .expect("docker is installed (this machine kind runs Docker Engine)");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr),
    )
}

/// Undoes what the test set up, whatever happens to it.
struct Cleanup {
    left_swarm: bool,
    /// `swarm init` makes the docker_gwbridge network, and `swarm leave` keeps it.
    remove_gwbridge: bool,
    image: String,
    stage: std::path::PathBuf,
}

impl Drop for Cleanup {
    fn drop(&mut self) {
        let _ = docker(&["stack", "rm", "armprior-swarm-sweep"]);
        let _ = docker(&["image", "rm", "-f", &self.image]);
        let _ = std::fs::remove_dir_all(&self.stage);
        if self.left_swarm {
            let _ = docker(&["swarm", "leave", "--force"]);
        }
        if self.remove_gwbridge {
            let _ = docker(&["network", "rm", "docker_gwbridge"]);
        }
    }
}

#[test]
fn a_sweep_runs_as_a_docker_stack_of_jobs_on_a_single_node_swarm() {
    let (ok, info) = docker(&["info", "--format", "{{.Swarm.LocalNodeState}}"]);
    assert!(ok, "docker info failed (is the daemon running?): {info}");
    let created = info.trim() == "inactive";
    let (had_gwbridge, _) = docker(&["network", "inspect", "docker_gwbridge"]);
    if created {
        let (ok, out) = docker(&["swarm", "init", "--advertise-addr", "127.0.0.1"]);
        assert!(ok, "docker swarm init: {out}");
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let image = format!("armprior-sweep-test:{}", std::process::id());
    let _cleanup = Cleanup {
        left_swarm: created,
        remove_gwbridge: created && !had_gwbridge,
        stage: root.join(format!(
            "target/image-rootfs-{}",
            image.replace(|c: char| !c.is_ascii_alphanumeric(), "-")
        )),
        image: image.clone(),
    };
    let built = Command::new(root.join("deploy/build-image.sh"))
        .args(["--binary", env!("CARGO_BIN_EXE_armprior"), "--tag", &image])
        .output()
        .unwrap();
    assert!(
        built.status.success(),
        "build-image.sh: {}",
        String::from_utf8_lossy(&built.stderr)
    );

    let tmp = tempfile::tempdir().unwrap();
    let config = write_tiny(tmp.path());
    // The folder's name makes the stack's: armprior-swarm-sweep.
    let dir = tmp.path().join("swarm-sweep");
    let dir_arg = dir.to_str().unwrap();
    #[rustfmt::skip]
    let mut sweep = Proc::spawn(
        "sweep",
        tmp.path(),
        &[
            "sweep", "--backend", "swarm", "--image", &image, "--config", &config, "--costs",
            "none,energy", "--weights", "0.1", "--seeds", "1", "--steps", "3000", "--parallel",
            "2", "--out", dir_arg,
        ],
    );
    // The live table, through the stack's router, while the jobs run.
    eventually(Duration::from_secs(120), "live.json", || {
        dir.join("live.json").is_file().then_some(())
    });
    let printed = tmp.path().join("watch.txt");
    let mut watch = Command::new(env!("CARGO_BIN_EXE_armprior"))
        .args(["watch", "--sweep", dir_arg, "--until-done"])
        .stdout(std::fs::File::create(&printed).unwrap())
        .spawn()
        .unwrap();
    sweep.wait_success(Duration::from_secs(400));
    let watched = eventually(Duration::from_secs(30), "watch to exit", || {
        watch.try_wait().unwrap()
    });
    let _ = watch.kill();
    let printed = std::fs::read_to_string(&printed).unwrap();
    assert!(watched.success(), "{printed}");
    let last = printed.rsplit("| trial |").next().unwrap();
    for id in ["sac-torque-none-seed1", "sac-torque-energy0.1-seed1"] {
        let line = last
            .lines()
            .find(|l| l.starts_with(&format!("| {id} |")))
            .unwrap();
        assert!(
            line.contains("| 3000 |") && line.contains("| yes |"),
            "{line}"
        );
    }
    let ledger = std::fs::read_to_string(dir.join("trials.csv")).unwrap();
    assert_eq!(
        ledger.lines().filter(|l| l.contains(",done,1,")).count(),
        2,
        "{ledger}"
    );
    let results = std::fs::read_to_string(dir.join("results.csv")).unwrap();
    assert_eq!(results.lines().count(), 3, "{results}");
    // Each job trained in its container into the shared folder.
    for id in ["sac-torque-none-seed1", "sac-torque-energy0.1-seed1"] {
        let run = dir.join("runs").join(id);
        assert!(run.join("scorecard.json").is_file(), "{id}");
        let log = std::fs::read_to_string(run.join("trial.log")).unwrap();
        assert!(
            log.contains("on swarm (armprior-swarm-sweep_trial-"),
            "{log}"
        );
    }
    let stack = std::fs::read_to_string(dir.join("stack/trial-1.yml")).unwrap();
    assert!(stack.contains("mode: replicated-job"), "{stack}");
    // The stack is gone when the sweep is done.
    let (_, stacks) = docker(&["stack", "ls", "--format", "{{.Name}}"]);
    assert!(
        !stacks.lines().any(|s| s == "armprior-swarm-sweep"),
        "{stacks}"
    );
    let (_, left) = docker(&[
        "ps",
        "-aq",
        "--filter",
        "label=com.docker.stack.namespace=armprior-swarm-sweep",
    ]);
    assert!(left.trim().is_empty(), "containers left behind: {left}");
    let status = armprior_ok(&["sweep", "--status", dir_arg]);
    assert!(status.contains("2 done"), "{status}");
}
