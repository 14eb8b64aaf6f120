//! `MockPeer`: stands in for the other actors when one actor is tested alone, over a real
//! Zenoh session (its own, connected over loopback, or shared).

use std::time::Duration;

use hri_protocol::{codec, Envelope, Message, RobotId, Service, Topic};
use tokio::sync::mpsc;

use crate::{config, Bus, BusError, Node, Subscription};

/// How long the mock waits for the actor's subscriptions to reach it before sending.
pub const MATCH_WAIT: Duration = Duration::from_secs(5);

/// What a test expected and did not get.
#[derive(Debug, thiserror::Error)]
pub enum MockError {
    #[error("expected a message on {key} within {waited_ms} ms, got none")]
    Timeout { key: String, waited_ms: u64 },
    #[error("expected silence on {key}, got {got}")]
    Unexpected { key: String, got: String },
    #[error(transparent)]
    Bus(#[from] BusError),
}

/// A test peer on the bus: publishes what the actor under test consumes and waits for what
/// it should produce.
#[derive(Debug)]
pub struct MockPeer {
    bus: Bus,
    node: Node,
    owns_session: bool,
}

impl MockPeer {
    /// Opens its own session with `config` (e.g. [`config::loopback_peer`] connecting to the
    /// actor's session), so every message really crosses a Zenoh link.
    pub async fn open(config: zenoh::Config, robot: RobotId) -> Result<Self, BusError> {
        let bus = Bus::open(config, robot).await?;
        let node = bus.node("mock-peer")?;
        Ok(Self { bus, node, owns_session: true })
    }

    /// Opens a session that connects to a loopback peer listening on `port`.
    pub async fn connect_loopback(port: u16, robot: RobotId) -> Result<Self, BusError> {
        Self::open(config::loopback_peer(None, &[port])?, robot).await
    }

    /// Shares an existing session.
    pub fn on(bus: &Bus) -> Result<Self, BusError> {
        Ok(Self { bus: bus.clone(), node: bus.node("mock-peer")?, owns_session: false })
    }

    pub fn node(&self) -> &Node {
        &self.node
    }

    pub fn robot(&self) -> &RobotId {
        self.bus.robot()
    }

    /// Publishes one message on `topic`, first waiting (up to [`MATCH_WAIT`]) for a
    /// subscriber so that a test's first message is not lost to declaration propagation.
    pub async fn publish<M: Message>(&self, topic: &Topic<M>, body: &M) -> Result<(), BusError> {
        let publisher = self.node.publisher(topic).await?;
        publisher.wait_matched(MATCH_WAIT).await?;
        publisher.publish(body).await
    }

    /// Publishes arbitrary bytes on `key`, to test how an actor copes with garbage.
    pub async fn publish_raw(&self, key: &str, bytes: Vec<u8>) -> Result<(), BusError> {
        let publisher = self.bus.session().declare_publisher(key.to_owned()).await.map_err(BusError::zenoh)?;
        let deadline = tokio::time::Instant::now() + MATCH_WAIT;
        while !publisher.matching_status().await.map_err(BusError::zenoh)?.matching() && tokio::time::Instant::now() < deadline {
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
        publisher.put(bytes).await.map_err(BusError::zenoh)
    }

    /// Publishes an envelope built by hand (another version, another sender).
    pub async fn publish_envelope<M: Message>(&self, topic: &Topic<M>, env: &Envelope<M>) -> Result<(), BusError> {
        self.publish_raw(topic.key(), codec::encode(env)?).await
    }

    /// Starts collecting messages on `topic`; call before triggering them.
    pub async fn expect<M: Message>(&self, topic: &Topic<M>) -> Result<Expect<M>, BusError> {
        let (tx, rx) = mpsc::unbounded_channel();
        let sub = self.node.subscribe_with(topic, move |env| tx.send(env).is_ok()).await?;
        Ok(Expect { key: topic.key().to_owned(), rx, _sub: sub })
    }

    /// Answers queries on `svc` with `f`, standing in for the actor that owns it.
    pub async fn serve<Q, R, F>(&self, svc: &Service<Q, R>, f: F) -> Result<Subscription, BusError>
    where
        Q: Message,
        R: Message,
        F: Fn(Q) -> Result<R, String> + Send + Sync + 'static,
    {
        self.node.serve_fn(svc, move |env| std::future::ready(f(env.body))).await
    }

    /// Sends a query as the actor's peers would, once some peer serves it.
    pub async fn query<Q: Message, R: Message>(&self, svc: &Service<Q, R>, body: &Q, timeout: Duration) -> Result<R, BusError> {
        self.node.wait_for_service(svc, MATCH_WAIT).await?;
        Ok(self.node.query(svc, body, timeout).await?.body)
    }

    /// Closes the session if this peer opened it.
    pub async fn close(self) -> Result<(), BusError> {
        if self.owns_session {
            self.bus.close().await?;
        }
        Ok(())
    }
}

/// Messages collected on one key.
#[derive(Debug)]
pub struct Expect<M> {
    key: String,
    rx: mpsc::UnboundedReceiver<Envelope<M>>,
    _sub: Subscription,
}

impl<M: Message> Expect<M> {
    /// The next message, or an error after `timeout`.
    pub async fn next(&mut self, timeout: Duration) -> Result<Envelope<M>, MockError> {
        match tokio::time::timeout(timeout, self.rx.recv()).await {
            Ok(Some(env)) => Ok(env),
            _ => Err(self.timeout(timeout)),
        }
    }

    /// The next message for which `pred` holds, skipping others, within `timeout` in all.
    pub async fn next_matching(&mut self, timeout: Duration, pred: impl Fn(&M) -> bool) -> Result<Envelope<M>, MockError> {
        let deadline = tokio::time::Instant::now() + timeout;
        loop {
            match tokio::time::timeout_at(deadline, self.rx.recv()).await {
                Ok(Some(env)) if pred(&env.body) => return Ok(env),
                Ok(Some(_)) => continue,
                _ => return Err(self.timeout(timeout)),
            }
        }
    }

    /// Succeeds when nothing arrives for `quiet`.
    pub async fn none_within(&mut self, quiet: Duration) -> Result<(), MockError> {
        match tokio::time::timeout(quiet, self.rx.recv()).await {
            Ok(Some(env)) => Err(MockError::Unexpected { key: self.key.clone(), got: format!("{:?}", env.body) }),
            _ => Ok(()),
        }
    }

    fn timeout(&self, waited: Duration) -> MockError {
        MockError::Timeout { key: self.key.clone(), waited_ms: u64::try_from(waited.as_millis()).unwrap_or(u64::MAX) }
    }
}
