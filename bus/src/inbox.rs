//! Receiving: subscribers whose Zenoh callbacks only copy the sample into a bounded
//! [`Inbox`] (`try_send`, drops counted), so a slow role never stalls the transport. The
//! bound is in messages and in bytes ([`InboxLimits`]): a flood of large puts cannot grow a
//! role's memory past it, and a single message over the per-message limit is dropped before
//! it is queued.

use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError};
use std::sync::Arc;
use std::time::Duration;

use armprior_common::config::Algo;
use zenoh::Wait as _;

use crate::error::zenoh_error;
use crate::keys::Keys;
use crate::Result;

/// A sample a subscriber callback handed over: (key expression, payload).
pub type Envelope = (String, Vec<u8>);

/// How much an inbox holds before it drops (and counts) new samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InboxLimits {
    /// Messages queued.
    pub messages: usize,
    /// Payload bytes queued, over all messages.
    pub bytes: usize,
    /// Bytes of one payload; larger ones are dropped unread.
    pub message_bytes: usize,
}

/// The byte limits of an inbox given only a message count: 64 MiB queued, 16 MiB a message
/// (PlaNet's default model is about 2 MB, SAC's policy 80 kB).
impl From<usize> for InboxLimits {
    fn from(messages: usize) -> Self {
        Self {
            messages,
            bytes: 64 << 20,
            message_bytes: 16 << 20,
        }
    }
}

/// What the callback side shares with the inbox: bytes queued and drops by cause.
#[derive(Default)]
struct Gauge {
    queued_bytes: AtomicUsize,
    dropped_full: AtomicU64,
    dropped_oversize: AtomicU64,
}

/// The sending side, called from the Zenoh callback: never blocks.
struct Gate {
    tx: SyncSender<Envelope>,
    gauge: Arc<Gauge>,
    limits: InboxLimits,
}

impl Gate {
    /// Queues the sample if it fits every limit, else counts the drop.
    fn offer(&self, key: &str, payload: &[u8]) {
        let size = payload.len();
        if size > self.limits.message_bytes {
            self.gauge.dropped_oversize.fetch_add(1, Ordering::Relaxed);
            return;
        }
        let queued = self.gauge.queued_bytes.fetch_add(size, Ordering::AcqRel);
        if queued + size > self.limits.bytes {
            self.gauge.queued_bytes.fetch_sub(size, Ordering::AcqRel);
            self.gauge.dropped_full.fetch_add(1, Ordering::Relaxed);
            return;
        }
        if let Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) =
            self.tx.try_send((key.to_owned(), payload.to_vec()))
        {
            self.gauge.queued_bytes.fetch_sub(size, Ordering::AcqRel);
            self.gauge.dropped_full.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// The receiving end of a bounded hand-off from a Zenoh callback.
pub struct Inbox {
    rx: Receiver<Envelope>,
    gauge: Arc<Gauge>,
}

impl Inbox {
    /// A sender for a subscriber callback (it never blocks; a full inbox or an oversized
    /// payload counts a drop) and its inbox.
    pub fn bounded(limits: InboxLimits) -> (impl Fn(zenoh::sample::Sample) + Send + Sync, Self) {
        let (gate, inbox) = Self::gate(limits);
        let callback = move |sample: zenoh::sample::Sample| {
            gate.offer(sample.key_expr().as_str(), &sample.payload().to_bytes());
        };
        (callback, inbox)
    }

    fn gate(limits: InboxLimits) -> (Gate, Self) {
        let (tx, rx) = std::sync::mpsc::sync_channel(limits.messages);
        let gauge = Arc::new(Gauge::default());
        let gate = Gate {
            tx,
            gauge: gauge.clone(),
            limits,
        };
        (gate, Self { rx, gauge })
    }

    fn taken(&self, envelope: Envelope) -> Envelope {
        self.gauge
            .queued_bytes
            .fetch_sub(envelope.1.len(), Ordering::AcqRel);
        envelope
    }

    pub fn try_recv(&self) -> Option<Envelope> {
        self.rx.try_recv().ok().map(|e| self.taken(e))
    }

    /// The next sample, waiting at most `timeout`; `None` on timeout or when the
    /// subscriber is gone.
    pub fn recv_timeout(&self, timeout: Duration) -> Option<Envelope> {
        self.rx.recv_timeout(timeout).ok().map(|e| self.taken(e))
    }

    /// The newest sample waiting (older ones are skipped), waiting at most `timeout` for one.
    pub fn newest(&self, timeout: Duration) -> Option<Envelope> {
        let mut newest = self.recv_timeout(timeout)?;
        while let Some(later) = self.try_recv() {
            newest = later;
        }
        Some(newest)
    }

    /// Samples dropped: the inbox was full (in messages or bytes), or the payload was over
    /// the per-message limit.
    pub fn dropped(&self) -> u64 {
        self.dropped_full() + self.dropped_oversize()
    }

    /// Samples that found the inbox full, in messages or in bytes.
    pub fn dropped_full(&self) -> u64 {
        self.gauge.dropped_full.load(Ordering::Relaxed)
    }

    /// Samples over the per-message limit.
    pub fn dropped_oversize(&self) -> u64 {
        self.gauge.dropped_oversize.load(Ordering::Relaxed)
    }

    /// Payload bytes queued now.
    pub fn queued_bytes(&self) -> usize {
        self.gauge.queued_bytes.load(Ordering::Relaxed)
    }
}

/// A live subscription and its inbox; dropping it unsubscribes.
pub struct Subscription<S> {
    _subscriber: S,
    pub inbox: Inbox,
}

impl<S> std::ops::Deref for Subscription<S> {
    type Target = Inbox;
    fn deref(&self) -> &Inbox {
        &self.inbox
    }
}

/// Subscribes to `key` (any key expression); samples land in a bounded [`Inbox`].
pub fn subscribe(
    session: &zenoh::Session,
    key: &str,
    limits: impl Into<InboxLimits>,
) -> Result<Subscription<zenoh::pubsub::Subscriber<()>>> {
    let (callback, inbox) = Inbox::bounded(limits.into());
    let subscriber = session
        .declare_subscriber(key.to_owned())
        .callback(callback)
        .wait()
        .map_err(zenoh_error(format!("subscribing to {key}")))?;
    Ok(Subscription {
        _subscriber: subscriber,
        inbox,
    })
}

/// Subscribes to the run's weights with history: a subscriber that joins late gets the
/// learner's cached last weights at once.
pub fn subscribe_weights(
    session: &zenoh::Session,
    keys: &Keys,
    algo: Algo,
    limits: impl Into<InboxLimits>,
) -> Result<Subscription<zenoh_ext::AdvancedSubscriber<()>>> {
    use zenoh_ext::AdvancedSubscriberBuilderExt as _;
    let (callback, inbox) = Inbox::bounded(limits.into());
    let subscriber = session
        .declare_subscriber(keys.weights(algo))
        .history(
            zenoh_ext::HistoryConfig::default()
                .detect_late_publishers()
                .max_samples(1),
        )
        .callback(callback)
        .wait()
        .map_err(zenoh_error(format!(
            "subscribing to {}",
            keys.weights(algo)
        )))?;
    Ok(Subscription {
        _subscriber: subscriber,
        inbox,
    })
}

/// Calls `on_change(key, up)` as roles of the run come up (`up`: their liveliness token was
/// declared; those already up are reported at once) and go away, while the returned
/// subscriber lives.
pub fn watch_alive(
    session: &zenoh::Session,
    keys: &Keys,
    on_change: impl Fn(&str, bool) + Send + Sync + 'static,
) -> Result<zenoh::pubsub::Subscriber<()>> {
    session
        .liveliness()
        .declare_subscriber(keys.all_alive())
        .history(true)
        .callback(move |sample| {
            let up = sample.kind() == zenoh::sample::SampleKind::Put;
            on_change(sample.key_expr().as_str(), up);
        })
        .wait()
        .map_err(zenoh_error("subscribing to liveliness"))
}

/// Roles of one kind coming up and going away, as a bounded queue of `(id, up)`: what the
/// learner uses to notice a killed actor.
pub struct Roster {
    rx: Receiver<(String, bool)>,
    _subscriber: zenoh::pubsub::Subscriber<()>,
}

impl Roster {
    /// The next change, if one is waiting.
    pub fn try_recv(&self) -> Option<(String, bool)> {
        self.rx.try_recv().ok()
    }
}

/// Calls `on_change(id, up)` as the liveliness tokens of `role`
/// (`armprior/<run>/alive/<role>/<id>`) come up (those already up at once) and go away, while
/// the returned subscriber lives.
pub fn watch_role_with(
    session: &zenoh::Session,
    keys: &Keys,
    role: &str,
    on_change: impl Fn(&str, bool) + Send + Sync + 'static,
) -> Result<zenoh::pubsub::Subscriber<()>> {
    let prefix = keys.alive(role, "");
    session
        .liveliness()
        .declare_subscriber(keys.alive(role, "*"))
        .history(true)
        .callback(move |sample| {
            if let Some(id) = sample.key_expr().as_str().strip_prefix(&prefix) {
                on_change(id, sample.kind() == zenoh::sample::SampleKind::Put);
            }
        })
        .wait()
        .map_err(zenoh_error(format!(
            "subscribing to the {role}s' liveliness"
        )))
}

/// Watches the liveliness tokens of `role`; a change that does not fit the queue (1024) is
/// dropped, so a flood of tokens cannot grow the role.
pub fn watch_role(session: &zenoh::Session, keys: &Keys, role: &str) -> Result<Roster> {
    let (tx, rx) = std::sync::mpsc::sync_channel(1024);
    let subscriber = watch_role_with(session, keys, role, move |id, up| {
        let _ = tx.try_send((id.to_owned(), up));
    })?;
    Ok(Roster {
        rx,
        _subscriber: subscriber,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_flood_is_bounded_in_bytes_and_oversized_messages_never_queue() {
        let limits = InboxLimits {
            messages: 1000,
            bytes: 10_000,
            message_bytes: 4_000,
        };
        let (gate, inbox) = Inbox::gate(limits);
        // 20 puts of 3000 bytes: 3 fit in 10000 bytes (9000), the other 17 are dropped.
        for _ in 0..20 {
            gate.offer("k", &[7; 3000]);
        }
        // One of 5000 bytes: over the per-message limit, dropped unread.
        gate.offer("k", &[7; 5000]);
        assert_eq!(inbox.queued_bytes(), 9000);
        assert_eq!((inbox.dropped_full(), inbox.dropped_oversize()), (17, 1));
        // Taking one frees its bytes for the next.
        let (key, payload) = inbox.try_recv().unwrap();
        assert_eq!((key.as_str(), payload.len()), ("k", 3000));
        assert_eq!(inbox.queued_bytes(), 6000);
        gate.offer("k", &[7; 3000]);
        assert_eq!(inbox.queued_bytes(), 9000);
        assert_eq!(inbox.dropped(), 18);
    }

    #[test]
    fn the_message_count_still_bounds_small_messages() {
        let (gate, inbox) = Inbox::gate(InboxLimits::from(2));
        for _ in 0..5 {
            gate.offer("k", b"x");
        }
        assert_eq!((inbox.dropped_full(), inbox.queued_bytes()), (3, 2));
    }
}
