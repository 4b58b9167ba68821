//! Control steps per second of the reaching environment in both control modes (random
//! actions, a reset every T steps, as in training). `cargo bench -p armprior-common`.

use std::hint::black_box;

use armprior_common::config::{ControlMode, EnvConfig};
use armprior_common::{CostWeights, Policy, RandomPolicy, ReachEnv};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};

fn control_steps(c: &mut Criterion) {
    let mut group = c.benchmark_group("env_step");
    group.throughput(Throughput::Elements(1));
    for control in [ControlMode::Torque, ControlMode::Velocity] {
        let cfg = EnvConfig {
            control,
            ..EnvConfig::default()
        };
        let mut env = ReachEnv::new(cfg, CostWeights::parse("energy=0.1").unwrap());
        let mut policy = RandomPolicy::new(0);
        let mut episode = 0;
        let mut obs = env.reset(episode).0;
        group.bench_function(control.to_string(), |b| {
            b.iter(|| {
                let step = env.step(&policy.act(&obs)).expect("finite actions");
                obs = step.obs;
                if step.terminated || step.truncated {
                    episode += 1;
                    obs = env.reset(episode).0;
                }
                black_box(step.reward)
            })
        });
    }
    group.finish();
}

fn reset(c: &mut Criterion) {
    let mut env = ReachEnv::new(EnvConfig::default(), CostWeights::default());
    let mut seed = 0;
    c.bench_function("env_reset", |b| {
        b.iter(|| {
            seed += 1;
            black_box(env.reset(seed).0)
        })
    });
}

criterion_group!(benches, control_steps, reset);
criterion_main!(benches);
