//! Receiving: subscribers whose Zenoh callbacks only copy the sample into a bounded
//! [`Inbox`] (`try_send`, drops counted), so a slow role never stalls the transport.

use std::sync::atomic::{AtomicU64, Ordering};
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

/// The receiving end of a bounded hand-off from a Zenoh callback.
pub struct Inbox {
    rx: Receiver<Envelope>,
    dropped: Arc<AtomicU64>,
}

impl Inbox {
    /// A sender for a subscriber callback (it never blocks; a full inbox counts a drop) and
    /// its inbox.
    pub fn bounded(capacity: usize) -> (impl Fn(zenoh::sample::Sample) + Send + Sync, Self) {
        let (tx, rx): (SyncSender<Envelope>, _) = std::sync::mpsc::sync_channel(capacity);
        let dropped = Arc::new(AtomicU64::new(0));
        let counter = dropped.clone();
        let callback = move |sample: zenoh::sample::Sample| {
            let envelope = (
                sample.key_expr().as_str().to_owned(),
                sample.payload().to_bytes().into_owned(),
            );
            if let Err(TrySendError::Full(_)) = tx.try_send(envelope) {
                counter.fetch_add(1, Ordering::Relaxed);
            }
        };
        (callback, Self { rx, dropped })
    }

    pub fn try_recv(&self) -> Option<Envelope> {
        self.rx.try_recv().ok()
    }

    /// The next sample, waiting at most `timeout`; `None` on timeout or when the
    /// subscriber is gone.
    pub fn recv_timeout(&self, timeout: Duration) -> Option<Envelope> {
        self.rx.recv_timeout(timeout).ok()
    }

    /// The newest sample waiting (older ones are skipped), waiting at most `timeout` for one.
    pub fn newest(&self, timeout: Duration) -> Option<Envelope> {
        let mut newest = self.recv_timeout(timeout)?;
        while let Some(later) = self.try_recv() {
            newest = later;
        }
        Some(newest)
    }

    /// Samples that found the inbox full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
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
    capacity: usize,
) -> Result<Subscription<zenoh::pubsub::Subscriber<()>>> {
    let (callback, inbox) = Inbox::bounded(capacity);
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
    capacity: usize,
) -> Result<Subscription<zenoh_ext::AdvancedSubscriber<()>>> {
    use zenoh_ext::AdvancedSubscriberBuilderExt as _;
    let (callback, inbox) = Inbox::bounded(capacity);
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
