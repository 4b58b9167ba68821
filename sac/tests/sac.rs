//! The learner against independent references: the pure-Rust forward pass, a checkpoint
//! round trip, and the critic fitting a fixed batch.

use armprior_common::config::SacConfig;
use armprior_common::env::{ACTION_DIM, OBS_DIM};
use armprior_common::policy_net::MlpPolicy;
use armprior_common::transition::Transition;
use armprior_sac::{Batch, ReplayBuffer, Returns, Sac};
use rand::{Rng, SeedableRng};

fn random_obs(rng: &mut impl Rng, n: usize) -> Vec<f32> {
    (0..n * OBS_DIM)
        .map(|_| rng.random_range(-2.0..2.0))
        .collect()
}

#[test]
fn pure_rust_forward_pass_equals_libtorch_within_1e_5() {
    let sac = Sac::new(&SacConfig::default(), 3, tch::Device::Cpu).unwrap();
    let mut policy = MlpPolicy::new(sac.policy_weights().unwrap(), "sac", false).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let obs = random_obs(&mut rng, 64);
    let (mean, log_std) = sac.actor_distribution(&obs);
    for k in 0..64 {
        let row: [f32; OBS_DIM] = obs[k * OBS_DIM..(k + 1) * OBS_DIM].try_into().unwrap();
        let (m, s) = policy.distribution(&row);
        for i in 0..ACTION_DIM {
            assert!(
                (m[i] - mean[k * ACTION_DIM + i]).abs() < 1e-5,
                "mean row {k}"
            );
            assert!(
                (s[i] - log_std[k * ACTION_DIM + i]).abs() < 1e-5,
                "log_std row {k}"
            );
        }
    }
}

fn fixed_batch() -> Batch {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
    let mut buffer = ReplayBuffer::new(256);
    for _ in 0..256 {
        let obs: [f32; OBS_DIM] = random_obs(&mut rng, 1).try_into().unwrap();
        let action = [rng.random_range(-1.0..1.0f32); ACTION_DIM];
        let t = Transition {
            obs,
            action,
            // A reward the critics can learn: the first observation component.
            reward: obs[0] * 0.1,
            next_obs: obs,
            terminated: true,
            truncated: false,
        };
        buffer.push(t.as_ref(), t.terminated);
    }
    let mut batch = Batch::default();
    let one_step = Returns { n: 1, gamma: 0.99 };
    buffer.sample_into(256, one_step, None, &mut rng, &mut batch);
    batch
}

#[test]
fn critic_loss_falls_on_a_terminal_batch() {
    // With every transition terminal the target is the reward itself, so the critics face a
    // plain regression whose loss must shrink.
    let mut sac = Sac::new(&SacConfig::default(), 0, tch::Device::Cpu).unwrap();
    let batch = fixed_batch();
    let first = sac.update(&batch);
    let mut last = first;
    for _ in 0..300 {
        last = sac.update(&batch);
    }
    assert!(
        last.critic_loss < 0.2 * first.critic_loss,
        "{first:?} -> {last:?}"
    );
    assert_eq!(sac.updates(), 301);
    assert!(last.alpha.is_finite() && last.alpha > 0.0);
}

#[test]
fn checkpoint_round_trip_restores_the_policy() {
    let mut sac = Sac::new(&SacConfig::default(), 0, tch::Device::Cpu).unwrap();
    let batch = fixed_batch();
    for _ in 0..5 {
        sac.update(&batch);
    }
    let dir = tempfile::tempdir().unwrap();
    sac.save(dir.path()).unwrap();
    let mut restored = Sac::new(&SacConfig::default(), 99, tch::Device::Cpu).unwrap();
    assert_ne!(
        restored.policy_weights().unwrap().fc1,
        sac.policy_weights().unwrap().fc1
    );
    restored.load(dir.path(), sac.updates()).unwrap();
    assert_eq!(
        restored.policy_weights().unwrap(),
        sac.policy_weights().unwrap()
    );
    assert!((restored.alpha() - sac.alpha()).abs() < 1e-9);
    let err = restored.load(&dir.path().join("nowhere"), 0).unwrap_err();
    assert!(err.to_string().contains("missing"), "{err}");
}
