//! `armprior`: the one command-line entry point. Each subcommand lives in its own module under
//! `src/cli/`; this file only parses arguments and dispatches.

mod cli;
mod reproduce;
mod sweep;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "armprior",
    version,
    about = "Train robot-arm controllers that move the way people do",
    long_about = "armprior trains and scores reaching controllers for a simulated 3-DoF arm \
                  with human-prior costs (duration, energy, directness, smoothness, continuity) \
                  and judges them with movement-analysis metrics."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train SAC (costs in the reward) or PlaNet (costs at decision time) in one process.
    Train(TrainArgs),
    /// The learner role: trains on the transitions actors stream over the bus.
    Learner(cli::roles::LearnerArgs),
    /// The PlaNet model-trainer role (the learner role of an `--algo planet` run).
    Planner(cli::roles::LearnerArgs),
    /// The actor role: simulates arms with the published policy and streams transitions.
    Actor(cli::roles::ActorArgs),
    /// The evaluator role: scores each policy version and publishes its scorecard.
    Evaluator(cli::roles::EvaluatorArgs),
    /// A Zenoh router for deployments without zenohd.
    Router(cli::roles::RouterArgs),
    /// Cost-weight sweeps: many trials (cost x weight x seed) on a local pool or a Docker
    /// swarm, resumable, with a results table and plots.
    Sweep(sweep::SweepArgs),
    /// The paper's experiments (SAC and PlaNet, every cost at three weights, over seeds) in
    /// the paper's setting and armprior's, as sweeps, and a report: the Table 1s, the weight
    /// tables, Fig. 1b and 1c, and each claim tested with its interval in each setting.
    Reproduce(reproduce::ReproduceArgs),
    /// Print a run's live metrics and scorecards.
    Watch(cli::roles::WatchArgs),
    /// Credentials for a secure deployment: `armprior secure init DIR`.
    Secure(cli::secure::SecureArgs),
    /// Score a policy on the grid of test targets and write its scorecard.
    Eval(cli::eval::EvalArgs),
    /// Print the movement metrics of one recorded trajectory (CSV) as JSON.
    Metrics(cli::metrics::MetricsArgs),
    /// Write every step of a few episodes (action, observation, reward and its terms) as CSV.
    Rollout(cli::rollout::RolloutArgs),
    /// Measure the simulator's control steps per second.
    Simbench(cli::simbench::SimbenchArgs),
    /// Measure SAC gradient updates per second.
    Sacbench(SacbenchArgs),
    /// Measure PlaNet: ms per planned action, planning time against horizon, FLOP/s against
    /// the matmul peak, model training steps per second.
    Planbench(PlanbenchArgs),
    /// Measure the learner's intake of transitions over Zenoh against in-process.
    Busbench(BusbenchArgs),
    /// One array task of a Slurm sweep (the command of the batch scripts `armprior sweep
    /// --backend slurm` writes): runs trial SLURM_ARRAY_TASK_ID of submission N.
    #[command(hide = true)]
    SlurmTask {
        /// The sweep folder.
        dir: std::path::PathBuf,
        /// The submission (`DIR/slurm/sub-N.trials`).
        submission: usize,
    },
}

// The commands that need libtorch; a build without it (`--no-default-features`) keeps their
// names and says what is missing.
#[cfg(not(feature = "torch"))]
use cli::Unavailable as TrainArgs;
#[cfg(feature = "torch")]
use cli::{
    busbench::BusbenchArgs, planbench::PlanbenchArgs, sacbench::SacbenchArgs, train::TrainArgs,
};
#[cfg(not(feature = "torch"))]
use cli::{Unavailable as SacbenchArgs, Unavailable as PlanbenchArgs, Unavailable as BusbenchArgs};

/// Runs the command; in a build without libtorch the commands that need it say so.
fn run(command: Command) -> anyhow::Result<()> {
    #[cfg(not(feature = "torch"))]
    let missing = |what: &str| Err(cli::needs_torch(what));
    match command {
        #[cfg(feature = "torch")]
        Command::Train(args) => cli::train::run(args),
        #[cfg(feature = "torch")]
        Command::Learner(args) => cli::roles::learner(args),
        #[cfg(feature = "torch")]
        Command::Planner(args) => cli::roles::planner(args),
        #[cfg(feature = "torch")]
        Command::Sacbench(args) => cli::sacbench::run(args),
        #[cfg(feature = "torch")]
        Command::Busbench(args) => cli::busbench::run(args),
        #[cfg(feature = "torch")]
        Command::Planbench(args) => cli::planbench::run(args),
        #[cfg(not(feature = "torch"))]
        Command::Train(_) => missing("`armprior train`"),
        #[cfg(not(feature = "torch"))]
        Command::Learner(_) => missing("`armprior learner`"),
        #[cfg(not(feature = "torch"))]
        Command::Planner(_) => missing("`armprior planner`"),
        #[cfg(not(feature = "torch"))]
        Command::Sacbench(_) => missing("`armprior sacbench`"),
        #[cfg(not(feature = "torch"))]
        Command::Busbench(_) => missing("`armprior busbench`"),
        #[cfg(not(feature = "torch"))]
        Command::Planbench(_) => missing("`armprior planbench`"),
        Command::Actor(args) => cli::roles::actor(args),
        Command::Evaluator(args) => cli::roles::evaluator(args),
        Command::Router(args) => cli::roles::router(args),
        Command::Watch(args) => cli::roles::watch(args),
        Command::Sweep(args) => sweep::run(args),
        Command::Reproduce(args) => reproduce::run(args),
        Command::Secure(args) => cli::secure::run(args),
        Command::Eval(args) => cli::eval::run(args),
        Command::Metrics(args) => cli::metrics::run(args),
        Command::Rollout(args) => cli::rollout::run(args),
        Command::Simbench(args) => cli::simbench::run(args),
        Command::SlurmTask { dir, submission } => {
            let code = sweep::slurm::task::run(&dir, submission)?;
            if code != 0 {
                anyhow::bail!("the trial did not finish (exit status {code})");
            }
            Ok(())
        }
    }
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(cli::logging::Stderr)
        .init();
    let result = match Cli::parse().command {
        // Its own exit status says how the trial ended (sweep::slurm::task::STOPPED).
        Command::SlurmTask { dir, submission } => match sweep::slurm::task::run(&dir, submission) {
            Ok(code) => return std::process::ExitCode::from(code),
            Err(e) => Err(e),
        },
        command => run(command),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
