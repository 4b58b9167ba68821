//! Every message on the bus, declared once: the binary ones (postcard, behind the wire
//! version) and the JSON ones (metrics and scorecards, with `"schema"`).

use std::collections::BTreeMap;

use armprior_common::bounds::TransitionBounds;
use armprior_common::env::{ACTION_DIM, OBS_DIM};
use armprior_common::policy_net::PolicyWeights;
use armprior_common::scorecard::Scorecard;
use armprior_common::transition::{Transition, TransitionRef};
use serde::{Deserialize, Serialize};

use crate::keys::chunk;
use crate::wire::{Reject, RejectCounts};

/// How an actor's episode went, sent with the batch its last transition is in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeSummary {
    pub seed: u64,
    pub steps: u32,
    pub episode_return: f64,
    pub success: bool,
}

/// Transitions from one actor, column-wise (`obs` is `[len][obs_dim]`, and so on), with the
/// actor's sequence number so the learner counts what was lost instead of guessing.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TransitionBatch {
    pub actor: String,
    /// 0, 1, 2, ... per actor session.
    pub seq: u64,
    /// Transitions this actor session has sent, this batch's included: the learner counts
    /// what never arrived from the difference.
    pub sent: u64,
    /// Version of the policy that acted (0: random exploration before any weights).
    pub policy_version: u64,
    pub obs_dim: u32,
    pub action_dim: u32,
    pub obs: Vec<f32>,
    pub actions: Vec<f32>,
    pub rewards: Vec<f32>,
    pub next_obs: Vec<f32>,
    /// The episode ended in success.
    pub terminated: Vec<bool>,
    /// The episode hit its time limit.
    pub truncated: Vec<bool>,
    pub episodes: Vec<EpisodeSummary>,
}

impl TransitionBatch {
    pub fn new(actor: &str, seq: u64) -> Self {
        Self {
            actor: actor.to_owned(),
            seq,
            obs_dim: OBS_DIM as u32,
            action_dim: ACTION_DIM as u32,
            ..Self::default()
        }
    }

    pub fn len(&self) -> usize {
        self.rewards.len()
    }

    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }

    pub fn push(&mut self, t: &Transition) {
        self.obs.extend_from_slice(&t.obs);
        self.actions.extend_from_slice(&t.action);
        self.rewards.push(t.reward);
        self.next_obs.extend_from_slice(&t.next_obs);
        self.terminated.push(t.terminated);
        self.truncated.push(t.truncated);
    }

    /// The `i`-th transition, borrowed from the columns (after [`Self::validate`]).
    pub fn row(&self, i: usize) -> TransitionRef<'_> {
        TransitionRef {
            obs: &self.obs[i * OBS_DIM..(i + 1) * OBS_DIM],
            action: &self.actions[i * ACTION_DIM..(i + 1) * ACTION_DIM],
            reward: self.rewards[i],
            next_obs: &self.next_obs[i * OBS_DIM..(i + 1) * OBS_DIM],
            terminated: self.terminated[i],
            truncated: self.truncated[i],
        }
    }

    /// The first `n` transitions, borrowed.
    pub fn rows(&self, n: usize) -> impl Iterator<Item = TransitionRef<'_>> {
        (0..n.min(self.len())).map(|i| self.row(i))
    }

    /// Dimensions, column lengths, finiteness and action range, all checked before a single
    /// transition reaches a replay buffer.
    pub fn validate(&self) -> Result<(), Reject> {
        if chunk("actor", &self.actor).is_err() {
            return Err(Reject::BadValue(format!("actor id {:?}", self.actor)));
        }
        if self.obs_dim as usize != OBS_DIM || self.action_dim as usize != ACTION_DIM {
            return Err(Reject::WrongDimensions(format!(
                "obs {} and action {}, expected {OBS_DIM} and {ACTION_DIM}",
                self.obs_dim, self.action_dim
            )));
        }
        let n = self.rewards.len();
        if self.obs.len() != n * OBS_DIM
            || self.next_obs.len() != n * OBS_DIM
            || self.actions.len() != n * ACTION_DIM
            || self.terminated.len() != n
            || self.truncated.len() != n
        {
            return Err(Reject::WrongDimensions(format!(
                "columns of {}, {}, {}, {}, {} values for {n} rewards",
                self.obs.len(),
                self.actions.len(),
                self.next_obs.len(),
                self.terminated.len(),
                self.truncated.len()
            )));
        }
        let finite = |v: &[f32]| v.iter().all(|x| x.is_finite());
        if !(finite(&self.obs) && finite(&self.next_obs) && finite(&self.rewards)) {
            return Err(Reject::BadValue("NaN or infinity in a transition".into()));
        }
        if !self
            .actions
            .iter()
            .all(|a| a.is_finite() && (-1.0..=1.0).contains(a))
        {
            return Err(Reject::BadValue("action outside [-1, 1]".into()));
        }
        if self
            .terminated
            .iter()
            .zip(&self.truncated)
            .any(|(&term, &trunc)| term && trunc)
        {
            return Err(Reject::BadValue(
                "a transition both terminated and truncated".into(),
            ));
        }
        if !self.episodes.iter().all(|e| e.episode_return.is_finite()) {
            return Err(Reject::BadValue("non-finite episode return".into()));
        }
        Ok(())
    }
}

impl TransitionBatch {
    /// The most bytes an encoded batch from a real actor takes: `transitions` of them (the
    /// config's `bus.batch_transitions`; an actor also sends early, never more), an episode
    /// summary per arm, and a 64-character actor id, doubled for slack. The learner drops
    /// larger payloads unread.
    pub fn max_encoded_len(transitions: usize, arms: usize) -> usize {
        // Postcard: f32 are 4 bytes, bools 1, lengths and integers varints (at most 10).
        let transition = (2 * OBS_DIM + ACTION_DIM + 1) * 4 + 2;
        let summary = 10 + 5 + 8 + 1;
        let header = 2 + 1 + 64 + 4 * 10 + 2 * 5 + 7 * 10;
        2 * (header + transitions * transition + arms * summary)
    }

    /// [`Self::validate`], then every reward and observation against what the run's task
    /// can produce ([`TransitionBounds`]): values a real actor never sends are refused as
    /// bad values, so the replay and the networks stay finite.
    pub fn validate_within(&self, bounds: &TransitionBounds) -> Result<(), Reject> {
        self.validate()?;
        for (i, t) in self.rows(self.len()).enumerate() {
            bounds
                .check_reward(t.reward)
                .and_then(|()| bounds.check_observation(t.obs))
                .and_then(|()| bounds.check_observation(t.next_obs))
                .map_err(|why| Reject::BadValue(format!("transition {i}: {why}")))?;
        }
        Ok(())
    }
}

/// What every learner message that can change a receiver's state carries: the learner's
/// session (believed only while that learner is up), and for weights their version, age and
/// whether they are the run's last.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Stamp<'a> {
    pub learner: &'a str,
    pub version: u64,
    pub env_steps: u64,
    pub last: bool,
}

/// A weights or model message, as the [`crate::gate::WeightsGate`] checks it.
pub trait Stamped {
    fn stamp(&self) -> Stamp<'_>;
}

/// The learner's policy, published every `sac.weight_publish_period` updates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WeightsMessage {
    /// The publishing learner's Zenoh session id.
    pub learner: String,
    /// Transitions the learner had taken in when it exported these weights.
    pub env_steps: u64,
    /// True for the run's last weights: actors stop, evaluators write the final scorecard.
    pub last: bool,
    pub policy: PolicyWeights,
}

/// One named tensor of a model, row-major.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NamedTensor {
    pub name: String,
    pub shape: Vec<u32>,
    pub data: Vec<f32>,
}

/// The PlaNet world model, published every `planet.train.weight_publish_period` training steps. The
/// receiver checks every name and shape against its own model and every value for finiteness.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelMessage {
    /// The publishing trainer's Zenoh session id.
    pub learner: String,
    /// Training steps taken when the model was exported: its version.
    pub version: u64,
    /// Transitions the trainer had taken in.
    pub env_steps: u64,
    /// True for the run's last model.
    pub last: bool,
    pub tensors: Vec<NamedTensor>,
}

/// The learner's acknowledgements, published every `bus.progress_period`: for each actor,
/// one past the last sequence number it took in. Actors wait when too far ahead (flow
/// control).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Progress {
    /// The learner's Zenoh session id: actors believe `done` and the acknowledgements only
    /// from a live learner.
    pub learner: String,
    pub env_steps: u64,
    pub updates: u64,
    /// (actor id, one past the last sequence number taken in from it).
    pub acked: Vec<(String, u64)>,
    /// The run reached its step budget.
    pub done: bool,
}

impl Stamped for WeightsMessage {
    fn stamp(&self) -> Stamp<'_> {
        Stamp {
            learner: &self.learner,
            version: self.policy.version,
            env_steps: self.env_steps,
            last: self.last,
        }
    }
}

impl Stamped for ModelMessage {
    fn stamp(&self) -> Stamp<'_> {
        Stamp {
            learner: &self.learner,
            version: self.version,
            env_steps: self.env_steps,
            last: self.last,
        }
    }
}

/// The learner's answer to a config query on `armprior/<run>/config`, postcard, sealed
/// ([`crate::trust::Sealed`]) and signed with the run's key where the learner has one: the
/// run it is for and the learner session that serves it travel inside the signature, so a
/// receiver takes it only for its own run and only from a live learner.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ConfigMessage {
    pub run: String,
    /// The serving learner's Zenoh session id.
    pub learner: String,
    /// The resolved config, TOML.
    pub toml: String,
}

/// Live metrics of the learner, JSON on `armprior/<run>/metrics/learner/<id>`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LearnerMetrics {
    pub schema: u32,
    pub run: String,
    pub role: String,
    pub id: String,
    pub seconds: f64,
    pub env_steps: u64,
    pub updates: u64,
    pub updates_per_second: f64,
    /// Transitions taken in per second over the last curve row.
    pub transitions_per_second: f64,
    /// Transition messages refused, in all.
    pub batches_rejected: u64,
    /// The same, by kind.
    pub rejected: RejectCounts,
    /// Batches lost in transit, from gaps in the actors' sequence numbers.
    pub batches_lost: u64,
    /// Transitions actors stepped that never arrived: those of lost batches, and those an
    /// actor that went away (killed) had counted in its metrics but not yet sent.
    pub transitions_lost: u64,
    /// Samples the transitions inbox dropped: full (in messages or in bytes), or a payload
    /// larger than a real batch can be.
    pub inbox_dropped: u64,
    pub buffer_size: u64,
    /// `sac` or `planet`.
    pub algo: String,
    /// The algorithm's training statistics over the last curve row, by name: each one's mean
    /// over the row's updates, `*_max` their largest (SAC: `losses/critic`, `losses/actor`,
    /// `losses/alpha`, `alpha`, `entropy`, `cost_scale`; PlaNet: `losses/observation`,
    /// `losses/reward`, `losses/kl`, `kl`, `grad_norm`, `grad_norm_max`, and `losses/value`
    /// with `planet.model.terminal_value`).
    pub losses: BTreeMap<String, f64>,
    pub episodes: u64,
    pub episode_return: f64,
    pub success_rate: f64,
    /// Actors taking part now: the learner has taken in from them and has not seen them
    /// leave (live between curve rows).
    pub actors: u64,
}

/// Live metrics of one actor, JSON on `armprior/<run>/metrics/actor/<id>`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ActorMetrics {
    pub schema: u32,
    pub run: String,
    pub role: String,
    pub id: String,
    pub seconds: f64,
    pub env_steps: u64,
    pub episodes: u64,
    pub success_rate: f64,
    pub policy_version: u64,
    pub weights_rejected: u64,
    pub rejected: RejectCounts,
    /// Samples its inboxes (weights, cost weights, progress) dropped: full, or oversized.
    #[serde(default)]
    pub inbox_dropped: u64,
    /// Seconds spent waiting for the learner (flow control).
    pub waiting_seconds: f64,
}

/// Live metrics of one evaluator, JSON on `armprior/<run>/metrics/evaluator/<id>`, sent after
/// every scorecard.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EvaluatorMetrics {
    pub schema: u32,
    pub run: String,
    pub role: String,
    pub id: String,
    /// Scorecards written so far.
    pub scored: u64,
    pub policy_version: u64,
    pub env_steps: u64,
    pub success_rate: f64,
    /// The decision-time costs of the last scorecard (`none` for SAC).
    pub planner_costs: String,
    /// Weights and cost-weight messages refused, by kind.
    pub rejected: RejectCounts,
    /// Samples its inboxes (weights, cost weights) dropped: full, or oversized.
    #[serde(default)]
    pub inbox_dropped: u64,
}

/// What an evaluator publishes for one policy version on
/// `armprior/<run>/scorecards/<policy_version>`: JSON, readable by any Zenoh client.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScorecardMessage {
    pub schema: u32,
    pub run: String,
    pub policy_version: u64,
    pub env_steps: u64,
    /// The run's final policy.
    pub last: bool,
    /// The decision-time cost weights a planner scored with (`none` for SAC, whose costs
    /// are in its training reward).
    #[serde(default)]
    pub planner_costs: String,
    pub success_rate: f64,
    /// The policy's row beside the human (and, for the last version, random) rows.
    pub scorecard: Scorecard,
}

impl ScorecardMessage {
    /// A scorecard message off the bus; `None` unless it parses and its success rate is a
    /// rate.
    pub fn from_json(bytes: &[u8]) -> Option<Self> {
        let card: Self = serde_json::from_slice(bytes).ok()?;
        (card.success_rate.is_finite() && (0.0..=1.0).contains(&card.success_rate)).then_some(card)
    }

    /// Scored with decision-time costs (a planner rescored on an operator's request), so not
    /// a point of the run's own learning curve. An older card without the field had none.
    pub fn scored_with_planner_costs(&self) -> bool {
        !matches!(self.planner_costs.as_str(), "none" | "")
    }
}

/// One trial's latest scorecard in a sweep's live table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepTrialStatus {
    pub id: String,
    /// Nothing heard from it yet.
    pub seen: bool,
    pub policy_version: u64,
    pub env_steps: u64,
    pub success_rate: f64,
    /// Its final policy's scorecard.
    pub last: bool,
    /// Each metric's mean over the grid, by name.
    pub metrics: BTreeMap<String, f64>,
}

/// A sweep's live table, built from its trials' scorecards as they come in and published on
/// [`crate::keys::sweep_table`] (`armprior watch --sweep DIR` prints it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepTable {
    pub schema: u32,
    pub sweep: String,
    pub trials: Vec<SweepTrialStatus>,
    /// Scorecards refused: not a scorecard, or from a run that is none of the sweep's trials.
    pub rejected: u64,
    /// The same table as Markdown.
    pub markdown: String,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::wire::{decode, encode};

    fn transition(x: f32, terminated: bool, truncated: bool) -> Transition {
        Transition {
            obs: [x; OBS_DIM],
            action: [0.5, -0.5, 0.0],
            reward: 0.01,
            next_obs: [x + 1.0; OBS_DIM],
            terminated,
            truncated,
        }
    }

    #[test]
    fn batch_round_trips_through_the_wire_format_with_both_ends() {
        let mut batch = TransitionBatch::new("a0", 7);
        batch.push(&transition(0.5, true, false));
        batch.push(&transition(1.5, false, true));
        batch.episodes.push(EpisodeSummary {
            seed: 3,
            steps: 2,
            episode_return: 0.4,
            success: true,
        });
        let back: TransitionBatch = decode(&encode(&batch)).unwrap();
        assert_eq!(back, batch);
        back.validate().unwrap();
        assert_eq!(back.row(0), transition(0.5, true, false).as_ref());
        // The time limit survives the wire: the learner, not the actor, decides what it means.
        assert_eq!(back.row(1), transition(1.5, false, true).as_ref());
        assert_eq!(back.rows(5).count(), 2);
    }

    #[test]
    fn a_full_batch_encodes_within_its_bound() {
        let mut batch = TransitionBatch::new(&"a".repeat(64), u64::MAX);
        batch.policy_version = u64::MAX;
        for _ in 0..32 {
            batch.push(&transition(0.5, false, false));
        }
        for _ in 0..4 {
            batch.episodes.push(EpisodeSummary {
                seed: u64::MAX,
                steps: u32::MAX,
                episode_return: 0.5,
                success: true,
            });
        }
        let len = crate::wire::encode(&batch).len();
        let bound = TransitionBatch::max_encoded_len(32, 4);
        // Within the bound, and the bound not far above (it is doubled for slack).
        assert!(len <= bound && 3 * len > bound, "{len} against {bound}");
    }

    #[test]
    fn validate_refuses_wrong_dimensions_and_nan() {
        let mut batch = TransitionBatch::new("a0", 0);
        batch.push(&transition(0.5, false, false));
        let mut short = batch.clone();
        short.obs.pop();
        assert!(matches!(short.validate(), Err(Reject::WrongDimensions(_))));
        let mut no_truncated = batch.clone();
        no_truncated.truncated.clear();
        assert!(matches!(
            no_truncated.validate(),
            Err(Reject::WrongDimensions(_))
        ));
        let mut dims = batch.clone();
        dims.obs_dim = 20;
        assert!(matches!(dims.validate(), Err(Reject::WrongDimensions(_))));
        let mut nan = batch.clone();
        nan.rewards[0] = f32::NAN;
        assert!(matches!(nan.validate(), Err(Reject::BadValue(_))));
        let mut both = batch.clone();
        both.terminated[0] = true;
        both.truncated[0] = true;
        assert!(matches!(both.validate(), Err(Reject::BadValue(_))));
        let mut wide = batch;
        wide.actions[0] = 2.0;
        assert!(matches!(wide.validate(), Err(Reject::BadValue(_))));
    }

    #[test]
    fn scorecard_messages_parse_only_with_a_rate() {
        let card = ScorecardMessage {
            schema: 1,
            run: "r".into(),
            policy_version: 3,
            env_steps: 100,
            last: false,
            planner_costs: "none".into(),
            success_rate: 0.75,
            scorecard: Scorecard::with_human([]),
        };
        let json = serde_json::to_vec(&card).unwrap();
        assert_eq!(ScorecardMessage::from_json(&json), Some(card.clone()));
        let mut bad = card;
        bad.success_rate = 1.5;
        assert_eq!(
            ScorecardMessage::from_json(&serde_json::to_vec(&bad).unwrap()),
            None
        );
        assert_eq!(ScorecardMessage::from_json(b"{}"), None);
    }

    #[test]
    fn only_a_card_scored_with_named_planner_costs_is_off_the_learning_curve() {
        let mut value = serde_json::to_value(ScorecardMessage {
            schema: 1,
            run: "r".into(),
            policy_version: 3,
            env_steps: 100,
            last: false,
            planner_costs: "energy=0.1".into(),
            success_rate: 0.75,
            scorecard: Scorecard::with_human([]),
        })
        .unwrap();
        let card = |v: &serde_json::Value| ScorecardMessage::from_json(v.to_string().as_bytes());
        assert!(card(&value).unwrap().scored_with_planner_costs());
        value["planner_costs"] = "none".into();
        assert!(!card(&value).unwrap().scored_with_planner_costs());
        // Written before the field existed.
        value.as_object_mut().unwrap().remove("planner_costs");
        assert!(!card(&value).unwrap().scored_with_planner_costs());
    }
}
