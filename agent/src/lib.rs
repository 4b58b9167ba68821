//! What actors and evaluators run: an [`Agent`] turns the learner's weights messages into
//! actions for one or more arms. SAC's agent is the pure-Rust policy network
//! ([`SacAgent`]); PlaNet's plans over its world model (in the `planner` crate). Roles take
//! any agent, so the actor and evaluator loops exist once. The bus carries and checks the
//! messages (`armprior_bus`); what an agent makes of them is here.

use armprior_common::costs::CostWeights;
use armprior_common::kinematics::Joints;
use armprior_common::policy::Policy;
use armprior_common::policy_net::MlpPolicy;
use armprior_common::{Error, Observation};

use armprior_bus::{
    decode_cost_weights, Inbox, RefusalLog, Reject, RejectCounts, WeightsGate, WeightsMessage,
};

/// What a weights message said, once applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WeightsUpdate {
    pub version: u64,
    pub env_steps: u64,
    /// The run's last weights.
    pub last: bool,
}

/// Why a weights message was refused; the agent keeps its previous weights.
#[derive(Debug, thiserror::Error)]
pub enum Refused {
    /// The message itself did not decode (counted by kind in the role's metrics).
    #[error("{0}")]
    Message(Reject),
    /// It decoded but its weights do not fit the agent (names, shapes, non-finite values).
    #[error("{0}")]
    Weights(Error),
}

impl Refused {
    /// Counts the refusal by kind: weights that do not fit count as bad values.
    pub fn count(&self, rejected: &mut RejectCounts) {
        match self {
            Self::Message(reject) => rejected.count(reject),
            Self::Weights(_) => rejected.bad_value += 1,
        }
    }
}

impl From<Reject> for Refused {
    fn from(reject: Reject) -> Self {
        Self::Message(reject)
    }
}

/// An agent acting for `arms` arms side by side (a planner keeps a belief per arm).
pub trait Agent {
    /// The scorecard row label.
    fn name(&self) -> String;
    /// Applies one weights message as it came off the bus, once `gate` has passed it (its
    /// signature, sender and version), and commits it to the gate.
    fn apply_weights(
        &mut self,
        bytes: &[u8],
        gate: &mut WeightsGate,
    ) -> Result<WeightsUpdate, Refused>;
    /// The version of the weights in use; `None` before the first.
    fn version(&self) -> Option<u64>;
    /// Arm `arm` begins an episode with this seed.
    fn reset(&mut self, arm: usize, seed: u64);
    /// The action of arm `arm` in `obs`. Only called once weights are in.
    fn act(&mut self, arm: usize, obs: &Observation) -> Joints;
    /// New decision-time cost weights; `false` for an agent that does not plan (SAC's costs
    /// are in its reward, fixed at training time).
    fn set_cost_weights(&mut self, _weights: CostWeights) -> bool {
        false
    }
    /// The decision-time cost weights of a planning agent; `None` for one that does not plan.
    fn cost_weights(&self) -> Option<CostWeights> {
        None
    }
}

/// Hands every decision-time cost-weights message waiting in `inbox` (the
/// `armprior/<run>/planner/costs` subscription) to `agent`, in order; malformed ones are
/// refused, counted in `rejected` and logged through `log` (rate-limited), and change
/// nothing. Returns whether the agent now plans with weights it took from there.
pub fn take_cost_weights(
    inbox: &Inbox,
    agent: &mut dyn Agent,
    rejected: &mut RejectCounts,
    log: &mut RefusalLog,
    who: &str,
) -> bool {
    let mut changed = false;
    while let Some((_, bytes)) = inbox.try_recv() {
        match decode_cost_weights(&bytes) {
            Ok(weights) => {
                if agent.set_cost_weights(weights) {
                    tracing::info!(%who, costs = %weights.label(), "planning with new cost weights");
                    changed = true;
                }
            }
            Err(reject) => {
                rejected.count(&reject);
                log.refused(who, &reject);
            }
        }
    }
    changed
}

/// One arm of an agent as a [`Policy`], for [`armprior_common::policy`]-style evaluation loops.
pub struct ArmPolicy<A> {
    /// The agent, borrowed (`&mut dyn Agent`) or owned (`Box<PlanningAgent>`).
    pub agent: A,
    pub arm: usize,
}

impl<A> Policy for ArmPolicy<A>
where
    A: std::ops::DerefMut,
    A::Target: Agent,
{
    fn name(&self) -> String {
        self.agent.name()
    }

    fn reset(&mut self, seed: u64) {
        self.agent.reset(self.arm, seed);
    }

    fn act(&mut self, obs: &Observation) -> Joints {
        self.agent.act(self.arm, obs)
    }
}

/// SAC's agent: the policy network in pure Rust, stochastic for exploring actors and
/// deterministic (tanh of the mean) for evaluators. One network serves every arm.
pub struct SacAgent {
    name: String,
    stochastic: bool,
    seed: u64,
    policy: Option<MlpPolicy>,
}

impl SacAgent {
    pub fn new(name: impl Into<String>, stochastic: bool, seed: u64) -> Self {
        Self {
            name: name.into(),
            stochastic,
            seed,
            policy: None,
        }
    }
}

impl Agent for SacAgent {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn apply_weights(
        &mut self,
        bytes: &[u8],
        gate: &mut WeightsGate,
    ) -> Result<WeightsUpdate, Refused> {
        let WeightsMessage {
            learner,
            env_steps,
            last,
            policy,
        } = gate.open(bytes)?;
        let version = policy.version;
        match self.policy.as_mut() {
            Some(p) => p.set_weights(policy).map_err(Refused::Weights)?,
            None => {
                let mut p = MlpPolicy::new(policy, self.name.clone(), self.stochastic)
                    .map_err(Refused::Weights)?;
                p.reset(self.seed);
                self.policy = Some(p);
            }
        }
        gate.commit(&learner, version);
        Ok(WeightsUpdate {
            version,
            env_steps,
            last,
        })
    }

    fn version(&self) -> Option<u64> {
        self.policy.as_ref().map(|p| p.weights().version)
    }

    fn reset(&mut self, _arm: usize, _seed: u64) {}

    fn act(&mut self, _arm: usize, obs: &Observation) -> Joints {
        self.policy
            .as_mut()
            .expect("SacAgent::act before any weights")
            .act(obs)
    }
}
