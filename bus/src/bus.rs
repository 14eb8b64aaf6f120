//! The session, per-actor nodes, typed publishers, subscriptions and queries.

use std::collections::BTreeMap;
use std::marker::PhantomData;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use hri_protocol::envelope::now_ns;
use hri_protocol::{
    codec, keys, ActorName, ActorStatus, CodecError, Delivery, Envelope, Message, RobotId, Service, SizeClass, Topic,
};
use ractor::{ActorRef, RpcReplyPort};
use tracing::{debug, warn};
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::Sample;

use crate::counters::KeyStats;
use crate::BusError;

/// One Zenoh session shared by every actor of a process. Cheap to clone.
#[derive(Clone)]
pub struct Bus {
    inner: Arc<Inner>,
}

struct Inner {
    session: zenoh::Session,
    robot: RobotId,
    registry: Mutex<BTreeMap<String, ActorEntry>>,
}

#[derive(Default)]
struct ActorEntry {
    keys: BTreeMap<String, Arc<KeyStats>>,
    restarts: u32,
    parked: Option<String>,
}

impl std::fmt::Debug for Bus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bus").field("robot", &self.inner.robot).finish_non_exhaustive()
    }
}

impl Bus {
    /// Opens a Zenoh session for `robot`.
    pub async fn open(config: zenoh::Config, robot: RobotId) -> Result<Self, BusError> {
        let session = zenoh::open(config).await.map_err(BusError::zenoh)?;
        Ok(Self { inner: Arc::new(Inner { session, robot, registry: Mutex::new(BTreeMap::new()) }) })
    }

    pub fn robot(&self) -> &RobotId {
        &self.inner.robot
    }

    /// The same Zenoh session speaking for another robot (a GPU host serving a fleet): its
    /// own keys `hri/<robot>/...` and its own actor counters.
    pub fn for_robot(&self, robot: RobotId) -> Self {
        if robot == self.inner.robot {
            return self.clone();
        }
        let inner = Inner { session: self.inner.session.clone(), robot, registry: Mutex::new(BTreeMap::new()) };
        Self { inner: Arc::new(inner) }
    }

    /// The underlying session, for tools and benchmarks that need raw Zenoh.
    pub fn session(&self) -> &zenoh::Session {
        &self.inner.session
    }

    /// A handle for one actor: its name signs envelopes and keys its counters.
    pub fn node(&self, actor: &str) -> Result<Node, BusError> {
        let actor = ActorName::new(actor)?;
        self.registry().entry(actor.to_string()).or_default();
        Ok(Node { bus: self.clone(), actor, query_seq: Arc::new(AtomicU64::new(0)) })
    }

    /// Records that the supervisor restarted `actor`; reported on its status key.
    pub fn note_restart(&self, actor: &str) {
        self.registry().entry(actor.to_owned()).or_default().restarts += 1;
    }

    /// Records that the supervisor stopped restarting `actor`, and why.
    pub fn note_parked(&self, actor: &str, reason: &str) {
        self.registry().entry(actor.to_owned()).or_default().parked = Some(hri_protocol::validate::fit_text(reason));
    }

    /// Counters and restarts of one actor of this process.
    pub fn status_of(&self, actor: &str) -> ActorStatus {
        let reg = self.registry();
        let entry = reg.get(actor);
        ActorStatus {
            actor: actor.to_owned(),
            counters: entry.map(|e| e.keys.iter().map(|(k, s)| s.snapshot(k)).collect()).unwrap_or_default(),
            restarts: entry.map_or(0, |e| e.restarts),
            parked: entry.and_then(|e| e.parked.clone()),
        }
    }

    /// Names of the actors with a live liveliness token anywhere on the network.
    pub async fn live_actors(&self) -> Result<Vec<String>, BusError> {
        let replies =
            self.session().liveliness().get(keys::liveliness_all(self.robot())).await.map_err(BusError::zenoh)?;
        let mut out = Vec::new();
        while let Ok(reply) = replies.recv_async().await {
            if let Ok(sample) = reply.result() {
                if let Some((_, actor, _)) = keys::split(sample.key_expr().as_str()) {
                    out.push(actor.to_owned());
                }
            }
        }
        out.sort();
        out.dedup();
        Ok(out)
    }

    /// Closes the session; peers see this process's liveliness tokens go.
    pub async fn close(&self) -> Result<(), BusError> {
        self.session().close().await.map_err(BusError::zenoh)
    }

    fn registry(&self) -> std::sync::MutexGuard<'_, BTreeMap<String, ActorEntry>> {
        self.inner.registry.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn stats(&self, actor: &ActorName, key: &str) -> Arc<KeyStats> {
        let mut reg = self.registry();
        let entry = reg.entry(actor.to_string()).or_default();
        entry.keys.entry(key.to_owned()).or_default().clone()
    }
}

/// One actor's view of the bus.
#[derive(Clone)]
pub struct Node {
    bus: Bus,
    actor: ActorName,
    query_seq: Arc<AtomicU64>,
}

impl std::fmt::Debug for Node {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Node").field("actor", &self.actor).finish_non_exhaustive()
    }
}

/// Keeps a subscription or queryable declared; dropping it undeclares.
pub struct Subscription {
    _inner: Box<dyn std::any::Any + Send + Sync>,
}

impl std::fmt::Debug for Subscription {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Subscription")
    }
}

/// Congestion control and priority of message type `M`: nothing a stalled reader could hold
/// up waits for it except what must not be lost.
fn qos<M: Message>() -> (CongestionControl, Priority) {
    match (M::SIZE, M::DELIVERY) {
        // A late frame is worthless: drop it rather than stall the camera.
        (SizeClass::Frame, _) => (CongestionControl::Drop, Priority::DataLow),
        (_, Delivery::RealTime) => (CongestionControl::Drop, Priority::RealTime),
        (SizeClass::Bulk, Delivery::Stream) => (CongestionControl::Drop, Priority::Data),
        (SizeClass::Bulk, Delivery::Reliable) => (CongestionControl::Block, Priority::Data),
        (SizeClass::Control, Delivery::Stream) => (CongestionControl::Drop, Priority::InteractiveLow),
        (SizeClass::Control, Delivery::Reliable) => (CongestionControl::Block, Priority::InteractiveHigh),
    }
}

impl Node {
    pub fn bus(&self) -> &Bus {
        &self.bus
    }

    pub fn actor(&self) -> &ActorName {
        &self.actor
    }

    pub fn robot(&self) -> &RobotId {
        self.bus.robot()
    }

    fn session(&self) -> &zenoh::Session {
        self.bus.session()
    }

    /// Declares a typed publisher on `topic`.
    pub async fn publisher<M: Message>(&self, topic: &Topic<M>) -> Result<Publisher<M>, BusError> {
        let (cc, prio) = qos::<M>();
        let inner = self
            .session()
            .declare_publisher(topic.key().to_owned())
            .congestion_control(cc)
            .priority(prio)
            .await
            .map_err(BusError::zenoh)?;
        Ok(Publisher { inner, sender: self.actor.to_string(), seq: AtomicU64::new(0), _m: PhantomData })
    }

    /// Calls `f` with every valid message on `topic`; invalid ones are counted and dropped.
    pub async fn subscribe_with<M, F>(&self, topic: &Topic<M>, f: F) -> Result<Subscription, BusError>
    where
        M: Message,
        F: Fn(Envelope<M>) -> bool + Send + Sync + 'static,
    {
        let stats = self.bus.stats(&self.actor, topic.key());
        let actor = self.actor.clone();
        let sub = self
            .session()
            .declare_subscriber(topic.key().to_owned())
            .callback(move |sample: Sample| {
                let parts: Vec<&[u8]> = sample.payload().slices().collect();
                match codec::decode_parts::<M>(&parts) {
                    Ok(env) => {
                        if f(env) {
                            stats.delivered();
                        }
                    }
                    Err(e) => {
                        stats.rejected(&e);
                        warn!(actor = %actor, key = %sample.key_expr(), kind = e.kind(), error = %e, "dropped message");
                    }
                }
            })
            .await
            .map_err(BusError::zenoh)?;
        Ok(Subscription { _inner: Box::new(sub) })
    }

    /// Delivers every valid message on `topic` to actor `to`, wrapped by `wrap`.
    pub async fn subscribe<M, T, F>(&self, topic: &Topic<M>, to: ActorRef<T>, wrap: F) -> Result<Subscription, BusError>
    where
        M: Message,
        T: ractor::Message,
        F: Fn(Envelope<M>) -> T + Send + Sync + 'static,
    {
        let key = topic.key().to_owned();
        self.subscribe_with(topic, move |env| match to.cast(wrap(env)) {
            Ok(()) => true,
            Err(_) => {
                debug!(key = %key, "subscriber actor is gone; message dropped");
                false
            }
        })
        .await
    }

    /// Answers queries on `svc` through actor `to`: each valid request is wrapped with a reply
    /// port; the actor's answer (or an error after `reply_timeout`) goes back to the caller.
    pub async fn serve<Q, R, T, F>(
        &self,
        svc: &Service<Q, R>,
        to: ActorRef<T>,
        wrap: F,
        reply_timeout: Duration,
    ) -> Result<Subscription, BusError>
    where
        Q: Message,
        R: Message,
        T: ractor::Message,
        F: Fn(Envelope<Q>, RpcReplyPort<R>) -> T + Send + Sync + 'static,
    {
        self.serve_fn(svc, move |env| {
            let (tx, rx) = ractor::concurrency::oneshot();
            let sent = to.cast(wrap(env, tx.into())).map_err(|_| "actor is gone".to_owned());
            async move {
                sent?;
                match tokio::time::timeout(reply_timeout, rx).await {
                    Ok(Ok(r)) => Ok(r),
                    Ok(Err(_)) => Err("actor dropped the request without answering".to_owned()),
                    Err(_) => Err(format!("actor did not answer within {} ms", reply_timeout.as_millis())),
                }
            }
        })
        .await
    }

    /// Answers queries on `svc` with `f`; an `Err` goes back to the caller as a reply error.
    pub async fn serve_fn<Q, R, F, Fut>(&self, svc: &Service<Q, R>, f: F) -> Result<Subscription, BusError>
    where
        Q: Message,
        R: Message,
        F: Fn(Envelope<Q>) -> Fut + Send + Sync + 'static,
        Fut: std::future::Future<Output = Result<R, String>> + Send + 'static,
    {
        let stats = self.bus.stats(&self.actor, svc.key());
        let sender = self.actor.to_string();
        let seq = Arc::new(AtomicU64::new(0));
        let rt = tokio::runtime::Handle::current();
        let key = svc.key().to_owned();
        let queryable = self
            .session()
            .declare_queryable(svc.key().to_owned())
            .callback(move |query: zenoh::query::Query| {
                let parts: Vec<&[u8]> = query.payload().map(|p| p.slices().collect()).unwrap_or_default();
                let answer = match codec::decode_parts::<Q>(&parts) {
                    Ok(env) => {
                        stats.delivered();
                        Ok(f(env))
                    }
                    Err(e) => {
                        stats.rejected(&e);
                        warn!(key = %key, kind = e.kind(), error = %e, "rejected query");
                        Err(e.to_string())
                    }
                };
                let (sender, seq, key) = (sender.clone(), seq.clone(), key.clone());
                rt.spawn(async move {
                    let bytes = match answer {
                        Ok(fut) => fut.await.and_then(|r| {
                            codec::encode_parts(&sender, seq.fetch_add(1, Ordering::Relaxed), now_ns(), &r)
                                .map_err(|e| e.to_string())
                        }),
                        Err(reason) => Err(reason),
                    };
                    let sent = match bytes {
                        Ok(bytes) => query.reply(key.clone(), bytes).await,
                        Err(reason) => query.reply_err(reason).await,
                    };
                    if let Err(e) = sent {
                        debug!(key = %key, error = %e, "could not send reply");
                    }
                });
            })
            .await
            .map_err(BusError::zenoh)?;
        Ok(Subscription { _inner: Box::new(queryable) })
    }

    /// Sends a request on `svc` and waits up to `timeout` for the typed reply.
    pub async fn query<Q: Message, R: Message>(
        &self,
        svc: &Service<Q, R>,
        body: &Q,
        timeout: Duration,
    ) -> Result<Envelope<R>, BusError> {
        body.validate().map_err(|source| CodecError::Invalid { ty: Q::NAME, source })?;
        let seq = self.query_seq.fetch_add(1, Ordering::Relaxed);
        let bytes = codec::encode_parts(self.actor.as_str(), seq, now_ns(), body)?;
        let key = svc.key().to_owned();
        let replies =
            self.session().get(key.clone()).payload(bytes).timeout(timeout).await.map_err(BusError::zenoh)?;
        let waited_ms = u64::try_from(timeout.as_millis()).unwrap_or(u64::MAX);
        match replies.recv_async().await {
            Ok(reply) => match reply.result() {
                Ok(sample) => {
                    let parts: Vec<&[u8]> = sample.payload().slices().collect();
                    Ok(codec::decode_parts::<R>(&parts)?)
                }
                Err(err) => Err(BusError::Remote {
                    key,
                    reason: String::from_utf8_lossy(&err.payload().to_bytes()).into_owned(),
                }),
            },
            Err(_) => Err(BusError::Timeout { key, waited_ms }),
        }
    }

    /// Waits until some peer serves `svc` (Zenoh's matching status), or `timeout` passes.
    pub async fn wait_for_service<Q: Message, R: Message>(&self, svc: &Service<Q, R>, timeout: Duration) -> Result<(), BusError> {
        let querier = self.session().declare_querier(svc.key().to_owned()).await.map_err(BusError::zenoh)?;
        let deadline = tokio::time::Instant::now() + timeout;
        loop {
            if querier.matching_status().await.map_err(BusError::zenoh)?.matching() {
                return Ok(());
            }
            if tokio::time::Instant::now() >= deadline {
                let waited_ms = u64::try_from(timeout.as_millis()).unwrap_or(u64::MAX);
                return Err(BusError::Timeout { key: svc.key().to_owned(), waited_ms });
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }

    /// Declares this actor's liveliness token; it lives until dropped or the process dies.
    pub async fn alive(&self) -> Result<zenoh::liveliness::LivelinessToken, BusError> {
        self.session()
            .liveliness()
            .declare_token(keys::liveliness(self.robot(), &self.actor))
            .await
            .map_err(BusError::zenoh)
    }

    /// Counters of every key this actor subscribes to, and its restarts.
    pub fn status(&self) -> ActorStatus {
        self.bus.status_of(self.actor.as_str())
    }

    /// Publishes [`Node::status`] on the actor's status key every `period` until dropped.
    pub async fn spawn_status(&self, period: Duration) -> Result<StatusTask, BusError> {
        let publisher = self.publisher(&keys::actor_status(self.robot(), &self.actor)).await?;
        let node = self.clone();
        let task = tokio::spawn(async move {
            let mut tick = tokio::time::interval(period);
            loop {
                tick.tick().await;
                if let Err(e) = publisher.publish(&node.status()).await {
                    debug!(error = %e, "status not published");
                }
            }
        });
        Ok(StatusTask(task))
    }
}

/// The periodic status publisher; stops when dropped.
#[derive(Debug)]
pub struct StatusTask(tokio::task::JoinHandle<()>);

impl Drop for StatusTask {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// Publishes messages of type `M` on one key, numbering them.
pub struct Publisher<M> {
    inner: zenoh::pubsub::Publisher<'static>,
    sender: String,
    seq: AtomicU64,
    _m: PhantomData<fn(M)>,
}

impl<M> std::fmt::Debug for Publisher<M> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Publisher").field("key", &self.inner.key_expr().as_str()).finish_non_exhaustive()
    }
}

impl<M: Message> Publisher<M> {
    /// Validates, wraps in an envelope, encodes and sends `body`.
    pub async fn publish(&self, body: &M) -> Result<(), BusError> {
        let bytes = self.encode(body)?;
        self.inner.put(bytes).await.map_err(BusError::zenoh)
    }

    /// Like [`Publisher::publish`] without awaiting, for synchronous callers (a control loop's
    /// publishing thread).
    pub fn publish_blocking(&self, body: &M) -> Result<(), BusError> {
        use zenoh::Wait;
        let bytes = self.encode(body)?;
        self.inner.put(bytes).wait().map_err(BusError::zenoh)
    }

    fn encode(&self, body: &M) -> Result<Vec<u8>, BusError> {
        body.validate().map_err(|source| CodecError::Invalid { ty: M::NAME, source })?;
        let seq = self.seq.fetch_add(1, Ordering::Relaxed);
        Ok(codec::encode_parts(&self.sender, seq, now_ns(), body)?)
    }

    /// Waits until at least one subscriber matches this publisher, or `timeout` passes;
    /// returns whether one does.
    pub async fn wait_matched(&self, timeout: Duration) -> Result<bool, BusError> {
        let deadline = tokio::time::Instant::now() + timeout;
        loop {
            if self.inner.matching_status().await.map_err(BusError::zenoh)?.matching() {
                return Ok(true);
            }
            if tokio::time::Instant::now() >= deadline {
                return Ok(false);
            }
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }

    /// The key published on.
    pub fn key(&self) -> &str {
        self.inner.key_expr().as_str()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hri_protocol::{ArmEvent, ArmState, CameraFrame, ModelUpdate, Say, Skeleton};

    #[test]
    fn only_what_must_not_be_lost_waits_for_a_congested_link() {
        assert_eq!(qos::<ArmState>(), (CongestionControl::Drop, Priority::RealTime));
        assert_eq!(qos::<ArmEvent>(), (CongestionControl::Drop, Priority::RealTime));
        assert_eq!(qos::<Skeleton>().0, CongestionControl::Drop);
        assert_eq!(qos::<CameraFrame>().0, CongestionControl::Drop);
        assert_eq!(qos::<Say>().0, CongestionControl::Block);
        assert_eq!(qos::<ModelUpdate>().0, CongestionControl::Block);
    }
}
