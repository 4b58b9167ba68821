//! `armprior simbench`: control steps per second of the simulator with random actions,
//! resets included, as one JSON line (read by `bench/compare_simulators.sh`).

use std::time::Instant;

use armprior_common::{Policy, RandomPolicy, ReachEnv};

use super::ConfigArgs;

#[derive(clap::Args, Debug)]
pub struct SimbenchArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Control steps to time.
    #[arg(long, default_value_t = 20_000)]
    pub steps: u64,
}

pub fn run(args: SimbenchArgs) -> anyhow::Result<()> {
    let config = args.config.resolve()?;
    let mut env = ReachEnv::new(config.env.clone(), config.costs);
    let mut policy = RandomPolicy::new(0);
    let mut episode = 0;
    let (mut obs, _) = env.reset(episode);
    let start = Instant::now();
    for _ in 0..args.steps {
        let step = env.step(&policy.act(&obs))?;
        obs = step.obs;
        if step.terminated || step.truncated {
            episode += 1;
            obs = env.reset(episode).0;
        }
    }
    let seconds = start.elapsed().as_secs_f64();
    println!(
        "{{\"simulator\": \"armprior (rapier3d)\", \"control\": \"{}\", \"steps\": {}, \
         \"seconds\": {seconds:.4}, \"steps_per_second\": {:.1}}}",
        config.env.control,
        args.steps,
        args.steps as f64 / seconds
    );
    Ok(())
}
