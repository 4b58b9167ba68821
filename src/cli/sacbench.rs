//! `armprior sacbench`: SAC gradient updates per second on a fixed random batch, as one JSON
//! line (read by `bench/compare_sac_update.sh`, which times the same update in PyTorch).

use std::time::Instant;

use armprior_common::env::{ACTION_DIM, OBS_DIM};
use armprior_sac::{Batch, Sac};
use rand::{Rng, SeedableRng};

use super::ConfigArgs;

#[derive(clap::Args, Debug)]
pub struct SacbenchArgs {
    #[command(flatten)]
    pub config: ConfigArgs,
    /// Updates to time (after 20 warm-up updates).
    #[arg(long, default_value_t = 2000)]
    pub updates: u64,
}

pub fn run(args: SacbenchArgs) -> anyhow::Result<()> {
    let config = args.config.resolve()?;
    super::set_torch_threads(config.train.torch_threads);
    let device = armprior_learner::device::resolve(config.train.device)?;
    let mut sac = Sac::new(&config.sac, 0, device)?;
    let n = config.sac.batch_size;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let mut uniform = |len: usize, lo: f32, hi: f32| -> Vec<f32> {
        (0..len).map(|_| rng.random_range(lo..hi)).collect()
    };
    let batch = Batch {
        size: n,
        obs: uniform(n * OBS_DIM, -1.0, 1.0),
        actions: uniform(n * ACTION_DIM, -1.0, 1.0),
        rewards: uniform(n, -0.05, 0.05),
        next_obs: uniform(n * OBS_DIM, -1.0, 1.0),
        discount: uniform(n, 0.0, 1.0)
            .iter()
            .map(|&u| {
                if u < 0.05 {
                    0.0
                } else {
                    config.sac.gamma as f32
                }
            })
            .collect(),
    };
    for _ in 0..20 {
        sac.update(&batch);
    }
    let start = Instant::now();
    for _ in 0..args.updates {
        sac.update(&batch);
    }
    let seconds = start.elapsed().as_secs_f64();
    println!(
        "{{\"implementation\": \"armprior (tch, {})\", \"batch\": {n}, \"hidden\": {}, \
         \"threads\": {}, \"updates\": {}, \"seconds\": {seconds:.4}, \
         \"updates_per_second\": {:.1}}}",
        config.sac.variant,
        config.sac.hidden,
        config.train.torch_threads,
        args.updates,
        args.updates as f64 / seconds
    );
    Ok(())
}
