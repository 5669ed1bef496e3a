//! One key's subscription as a remote tool reads it: the bridge's envelopes in arrival order,
//! each with what its `seq` says about the ones before it (`pneuma-logger record --remote`,
//! `pneuma-supervisor --remote watch`).

use serde::de::DeserializeOwned;
use zenoh::handlers::{RingChannel, RingChannelHandler};
use zenoh::pubsub::Subscriber;
use zenoh::sample::Sample;
use zenoh::{Session, Wait};

use crate::gaps::{GapCounter, GapStats, Observation};
use crate::remote::wire::Envelope;

/// A subscription that could not be declared.
#[derive(Debug, thiserror::Error)]
#[error("cannot subscribe to {key}: {reason}")]
pub struct SubscribeError {
    /// The key.
    pub key: String,
    /// zenoh's reason.
    pub reason: String,
}

/// What [`Inbox::try_next`] took off the queue.
#[derive(Debug, Clone, PartialEq)]
pub enum Received<T> {
    /// A message, and what its `seq` says (in order, after a gap, after a bridge restart).
    Message {
        /// The envelope.
        envelope: Envelope<T>,
        /// Its `seq` against the one before.
        observation: Observation,
    },
    /// A payload that is not an envelope of `T` (not counted in the gaps).
    Undecodable,
}

/// One key's subscription and the gaps in its `seq`.
pub struct Inbox {
    key: String,
    subscriber: Subscriber<RingChannelHandler<Sample>>,
    gaps: GapCounter,
}

impl Inbox {
    /// Subscribes to `key`, queueing up to `capacity` messages between two reads. When the
    /// reader falls behind the oldest queued message is dropped, so zenoh's receive task never
    /// waits for it; a drop shows as a gap.
    pub fn open(session: &Session, key: String, capacity: usize) -> Result<Self, SubscribeError> {
        let subscriber = session
            .declare_subscriber(key.clone())
            .with(RingChannel::new(capacity))
            .wait()
            .map_err(|error| SubscribeError {
                key: key.clone(),
                reason: error.to_string(),
            })?;
        Ok(Self {
            key,
            subscriber,
            gaps: GapCounter::default(),
        })
    }

    /// The key subscribed to.
    pub fn key(&self) -> &str {
        &self.key
    }

    /// The next queued message, `None` when the queue is empty.
    pub fn try_next<T: DeserializeOwned>(&mut self) -> Option<Received<T>> {
        let sample = self.subscriber.try_recv().ok()??;
        Some(
            match serde_json::from_slice::<Envelope<T>>(&sample.payload().to_bytes()) {
                Ok(envelope) => Received::Message {
                    observation: self.gaps.observe(envelope.seq),
                    envelope,
                },
                Err(_) => Received::Undecodable,
            },
        )
    }

    /// The gaps so far.
    pub fn gaps(&self) -> GapStats {
        self.gaps.stats()
    }
}
