//! `armprior`: the one command-line entry point. Each subcommand lives in its own module under
//! `src/cli/`; this file only parses arguments and dispatches.

mod cli;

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
    Train(cli::train::TrainArgs),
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
    /// Print a run's live metrics and scorecards.
    Watch(cli::roles::WatchArgs),
    /// Score a policy on the grid of test targets and write its scorecard.
    Eval(cli::eval::EvalArgs),
    /// Print the movement metrics of one recorded trajectory (CSV) as JSON.
    Metrics(cli::metrics::MetricsArgs),
    /// Measure the simulator's control steps per second.
    Simbench(cli::simbench::SimbenchArgs),
    /// Measure SAC gradient updates per second.
    Sacbench(cli::sacbench::SacbenchArgs),
    /// Measure PlaNet: ms per planned action, planning time against horizon, FLOP/s against
    /// the matmul peak, model training steps per second.
    Planbench(cli::planbench::PlanbenchArgs),
    /// Measure the learner's intake of transitions over Zenoh against in-process.
    Busbench(cli::busbench::BusbenchArgs),
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    let result = match Cli::parse().command {
        Command::Train(args) => cli::train::run(args),
        Command::Learner(args) => cli::roles::learner(args),
        Command::Planner(args) => cli::roles::planner(args),
        Command::Actor(args) => cli::roles::actor(args),
        Command::Evaluator(args) => cli::roles::evaluator(args),
        Command::Router(args) => cli::roles::router(args),
        Command::Watch(args) => cli::roles::watch(args),
        Command::Eval(args) => cli::eval::run(args),
        Command::Metrics(args) => cli::metrics::run(args),
        Command::Simbench(args) => cli::simbench::run(args),
        Command::Sacbench(args) => cli::sacbench::run(args),
        Command::Busbench(args) => cli::busbench::run(args),
        Command::Planbench(args) => cli::planbench::run(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
