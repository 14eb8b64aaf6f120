//! A failing actor is restarted and handles the next message with its state rebuilt in
//! `pre_start`; too many failures make the supervisor give up with a clear error.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use hri_bus::supervisor::{ChildSpec, RestartPolicy, SupervisorError, SupervisorHandle};
use ractor::{Actor, ActorProcessingErr, ActorRef, RpcReplyPort};

/// What must survive a restart, standing in for a file on disk.
type Store = Arc<Mutex<Vec<String>>>;

enum Msg {
    Learn(String),
    Boom,
    Known(RpcReplyPort<Vec<String>>),
}

struct Learner;

impl Actor for Learner {
    type Msg = Msg;
    type State = (Vec<String>, Store);
    type Arguments = Store;

    async fn pre_start(&self, _: ActorRef<Msg>, store: Store) -> Result<Self::State, ActorProcessingErr> {
        let known = store.lock().map_err(|_| "poisoned")?.clone();
        Ok((known, store))
    }

    async fn handle(&self, _: ActorRef<Msg>, msg: Msg, (known, store): &mut Self::State) -> Result<(), ActorProcessingErr> {
        match msg {
            Msg::Learn(label) => {
                known.push(label);
                *store.lock().map_err(|_| "poisoned")? = known.clone();
            }
            Msg::Boom => return Err("corrupt request".into()),
            Msg::Known(reply) => reply.send(known.clone())?,
        }
        Ok(())
    }
}

fn fast_policy(max_restarts: u32) -> RestartPolicy {
    RestartPolicy {
        max_restarts,
        within: Duration::from_secs(10),
        backoff_initial: Duration::from_millis(10),
        backoff_max: Duration::from_millis(50),
    }
}

async fn current(sup: &SupervisorHandle) -> ActorRef<Msg> {
    current_named(sup, "learner").await
}

async fn current_named(sup: &SupervisorHandle, name: &str) -> ActorRef<Msg> {
    for _ in 0..200 {
        if let Some(a) = sup.child::<Msg>(name).await {
            return a;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    panic!("{name} never came back");
}

/// Fails child `name` `times` times, each time once its replacement is up.
async fn fail(sup: &SupervisorHandle, name: &str, times: usize) {
    let mut last_id = None;
    let mut failures = 0;
    while failures < times {
        let a = current_named(sup, name).await;
        if Some(a.get_id()) != last_id {
            last_id = Some(a.get_id());
            a.cast(Msg::Boom).expect("cast");
            failures += 1;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn failed_actor_is_restarted_with_its_state() {
    let store: Store = Arc::default();
    let s = store.clone();
    let spec = ChildSpec::new("learner", move || (Learner, s.clone()));
    let sup = SupervisorHandle::start(vec![spec], fast_policy(3), None).await.expect("start");

    let first = current(&sup).await;
    first.cast(Msg::Learn("multimeter".into())).expect("cast");
    first.cast(Msg::Boom).expect("cast");
    let mut second = current(&sup).await;
    for _ in 0..200 {
        if second.get_id() != first.get_id() {
            break;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
        second = current(&sup).await;
    }
    assert_ne!(second.get_id(), first.get_id(), "a new actor replaced the failed one");
    second.cast(Msg::Learn("pliers".into())).expect("cast");
    let known = ractor::call!(second, Msg::Known).expect("call");
    assert_eq!(known, vec!["multimeter".to_owned(), "pliers".to_owned()]);
    sup.shutdown().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn restart_intensity_limit_stops_the_supervisor() {
    let store: Store = Arc::default();
    let s = store.clone();
    let spec = ChildSpec::new("learner", move || (Learner, s.clone()));
    let sup = SupervisorHandle::start(vec![spec], fast_policy(2), None).await.expect("start");
    let mut last_id = None;
    let mut failures = 0;
    while failures < 3 {
        let a = current(&sup).await;
        if Some(a.get_id()) != last_id {
            last_id = Some(a.get_id());
            a.cast(Msg::Boom).expect("cast");
            failures += 1;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let result = tokio::time::timeout(Duration::from_secs(5), sup.wait()).await.expect("supervisor stops");
    match result {
        Err(SupervisorError::IntensityExceeded { child, restarts, .. }) => {
            assert_eq!(child, "learner");
            assert_eq!(restarts, 2);
        }
        other => panic!("expected IntensityExceeded, got {other:?}"),
    }
}

/// A supervisor of a critical "arm" and a non-critical "voice", two restarts allowed.
async fn arm_and_voice() -> SupervisorHandle {
    let (a, v): (Store, Store) = (Arc::default(), Arc::default());
    let arm = ChildSpec::new("arm", move || (Learner, a.clone()));
    let voice = ChildSpec::new("voice", move || (Learner, v.clone())).non_critical();
    assert!(arm.is_critical() && !voice.is_critical());
    SupervisorHandle::start(vec![arm, voice], fast_policy(2), None).await.expect("start")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_non_critical_actor_that_keeps_failing_is_parked_and_the_rest_runs_on() {
    let sup = arm_and_voice().await;
    fail(&sup, "voice", 3).await;
    let mut parked = Vec::new();
    for _ in 0..200 {
        parked = sup.parked().await;
        if !parked.is_empty() {
            break;
        }
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    assert_eq!(parked.len(), 1, "{parked:?}");
    assert_eq!(parked[0].0, "voice");
    assert!(parked[0].1.contains("corrupt request"), "the reason names the last error: {}", parked[0].1);
    tokio::time::sleep(Duration::from_millis(200)).await;
    assert!(sup.child::<Msg>("voice").await.is_none(), "a parked actor is not restarted");
    // The arm still answers, and the supervisor has not given up.
    let arm = current_named(&sup, "arm").await;
    arm.cast(Msg::Learn("holding".into())).expect("cast");
    assert_eq!(ractor::call!(arm, Msg::Known).expect("call"), vec!["holding".to_owned()]);
    let still = tokio::time::timeout(Duration::from_millis(300), sup.wait()).await;
    assert!(still.is_err(), "the supervisor stopped for a non-critical actor: {still:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_critical_actor_that_keeps_failing_still_stops_the_supervisor() {
    let sup = arm_and_voice().await;
    fail(&sup, "arm", 3).await;
    let result = tokio::time::timeout(Duration::from_secs(5), sup.wait()).await.expect("supervisor stops");
    assert!(matches!(result, Err(SupervisorError::IntensityExceeded { ref child, .. }) if child == "arm"), "{result:?}");
}

#[test]
fn backoff_doubles_up_to_the_cap() {
    let p = RestartPolicy { backoff_initial: Duration::from_millis(100), backoff_max: Duration::from_secs(1), ..RestartPolicy::default() };
    assert_eq!(p.backoff(1), Duration::from_millis(100));
    assert_eq!(p.backoff(2), Duration::from_millis(200));
    assert_eq!(p.backoff(4), Duration::from_millis(800));
    assert_eq!(p.backoff(5), Duration::from_secs(1));
    assert_eq!(p.backoff(60), Duration::from_secs(1));
}
