//! Transition tables of the dialogue: every interaction of Fig. 1, without the bus.

use hri_interaction::fsm::{Action, Dialogue, Event, FetchStep, ModelInfo, ShowStep, State};
use hri_interaction::config::{ConfirmPolicy, Heard};
use hri_interaction::InteractionConfig;
use hri_protocol::validate::Validate;
use hri_protocol::*;
use nalgebra::{Isometry3, Point3};

const PHONE: [f64; 3] = [0.6, 0.1, 0.05];
const MOUSE: [f64; 3] = [0.5, -0.2, 0.03];
const METER: [f64; 3] = [0.7, 0.3, 0.04];
const HAND: [f64; 3] = [0.2, 0.7, 0.9];

fn p(a: [f64; 3]) -> Point3<f64> {
    Point3::new(a[0], a[1], a[2])
}

fn det(label: &str, x: f32, at: Option<[f64; 3]>) -> Detection {
    Detection {
        bbox: BBox::from_xywh(x, 50.0, 40.0, 30.0),
        label_id: 1,
        label: label.into(),
        score: 0.9,
        objectness: 0.95,
        centroid: at.map(p),
    }
}

fn seen(ds: Vec<Detection>) -> Event {
    seen_v(1, ds)
}

/// Detections made with model `version`.
fn seen_v(version: u64, ds: Vec<Detection>) -> Event {
    Event::Detections(Detections { camera: CameraId::Kinect, frame_id: 1, stamp_ns: 1, model_version: version, detections: ds })
}

fn model(version: u64, classes: &[&str]) -> Event {
    Event::Model(ModelInfo { version, classes: classes.iter().map(|s| s.to_string()).collect() })
}

fn said(id: u64) -> Event {
    Event::Spoken(Spoken { id, text: "x".into(), outcome: SpokenOutcome::Done, duration_s: 0.5 })
}

fn accepted(request_id: u64, motion_id: u64) -> Event {
    Event::ArmReply { request_id, result: Ok(ArmReply::accepted(motion_id)) }
}

/// An event of motion `motion_id`; [`Rig::send`] names the request the motion's reply accepted.
fn arm_ev(motion_id: u64, kind: ArmEventKind) -> Event {
    Event::Arm(ArmEvent { request_id: 0, motion_id, kind })
}

/// An event of arm request `request_id`'s motion, sent as is (before or without its reply).
fn arm_ev_of(request_id: u64, motion_id: u64, kind: ArmEventKind) -> Event {
    Event::Arm(ArmEvent { request_id, motion_id, kind })
}

fn pointed(request_id: u64, outcome: PointingOutcome) -> Event {
    Event::Pointing { request_id, result: Ok(PointingTarget { request_id: Some(request_id), outcome }) }
}

fn target(d: Detection) -> PointingOutcome {
    PointingOutcome::Target(PointedObject { detection: d, angle_deg: 3.0 })
}

fn intent(i: Intent) -> Event {
    Event::Intent(i)
}

fn bring(l: &str) -> Event {
    intent(Intent::Bring { label: l.into() })
}

fn this_is(l: &str) -> Event {
    intent(Intent::ThisIs { label: l.into() })
}

/// A dialogue driven by hand, with the clock in ms.
struct Rig {
    d: Dialogue,
    now: u64,
    cfg: InteractionConfig,
    log: Vec<Action>,
    /// Arm request of each motion id an accepted reply named (as the arm fills in events).
    requests: std::collections::HashMap<u64, u64>,
    /// When set, typed intents are sent as sure speech with this utterance id, then the next.
    spoken_from: Option<u64>,
}

impl Rig {
    /// Knows cell phone, mouse and cup; sees the multimeter as a cell phone, and a mouse.
    fn fig1() -> Self {
        let mut r = Self::bare();
        r.send(model(1, &["cell phone", "mouse", "cup"]));
        r.send(seen(vec![det("mouse", 300.0, Some(MOUSE)), det("cell phone", 100.0, Some(PHONE))]));
        r.send(Event::Hand(p(HAND)));
        r.log.clear();
        r
    }

    /// Perception never goes stale unless a test asks for it.
    fn bare() -> Self {
        Self::with(InteractionConfig { perception_stale_ms: 3_600_000, ..InteractionConfig::default() })
    }

    fn with(cfg: InteractionConfig) -> Self {
        let mut d = Dialogue::new(cfg.clone(), 1);
        let log = d.start();
        Self { d, now: 0, cfg, log, requests: Default::default(), spoken_from: None }
    }

    /// Sends one event 10 ms after the last; every action it returns must be publishable.
    fn send(&mut self, mut e: Event) -> Vec<Action> {
        self.now += 10;
        match &mut e {
            Event::ArmReply { request_id, result: Ok(ArmReply::Accepted { motion_id, .. }) } => {
                self.requests.insert(*motion_id, *request_id);
            }
            Event::Arm(ev) if ev.request_id == 0 => ev.request_id = self.requests.get(&ev.motion_id).copied().unwrap_or(0),
            Event::Intent(i) if self.spoken_from.is_some() => {
                let utterance = self.spoken_from;
                self.spoken_from = utterance.map(|u| u + 1);
                e = Event::Heard { utterance, intent: i.clone(), source: UtteranceSource::Speech { confidence: 0.99, margin: Some(8.0), snr_db: None } };
            }
            _ => {}
        }
        let out = self.d.handle(self.now, e);
        for a in &out {
            let ok = match a {
                Action::Say(s) => s.validate(),
                Action::Arm(r) => r.validate(),
                Action::Point(q) => q.validate(),
                Action::Collect(c) => c.validate(),
                Action::Classes(q) => q.validate(),
                Action::State { name, detail } => {
                    InteractionState { state: (*name).into(), detail: detail.clone(), since_ns: 0 }.validate()
                }
                Action::HeardRight(id) => HeardRight { utterance_id: *id }.validate(),
                Action::HeardWrong(id) => HeardWrong { utterance_id: *id }.validate(),
            };
            assert!(ok.is_ok(), "unpublishable action {a:?}: {ok:?}");
        }
        self.log.extend(out.clone());
        out
    }

    /// Lets `ms` pass in ticks.
    fn wait(&mut self, ms: u64) -> Vec<Action> {
        let mut out = Vec::new();
        let end = self.now + ms;
        while self.now < end {
            self.now = (self.now + self.cfg.tick_ms).min(end);
            let got = self.d.handle(self.now, Event::Tick);
            self.log.extend(got.clone());
            out.extend(got);
        }
        out
    }

    fn name(&self) -> &'static str {
        self.d.state().name()
    }

    /// Finishes the current sentence.
    fn finish_speaking(&mut self) -> Vec<Action> {
        let State::Speaking { say, .. } = self.d.state() else { panic!("not speaking: {:?}", self.d.state()) };
        let id = *say;
        self.send(said(id))
    }

    /// Finishes saying the "Did you say ...?" question.
    fn finish_asking(&mut self) -> Vec<Action> {
        let State::ConfirmingHeard { asking: Some(id), .. } = self.d.state() else { panic!("not asking: {:?}", self.d.state()) };
        let id = *id;
        self.send(said(id))
    }
}

fn says(a: &[Action]) -> Vec<String> {
    a.iter().filter_map(|a| if let Action::Say(s) = a { Some(s.text.clone()) } else { None }).collect()
}

fn say_ids(a: &[Action]) -> Vec<u64> {
    a.iter().filter_map(|a| if let Action::Say(s) = a { Some(s.id) } else { None }).collect()
}

fn arms(a: &[Action]) -> Vec<ArmRequest> {
    a.iter().filter_map(|a| if let Action::Arm(r) = a { Some(r.clone()) } else { None }).collect()
}

fn points(a: &[Action]) -> Vec<u64> {
    a.iter().filter_map(|a| if let Action::Point(q) = a { Some(q.id) } else { None }).collect()
}

fn collects(a: &[Action]) -> Vec<CollectRequest> {
    a.iter().filter_map(|a| if let Action::Collect(c) = a { Some(c.clone()) } else { None }).collect()
}

fn states(a: &[Action]) -> Vec<&'static str> {
    a.iter().filter_map(|a| if let Action::State { name, .. } = a { Some(*name) } else { None }).collect()
}

fn only_arm(a: &[Action]) -> ArmRequest {
    let v = arms(a);
    assert_eq!(v.len(), 1, "one arm request expected in {a:?}");
    v[0].clone()
}

/// Drives "what do you see" to the end, returning the point-at targets in order.
fn show_all(r: &mut Rig, first_motion: u64) -> Vec<(Point3<f64>, String)> {
    let out = r.send(intent(Intent::WhatDoYouSee));
    assert_eq!(says(&out), ["Let me show you what I see."]);
    let mut req = only_arm(&out);
    let mut shown = Vec::new();
    let mut motion = first_motion;
    loop {
        let ArmCommand::PointAt { target, standoff } = req.command else { panic!("not pointing: {req:?}") };
        assert_eq!(standoff, 0.25);
        r.send(accepted(req.request_id, motion));
        let out = r.send(arm_ev(motion, ArmEventKind::Finished));
        let text = says(&out);
        assert_eq!(text.len(), 1);
        shown.push((target, text[0].clone()));
        let out = r.send(said(say_ids(&out)[0]));
        motion += 1;
        req = only_arm(&out);
        if req.command == ArmCommand::Home {
            assert_eq!(r.name(), "Idle");
            return shown;
        }
    }
}

/// From "this is a <label>" with the pointing answered by `pointed_at` to `Collecting`.
/// The detector's first status for the collect request in `out` (it collects); returns what the
/// dialogue does then (asks the arm for the helix).
fn collection_started(r: &mut Rig, out: &[Action]) -> Vec<Action> {
    let c = collects(out).pop().expect("a collect request");
    r.send(Event::Collection(CollectionStatus { collection_id: c.collection_id, label: c.label, views: 0, of: 0, crops: 0, phase: CollectPhase::Collecting }))
}

fn teach_until_collecting(r: &mut Rig, label: &str, pointed_at: Detection, motion: u64) -> (Vec<Action>, CollectRequest) {
    let out = r.send(this_is(label));
    assert_eq!(r.name(), "AwaitingPointing");
    let q = points(&out)[0];
    let mut all = r.send(pointed(q, target(pointed_at)));
    let c = collects(&all);
    assert_eq!(c.len(), 1);
    assert!(arms(&all).is_empty(), "no helix before the detector collects: {all:?}");
    let started = collection_started(r, &all);
    let helix = only_arm(&started);
    assert_eq!(c[0].arm_request_id, helix.request_id, "the collection names the helix request");
    all.extend(started);
    all.extend(r.send(accepted(helix.request_id, motion)));
    assert_eq!(r.name(), "Collecting");
    (all, c[0].clone())
}

#[test]
fn fig1_the_whole_dialogue() {
    let mut r = Rig::fig1();

    // A: "bring me the multimeter": not a known class.
    let out = r.send(bring("multimeter"));
    assert_eq!(says(&out), ["I don't know what a multimeter is."]);
    assert!(arms(&out).is_empty());
    assert_eq!(r.name(), "Speaking");
    r.finish_speaking();
    assert_eq!(r.name(), "Idle");

    // B: "what do you see": point at each, left to right in the image, saying its label.
    let shown = show_all(&mut r, 10);
    assert_eq!(shown, vec![(p(PHONE), "A cell phone.".to_owned()), (p(MOUSE), "A mouse.".to_owned())]);

    // C: "this is a multimeter" pointing at what was seen as a cell phone: a new class.
    let (out, c) = teach_until_collecting(&mut r, "multimeter", det("cell phone", 100.0, Some(PHONE)), 20);
    assert_eq!(says(&out), ["So this is a multimeter.", "I am looking at the multimeter."]);
    let helix = arms(&out)[0].command.clone();
    assert_eq!(helix, ArmCommand::CollectHelix { center: p(PHONE), radius: 0.15, pitch: 0.03, turns: 0.5, views: 10 });
    assert_eq!((c.label.as_str(), c.correction_of.clone(), c.target), ("multimeter", None, p(PHONE)));

    // D: the helix runs, the detector crops, the learner trains.
    let cam = Isometry3::identity();
    for i in 0..10 {
        r.send(arm_ev(20, ArmEventKind::ViewReached { index: i, of: 10, camera_pose: cam }));
        r.send(Event::Collection(CollectionStatus {
            collection_id: c.collection_id,
            label: "multimeter".into(),
            views: i + 1,
            of: 10,
            crops: i + 1,
            phase: CollectPhase::Collecting,
        }));
    }
    let State::Collecting { views, crops, .. } = r.d.state() else { panic!("{:?}", r.d.state()) };
    assert_eq!((*views, *crops), (10, 10));
    let out = r.send(arm_ev(20, ArmEventKind::Finished));
    assert_eq!(only_arm(&out).command, ArmCommand::Home);
    let sent = CollectionStatus {
        collection_id: c.collection_id,
        label: "multimeter".into(),
        views: 10,
        of: 10,
        crops: 14,
        phase: CollectPhase::Sent { request_id: 77 },
    };
    let out = r.send(Event::Collection(sent));
    assert!(says(&out).is_empty(), "a fast lesson is not announced: {:?}", says(&out));
    assert_eq!(r.name(), "Learning");
    let line = r.cfg.timeouts.learning_line_ms;
    assert!(says(&r.wait(line - r.cfg.tick_ms)).is_empty());
    assert_eq!(says(&r.wait(2 * r.cfg.tick_ms)), ["Learning."], "a slow one is, once");
    assert!(says(&r.wait(line)).is_empty());
    let other = LearnerStatus { request_id: 5, label: "cup".into(), phase: LearnPhase::Done { model_version: 9 } };
    r.send(Event::Learner(other));
    assert_eq!(r.name(), "Learning", "another request's status is not ours");
    let out = r.send(Event::Learner(LearnerStatus {
        request_id: 77,
        label: "multimeter".into(),
        phase: LearnPhase::Training { progress: 0.5, loss: 0.2 },
    }));
    assert!(r.d.state().detail().contains("training 50%"), "{out:?}");
    let done = LearnerStatus { request_id: 77, label: "multimeter".into(), phase: LearnPhase::Done { model_version: 2 } };
    assert!(says(&r.send(Event::Learner(done))).is_empty(), "waits for the model carrying the label");
    let out = r.send(model(2, &["cell phone", "mouse", "cup", "multimeter"]));
    assert!(says(&out).is_empty(), "waits for the detector to use the new model");
    r.send(seen_v(1, vec![det("cell phone", 100.0, Some(PHONE))]));
    assert_eq!(r.name(), "Learning", "detections of the old model do not count");
    let out = r.send(seen_v(2, vec![det("multimeter", 100.0, Some(METER)), det("mouse", 300.0, Some(MOUSE))]));
    assert_eq!(says(&out), ["I learned multimeter."]);
    r.finish_speaking();
    assert_eq!(r.name(), "Idle");

    // E, F: "bring me the multimeter": now detected; pick, hand over to the hand.
    let out = r.send(bring("multimeter"));
    assert_eq!(says(&out), ["I will bring you the multimeter."]);
    let pick = only_arm(&out);
    assert_eq!(pick.command, ArmCommand::Pick { target: p(METER) });
    r.send(accepted(pick.request_id, 30));
    r.send(arm_ev(30, ArmEventKind::Started));
    r.send(arm_ev(30, ArmEventKind::Grasped));
    assert!(r.d.state().detail().contains("lifting"));
    let out = r.send(arm_ev(30, ArmEventKind::Finished));
    let hand_over = only_arm(&out);
    assert_eq!(hand_over.command, ArmCommand::HandOver { to: p(HAND) });
    r.send(accepted(hand_over.request_id, 31));
    r.send(arm_ev(31, ArmEventKind::Released));
    let out = r.send(arm_ev(31, ArmEventKind::Finished));
    assert_eq!(says(&out), ["Here is the multimeter."]);
    assert_eq!(only_arm(&out).command, ArmCommand::Home);
    r.finish_speaking();
    assert_eq!(r.name(), "Idle");

    let c = r.d.counters();
    assert_eq!((c.learned, c.fetched, c.collections, c.timeouts, c.not_understood), (1, 1, 1, 0, 0));
    assert_eq!(c.requests, 4);
    let names = states(&r.log);
    for want in ["Speaking", "Idle", "Showing", "AwaitingPointing", "StartingCollection", "Collecting", "Learning", "Fetching"] {
        assert!(names.contains(&want), "{want} never published: {names:?}");
    }
}

#[test]
fn correction_of_an_existing_class_names_the_wrong_label() {
    let mut r = Rig::bare();
    r.send(model(4, &["cell phone", "multimeter"]));
    r.send(seen(vec![det("cell phone", 10.0, Some(PHONE))]));
    let (out, c) = teach_until_collecting(&mut r, "multimeter", det("cell phone", 10.0, Some(PHONE)), 8);
    assert_eq!(says(&out), ["Sorry, I thought it was a cell phone.", "I am looking at the multimeter."]);
    assert_eq!(c.correction_of.as_deref(), Some("cell phone"));
    // The learner's status overtakes the detector's "sent"; the model overtakes "done".
    let training = LearnerStatus { request_id: 12, label: "multimeter".into(), phase: LearnPhase::Extracting };
    let out = r.send(Event::Learner(training));
    assert!(says(&out).is_empty());
    assert!(r.d.state().detail().contains("(was cell phone)"));
    let State::Learning { helix, .. } = r.d.state() else { panic!() };
    assert_eq!(*helix, Some(c.arm_request_id), "the helix has not finished yet");
    let out = r.send(model(4, &["cell phone", "multimeter"]));
    assert!(says(&out).is_empty(), "the same model version is not the corrected one");
    r.send(model(5, &["cell phone", "multimeter"]));
    let out = r.send(seen_v(5, vec![det("multimeter", 10.0, Some(PHONE))]));
    assert_eq!(says(&out), ["I learned multimeter."]);
    assert_eq!(only_arm(&out).command, ArmCommand::Home, "the helix still running is sent home");
}

#[test]
fn pointing_at_what_it_already_is_teaches_nothing() {
    let mut r = Rig::fig1();
    let q = points(&r.send(this_is("mouse")))[0];
    let out = r.send(pointed(q, target(det("mouse", 300.0, Some(MOUSE)))));
    assert_eq!(says(&out), ["Yes, this is a mouse. I know it already."]);
    assert!(collects(&out).is_empty());
    assert!(arms(&out).iter().all(|a| a.command == ArmCommand::Home));
}

fn ambiguous_phone_or_mouse(r: &mut Rig) -> Vec<Action> {
    let q = points(&r.send(this_is("multimeter")))[0];
    let amb = PointingOutcome::Ambiguous {
        first: PointedObject { detection: det("cell phone", 100.0, Some(PHONE)), angle_deg: 4.0 },
        second: PointedObject { detection: det("mouse", 300.0, Some(MOUSE)), angle_deg: 5.0 },
    };
    r.send(pointed(q, amb))
}

#[test]
fn ambiguous_pointing_asks_about_the_nearer_then_the_other() {
    for (answers, chosen) in [(vec![Intent::Yes], PHONE), (vec![Intent::No, Intent::Yes], MOUSE)] {
        let mut r = Rig::fig1();
        let mut out = ambiguous_phone_or_mouse(&mut r);
        assert_eq!(says(&out), ["Did you mean this cell phone?"]);
        assert_eq!(only_arm(&out).command, ArmCommand::PointAt { target: p(PHONE), standoff: 0.25 }, "points at the first");
        assert_eq!(r.name(), "Confirming");
        for answer in &answers {
            r.send(said(say_ids(&out)[0]));
            out = r.send(intent(answer.clone()));
            if *answer == Intent::No {
                assert_eq!(says(&out), ["Or this mouse?"]);
                assert_eq!(only_arm(&out).command, ArmCommand::PointAt { target: p(MOUSE), standoff: 0.25 }, "points at the other");
                assert_eq!(r.name(), "Confirming");
            }
        }
        let helix = only_arm(&collection_started(&mut r, &out));
        let ArmCommand::CollectHelix { center, .. } = helix.command else { panic!("{helix:?}") };
        assert_eq!(center, p(chosen), "{answers:?}");
        assert_eq!(r.name(), "StartingCollection");
        assert_eq!(r.d.counters().confirmations, 1);
    }
}

#[test]
fn ambiguous_pointing_denied_twice_asks_to_point_again() {
    let mut r = Rig::fig1();
    let out = ambiguous_phone_or_mouse(&mut r);
    r.send(said(say_ids(&out)[0]));
    let out = r.send(intent(Intent::No));
    r.send(said(say_ids(&out)[0]));
    let out = r.send(intent(Intent::No));
    assert_eq!(says(&out), ["Then I don't see the multimeter where you are pointing. Please point at it again and tell me what it is."]);
    assert_eq!(only_arm(&out).command, ArmCommand::Home);
    assert!(collects(&out).is_empty());
    assert_eq!(r.name(), "Speaking");
}

/// The only object near the ray but far off it (the object meant may be one the fixed camera
/// does not see): the robot points at it and asks; no, twice, asks for the object closer; an
/// object on the ray is taught at once.
#[test]
fn a_target_far_off_the_ray_is_asked_about_and_two_noes_ask_for_it_closer() {
    let mut r = Rig::fig1();
    let far = r.cfg.confirm_angle_deg + 1.0;
    let target = |angle_deg| PointingOutcome::Target(PointedObject { detection: det("cell phone", 100.0, Some(PHONE)), angle_deg });
    for (round, expect) in [
        (0, "Then I don't see the multimeter where you are pointing. Please point at it again and tell me what it is."),
        (1, "I still don't see anything where you are pointing. Please move it closer to me and tell me what it is."),
    ] {
        let q = points(&r.send(this_is("multimeter")))[0];
        let out = r.send(pointed(q, target(far)));
        assert_eq!(says(&out), ["Did you mean this cell phone?"], "round {round}");
        assert_eq!(only_arm(&out).command, ArmCommand::PointAt { target: p(PHONE), standoff: 0.25 });
        r.send(said(say_ids(&out)[0]));
        let out = r.send(intent(Intent::No));
        assert_eq!(says(&out), [expect], "round {round}");
        assert!(collects(&out).is_empty());
        r.finish_speaking();
    }
    assert_eq!(r.d.counters().confirmations, 2);
    // Yes to it: taught; and a target on the ray needs no question.
    let q = points(&r.send(this_is("multimeter")))[0];
    let out = r.send(pointed(q, target(far)));
    r.send(said(say_ids(&out)[0]));
    let out = r.send(intent(Intent::Yes));
    assert_eq!(says(&out), ["So this is a multimeter."]);
    let mut r = Rig::fig1();
    let q = points(&r.send(this_is("multimeter")))[0];
    let out = r.send(pointed(q, target(r.cfg.confirm_angle_deg - 1.0)));
    assert_eq!(says(&out), ["So this is a multimeter."]);
}

#[test]
fn ambiguous_between_two_of_a_kind_asks_about_this_one_and_times_out() {
    let mut r = Rig::fig1();
    let q = points(&r.send(this_is("multimeter")))[0];
    let amb = PointingOutcome::Ambiguous {
        first: PointedObject { detection: det("cell phone", 100.0, Some(PHONE)), angle_deg: 4.0 },
        second: PointedObject { detection: det("cell phone", 300.0, Some(MOUSE)), angle_deg: 5.0 },
    };
    let out = r.send(pointed(q, amb));
    assert_eq!(says(&out), ["Did you mean this cell phone?"]);
    r.send(said(say_ids(&out)[0]));
    let out = r.wait(r.cfg.timeouts.confirm_ms + 200);
    assert_eq!(says(&out), ["I did not get an answer. Please point at it again and tell me what it is."]);
    assert_eq!(only_arm(&out).command, ArmCommand::Home);
    assert_eq!(r.name(), "Speaking");
}

#[test]
fn pointing_at_nothing_or_without_a_person_is_said() {
    let cases: Vec<(Result<PointingOutcome, String>, &str)> = vec![
        (Ok(PointingOutcome::NothingThere), "I don't see anything where you are pointing. Please point at the object again and tell me what it is."),
        (Ok(PointingOutcome::NoPerson), "I can't see you pointing. Please point at the object again and tell me what it is."),
        (Err("no reply on hri/x/gesture/point within 3000 ms".into()), "I could not tell where you are pointing: no reply on hri/x/gesture/point within 3000 ms. Please point again and tell me what it is."),
        (Ok(target(det("cell phone", 1.0, None))), "I can see the cell phone, but I can't tell where it is."),
    ];
    for (outcome, want) in cases {
        let mut r = Rig::fig1();
        let q = points(&r.send(this_is("multimeter")))[0];
        r.send(pointed(q + 1, PointingOutcome::NoPerson));
        assert_eq!(r.name(), "AwaitingPointing", "an answer to another query is ignored");
        let result = outcome.map(|o| PointingTarget { request_id: Some(q), outcome: o });
        let out = r.send(Event::Pointing { request_id: q, result });
        assert_eq!(says(&out), [want]);
        assert!(arms(&out).is_empty());
        r.finish_speaking();
        assert_eq!(r.name(), "Idle");
    }
}

#[test]
fn objects_not_on_the_table() {
    let cases = [
        ("cup", "I can't see a cup, can you show me?"),
        ("stapler", "I don't know what a stapler is."),
    ];
    for (label, want) in cases {
        let mut r = Rig::fig1();
        let out = r.send(bring(label));
        assert_eq!(says(&out), [want]);
        assert!(arms(&out).is_empty());
    }
    let mut r = Rig::fig1();
    r.send(seen(vec![det("cup", 5.0, None)]));
    assert_eq!(says(&r.send(bring("cup"))), ["I can see the cup, but I can't tell where it is."]);
}

#[test]
fn nothing_seen_is_said() {
    let mut r = Rig::fig1();
    r.send(seen(vec![]));
    assert_eq!(says(&r.send(intent(Intent::WhatDoYouSee))), ["I don't see anything."]);
}

/// Drives a fresh Fig. 1 rig into one waiting state.
fn into(which: &str) -> Rig {
    into_from(Rig::fig1(), which)
}

/// `r` (a fig1 rig) brought into the state of [`into`].
fn into_from(mut r: Rig, which: &str) -> Rig {
    match which {
        "arm reply (showing)" => {
            r.send(intent(Intent::WhatDoYouSee));
        }
        "point-at motion" => {
            let q = only_arm(&r.send(intent(Intent::WhatDoYouSee)));
            r.send(accepted(q.request_id, 3));
        }
        "pointing" => {
            r.send(this_is("multimeter"));
        }
        "detector start" => {
            let q = points(&r.send(this_is("multimeter")))[0];
            r.send(pointed(q, target(det("cell phone", 100.0, Some(PHONE)))));
        }
        "helix reply" => {
            let q = points(&r.send(this_is("multimeter")))[0];
            let out = r.send(pointed(q, target(det("cell phone", 100.0, Some(PHONE)))));
            collection_started(&mut r, &out);
        }
        "collection" => {
            teach_until_collecting(&mut r, "multimeter", det("cell phone", 100.0, Some(PHONE)), 3);
        }
        "learning" | "model update" | "new detections" => {
            let (_, c) = teach_until_collecting(&mut r, "multimeter", det("cell phone", 100.0, Some(PHONE)), 3);
            let sent = CollectionStatus {
                collection_id: c.collection_id,
                label: "multimeter".into(),
                views: 3,
                of: 14,
                crops: 2,
                phase: CollectPhase::Sent { request_id: 4 },
            };
            r.send(Event::Collection(sent));
            if which != "learning" {
                let done = LearnerStatus { request_id: 4, label: "multimeter".into(), phase: LearnPhase::Done { model_version: 2 } };
                r.send(Event::Learner(done));
            }
            if which == "new detections" {
                r.send(model(2, &["cell phone", "mouse", "cup", "multimeter"]));
            }
        }
        "pick" => {
            let q = only_arm(&r.send(bring("cell phone")));
            r.send(accepted(q.request_id, 3));
        }
        "speech" => {
            r.send(bring("stapler"));
        }
        "perception" => {
            r = Rig::bare();
            r.send(model(1, &["cup"]));
            r.send(bring("cup"));
        }
        other => panic!("no such case {other}"),
    }
    r
}

#[test]
fn a_lesson_trained_before_the_learning_line_is_not_announced() {
    let mut r = into("model update");
    let line = r.cfg.timeouts.learning_line_ms;
    assert!(says(&r.wait(line + 2 * r.cfg.tick_ms)).is_empty(), "trained: no \"Learning.\" in front of \"I learned\"");
    r.send(model(2, &["cell phone", "mouse", "cup", "multimeter"]));
    let out = r.send(seen_v(2, vec![det("multimeter", 100.0, Some(METER))]));
    assert_eq!(says(&out), ["I learned multimeter."]);
}

/// The `interrupt` flags of the sentences in `a`.
fn interrupts(a: &[Action]) -> Vec<bool> {
    a.iter().filter_map(|a| if let Action::Say(s) = a { Some(s.interrupt) } else { None }).collect()
}

#[test]
fn i_learned_cuts_short_a_learning_line_still_being_spoken_and_only_that() {
    let finish = |r: &mut Rig| {
        let done = LearnerStatus { request_id: 4, label: "multimeter".into(), phase: LearnPhase::Done { model_version: 2 } };
        r.send(Event::Learner(done));
        r.send(model(2, &["cell phone", "mouse", "cup", "multimeter"]));
        r.send(seen_v(2, vec![det("multimeter", 100.0, Some(METER))]))
    };
    let mut r = into("learning");
    let line = r.cfg.timeouts.learning_line_ms;
    let out = r.wait(line + r.cfg.tick_ms);
    assert_eq!(says(&out), ["Learning."]);
    let out = finish(&mut r);
    assert_eq!((says(&out), interrupts(&out)), (vec!["I learned multimeter.".to_owned()], vec![true]));

    let mut r = into("learning");
    let id = say_ids(&r.wait(line + r.cfg.tick_ms))[0];
    r.send(said(id));
    let out = finish(&mut r);
    assert_eq!(interrupts(&out), [false], "the learning line was over: nothing to cut");
}

#[test]
fn a_lesson_resumed_after_the_learners_restart_is_said_whether_waited_for_or_not() {
    let status = |phase| Event::Learner(LearnerStatus { request_id: 4, label: "multimeter".into(), phase });
    // Still waited for: "I learned" becomes the interrupted-and-learned line.
    let mut r = into("learning");
    r.send(status(LearnPhase::Resumed { attempt: 2 }));
    assert!(r.d.state().detail().contains("after a restart"), "{}", r.d.state().detail());
    r.send(status(LearnPhase::Done { model_version: 2 }));
    r.send(model(2, &["cell phone", "mouse", "cup", "multimeter"]));
    let out = r.send(seen_v(2, vec![det("multimeter", 100.0, Some(METER))]));
    assert_eq!(says(&out), ["I was interrupted while learning the multimeter; I have learned it now."]);

    // The dialogue gave up waiting (timed out) before the restarted learner finished.
    let mut r = into("learning");
    let out = r.wait(r.cfg.timeouts.learn_ms + r.cfg.tick_ms);
    assert!(!says(&out).is_empty(), "the timeout is said");
    r.finish_speaking();
    assert_eq!(r.name(), "Idle");
    r.send(status(LearnPhase::Resumed { attempt: 2 }));
    let out = r.send(status(LearnPhase::Done { model_version: 2 }));
    assert_eq!(says(&out), ["I was interrupted while learning the multimeter; I have learned it now."]);
    r.finish_speaking();
    let out = says(&r.send(bring("multimeter")));
    assert!(!out.is_empty() && !out.iter().any(|t| t.contains("know what")), "the class is known now: {out:?}");

    // Resumed and failed again: said too, with what to do.
    let mut r = into("learning");
    r.wait(r.cfg.timeouts.learn_ms + r.cfg.tick_ms);
    r.finish_speaking();
    r.send(status(LearnPhase::Resumed { attempt: 3 }));
    let out = r.send(status(LearnPhase::Failed { reason: "interrupted 3 times; giving up".into() }));
    let said = says(&out);
    assert_eq!(said.len(), 1, "{said:?}");
    assert!(said[0].starts_with("I was interrupted while learning the multimeter and could not finish"), "{said:?}");
    // Another request's ending, never resumed, is not ours to announce.
    let out = r.send(Event::Learner(LearnerStatus { request_id: 9, label: "cup".into(), phase: LearnPhase::Done { model_version: 3 } }));
    assert!(says(&out).is_empty());
}

#[test]
fn every_wait_times_out_with_a_spoken_failure() {
    let t = InteractionConfig::default().timeouts;
    let cases = [
        ("arm reply (showing)", t.arm_reply_ms, Some("Sorry, pointing at the cell phone took too long. Please ask me again."), "Speaking"),
        ("point-at motion", t.point_ms, Some("Sorry, pointing at the cell phone took too long. Please ask me again."), "Speaking"),
        ("pointing", t.pointing_ms, Some("Sorry, finding where you point took too long. Please point at it again and tell me what it is."), "Speaking"),
        ("detector start", t.arm_reply_ms, Some("Sorry, starting to look at the multimeter took too long. Please point at it again and tell me what it is."), "Speaking"),
        ("helix reply", t.arm_reply_ms, Some("Sorry, starting to look at the multimeter took too long. Please point at it again and tell me what it is."), "Speaking"),
        ("collection", t.collect_ms, Some("I could not finish looking at the multimeter: it took too long. I will look at it again."), "StartingCollection"),
        ("learning", t.learn_ms, Some("Sorry, learning the multimeter took too long. Please point at it again and tell me what it is."), "Speaking"),
        ("model update", t.model_update_ms, Some("I trained on the multimeter, but the new model did not arrive. Please point at it again and tell me what it is."), "Speaking"),
        ("new detections", t.model_update_ms, Some("I learned multimeter."), "Speaking"),
        ("pick", t.pick_ms, Some("Sorry, fetching the cell phone took too long. Ask me again to bring you the cell phone."), "Speaking"),
        ("speech", t.speak_ms, None, "Idle"),
        ("perception", t.perception_wait_ms, Some("I still can't see the table. Please ask me again later."), "Speaking"),
    ];
    for (which, ms, want, state) in cases {
        let mut r = into(which);
        let before = r.name();
        let early = r.wait(ms.saturating_sub(300));
        assert_eq!(r.name(), before, "{which}: gave up early: {early:?}");
        let out = r.wait(600);
        let got = says(&out);
        let got: Vec<&str> = got.iter().map(|s| s.as_str()).filter(|s| !s.starts_with("I can't see the table") && !s.starts_with("Still ")).collect();
        assert_eq!(got, want.into_iter().collect::<Vec<_>>(), "{which}");
        assert_eq!(r.name(), state, "{which}");
        assert!(r.d.counters().timeouts >= 1, "{which}");
        let arm_moving = matches!(which, "point-at motion" | "pick" | "arm reply (showing)");
        if which == "collection" {
            assert_eq!(collects(&out).len(), 1, "{which}: collected again");
            assert_eq!(r.d.counters().collection_retries, 1);
        }
        if arm_moving {
            assert!(arms(&out).iter().any(|a| a.command == ArmCommand::Home), "{which}: arm sent home");
        }
        if state == "Speaking" {
            r.finish_speaking();
            assert_eq!(r.name(), "Idle", "{which}");
        }
    }
}

#[test]
fn arm_rejections_and_failures_are_spoken() {
    // A rejected pick.
    let mut r = Rig::fig1();
    let q = only_arm(&r.send(bring("cell phone")));
    let out = r.send(Event::ArmReply { request_id: q.request_id, result: Ok(ArmReply::Rejected { reason: "out of reach".into() }) });
    assert_eq!(says(&out), ["My arm cannot do that: out of reach. Ask me again to bring you the cell phone."]);
    assert_eq!(r.d.counters().arm_rejected, 1);

    // A pick that fails half way goes home.
    let mut r = Rig::fig1();
    let q = only_arm(&r.send(bring("cell phone")));
    r.send(accepted(q.request_id, 40));
    let out = r.send(arm_ev(40, ArmEventKind::Failed { reason: "grasp slipped".into() }));
    assert_eq!(says(&out), ["My arm stopped: grasp slipped. Ask me again to bring you the cell phone."]);
    assert_eq!(only_arm(&out).command, ArmCommand::Home);

    // A point-at that cannot be reached is said, and the next object is shown.
    let mut r = Rig::fig1();
    let q = only_arm(&r.send(intent(Intent::WhatDoYouSee)));
    let out = r.send(Event::ArmReply { request_id: q.request_id, result: Ok(ArmReply::Rejected { reason: "no IK solution".into() }) });
    assert_eq!(says(&out), ["A cell phone, but I cannot point at it: no IK solution."]);
    let out = r.send(said(say_ids(&out)[0]));
    assert_eq!(only_arm(&out).command, ArmCommand::PointAt { target: p(MOUSE), standoff: 0.25 });

    // A query that fails (no arm on the bus).
    let mut r = Rig::fig1();
    let q = only_arm(&r.send(bring("cell phone")));
    let out = r.send(Event::ArmReply { request_id: q.request_id, result: Err("no reply within 5000 ms".into()) });
    assert_eq!(says(&out), ["My arm did not answer: no reply within 5000 ms. Ask me again to bring you the cell phone."]);

    // A helix preempted by someone else.
    let mut r = into("collection");
    let out = r.send(arm_ev(3, ArmEventKind::Preempted));
    assert_eq!(says(&out), ["I could not finish looking at the multimeter: my arm stopped: another motion replaced mine. I will look at it again."]);

    // The detector failing the collection.
    let mut r = into("collection");
    let out = fail_collection(&mut r, "lost track");
    assert_eq!(says(&out), ["I could not finish looking at the multimeter: lost track. I will look at it again."]);

    // The learner failing.
    let mut r = into("learning");
    let failed = LearnerStatus { request_id: 4, label: "multimeter".into(), phase: LearnPhase::Failed { reason: "no crops".into() } };
    assert_eq!(says(&r.send(Event::Learner(failed))), ["I could not learn the multimeter: no crops. Please point at it again and tell me what it is."]);
}

#[test]
fn arm_events_that_overtake_the_reply_count_as_its_acceptance() {
    let mut r = Rig::fig1();
    let q = only_arm(&r.send(intent(Intent::WhatDoYouSee)));
    r.send(arm_ev_of(q.request_id + 100, 51, ArmEventKind::Finished));
    assert_eq!(r.name(), "Showing", "another request's event changes nothing");
    r.send(arm_ev_of(q.request_id, 50, ArmEventKind::Started));
    let out = r.send(arm_ev_of(q.request_id, 50, ArmEventKind::Finished));
    assert_eq!(says(&out), ["A cell phone."], "the Finished is applied before the reply");
    let out = r.send(accepted(q.request_id, 50));
    assert!(says(&out).is_empty() && arms(&out).is_empty(), "the late reply changes nothing: {out:?}");
}

#[test]
fn handover_without_a_hand_keeps_the_object() {
    let mut r = Rig::fig1();
    r.wait(r.cfg.skeleton_max_age_ms + 100);
    r.send(seen(vec![det("cell phone", 100.0, Some(PHONE))]));
    let q = only_arm(&r.send(bring("cell phone")));
    r.send(accepted(q.request_id, 3));
    let out = r.send(arm_ev(3, ArmEventKind::Finished));
    assert_eq!(says(&out), ["I can't see your hand, so I will keep the cell phone."]);
    assert!(arms(&out).is_empty());
}

#[test]
fn not_understood_is_said_and_counted_without_losing_the_state() {
    let mut r = Rig::fig1();
    let nu = || intent(Intent::NotUnderstood { text: "blah".into() });
    assert_eq!(says(&r.send(nu())), ["I didn't understand. Please say it again."]);
    assert_eq!(r.name(), "Speaking");
    let mut r = into("collection");
    assert_eq!(says(&r.send(nu())), ["I didn't understand. Please say it again."]);
    assert_eq!(r.name(), "Collecting");
    r.send(nu());
    assert_eq!(r.d.counters().not_understood, 2);
}

#[test]
fn busy_requests_are_refused_while_collecting_learning_or_fetching() {
    for which in ["collection", "learning", "pick"] {
        let mut r = into(which);
        let before = r.d.state().clone();
        let out = r.send(bring("mouse"));
        let s = says(&out);
        assert_eq!(s.len(), 1, "{which}");
        assert!(s[0].starts_with("I am busy ") && s[0].ends_with("Say stop to cancel."), "{which}: {s:?}");
        assert!(arms(&out).is_empty());
        assert_eq!(r.d.state(), &before, "{which}");
    }
}

#[test]
fn stop_always_stops_the_arm() {
    for which in ["point-at motion", "collection", "learning", "pick", "speech"] {
        let mut r = into(which);
        let out = r.send(intent(Intent::Stop));
        assert_eq!(only_arm(&out).command, ArmCommand::Stop, "{which}");
        let Some(Action::Say(s)) = out.iter().find(|a| matches!(a, Action::Say(_))) else { panic!() };
        assert_eq!((s.text.as_str(), s.interrupt), ("OK, I stopped.", true));
        r.finish_speaking();
        assert_eq!(r.name(), "Idle", "{which}");
    }
}

#[test]
fn wrong_apologises_and_goes_back() {
    let mut r = into("point-at motion");
    let out = r.send(intent(Intent::Wrong));
    assert_eq!(says(&out), ["Sorry. Point at the object and tell me what it is."]);
    assert_eq!(only_arm(&out).command, ArmCommand::Home);
    let mut r = into("pick");
    let out = r.send(intent(Intent::No));
    assert_eq!(says(&out), ["Sorry. I stopped."]);
    assert_eq!(only_arm(&out).command, ArmCommand::Home);
    let mut r = Rig::fig1();
    assert_eq!(says(&r.send(intent(Intent::Yes))), ["I did not ask a question."]);
}

#[test]
fn a_new_request_interrupts_showing() {
    let mut r = into("point-at motion");
    let out = r.send(this_is("multimeter"));
    assert_eq!(only_arm(&out).command, ArmCommand::Home);
    assert_eq!(points(&out).len(), 1);
    assert_eq!(r.name(), "AwaitingPointing");
    let out = r.send(arm_ev(3, ArmEventKind::Finished));
    assert!(says(&out).is_empty(), "the old point-at's events no longer count");
}

#[test]
fn help_says_what_it_can_do() {
    let mut r = Rig::fig1();
    let s = says(&r.send(intent(Intent::Help)));
    assert!(s[0].starts_with("You can ask me what I see"), "{s:?}");
    let mut r = into("collection");
    r.send(intent(Intent::Help));
    assert_eq!(r.name(), "Collecting");
}

#[test]
fn perception_lost_and_back() {
    let mut r = Rig::with(InteractionConfig { perception_stale_ms: 1_000, ..InteractionConfig::default() });
    r.send(model(1, &["cup"]));
    // Before any detections a request waits for perception.
    let out = r.send(bring("cup"));
    assert_eq!(says(&out), ["Wait, I can't see the table right now."]);
    assert_eq!(r.name(), "WaitingForPerception");
    let published = r.log.iter().rev().find_map(|a| if let Action::State { detail, .. } = a { Some(detail.clone()) } else { None });
    assert_eq!(published.as_deref(), Some("waiting for perception to bring the cup; perception lost"));
    // A newer request replaces the pending one.
    r.send(bring("mouse"));
    let out = r.send(seen(vec![det("cup", 1.0, Some(PHONE))]));
    assert_eq!(says(&out), ["I can see again.", "I don't know what a mouse is."]);
    r.finish_speaking();

    // Detections stop (the GPU host restarts): said once, then back.
    let out = r.wait(r.cfg.perception_stale_ms + 300);
    assert_eq!(says(&out), ["I can't see the table; I am waiting for my perception."]);
    assert!(!r.d.perception_ok());
    assert_eq!(says(&r.wait(2_000)), Vec::<String>::new(), "said once");
    let out = r.send(seen(vec![det("cup", 1.0, Some(PHONE))]));
    assert_eq!(says(&out), ["I can see again."]);
    assert_eq!(r.d.counters().perception_lost, 1);
    // Eye-in-hand detections do not count as perception of the table.
    let eye = Detections { camera: CameraId::EyeInHand, frame_id: 2, stamp_ns: 2, model_version: 1, detections: vec![] };
    r.send(Event::Detections(eye));
    assert_eq!(r.d.known().len(), 1);
}

#[test]
fn stale_answers_are_ignored() {
    let mut r = Rig::fig1();
    let out = r.send(bring("stapler"));
    let id = say_ids(&out)[0];
    r.send(said(id + 100));
    assert_eq!(r.name(), "Speaking");
    r.send(accepted(9999, 1));
    r.send(arm_ev(1, ArmEventKind::Finished));
    assert_eq!(r.name(), "Speaking");
    r.send(said(id));
    assert_eq!(r.name(), "Idle");
}

#[test]
fn every_state_is_published_once_per_change() {
    let r = into("collection");
    let mut last: Option<(&str, String)> = None;
    for a in &r.log {
        if let Action::State { name, detail } = a {
            assert_ne!(last.as_ref(), Some(&(*name, detail.clone())), "republished an unchanged state");
            last = Some((*name, detail.clone()));
        }
    }
    assert!(matches!(r.d.state(), State::Collecting { .. }));
    assert!(matches!(State::Showing { objects: vec![], index: 0, step: ShowStep::Saying { say: 1 }, deadline: 0 }.detail().as_str(), "done showing"));
    let f = State::Fetching { label: "cup".into(), step: FetchStep::HandOverRequested { request: 1 }, deadline: 0 };
    assert_eq!(f.detail(), "handing over the cup");
}

/// A helix the arm refuses: the robot says why and asks for the object closer, then listens.
/// The arm moves only for a collection the detector has taken; one it refuses is retried.
#[test]
fn the_helix_waits_for_the_detector_and_a_refused_start_is_retried() {
    let mut r = Rig::fig1();
    let q = points(&r.send(this_is("multimeter")))[0];
    let out = r.send(pointed(q, target(det("cell phone", 100.0, Some(PHONE)))));
    let c = collects(&out).pop().expect("collect request");
    assert!(arms(&out).is_empty());
    let other = CollectionStatus { collection_id: c.collection_id + 50, label: c.label.clone(), views: 0, of: 0, crops: 0, phase: CollectPhase::Collecting };
    assert!(arms(&r.send(Event::Collection(other))).is_empty(), "another collection's status starts nothing");
    let refused = CollectionStatus { collection_id: c.collection_id, label: c.label.clone(), views: 0, of: 0, crops: 0, phase: CollectPhase::Failed { reason: "the eye-in-hand camera is silent".into() } };
    let out = r.send(Event::Collection(refused));
    assert_eq!(says(&out), ["I could not finish looking at the multimeter: the eye-in-hand camera is silent. I will look at it again."]);
    assert!(arms(&out).is_empty(), "still no helix: {out:?}");
    let again = collects(&out).pop().expect("collected again");
    assert_ne!(again.collection_id, c.collection_id);
    let helix = only_arm(&collection_started(&mut r, &out));
    assert_eq!((helix.request_id, r.name()), (again.arm_request_id, "StartingCollection"));
}

#[test]
fn a_refused_collection_asks_for_the_object_closer_and_listens_again() {
    let mut r = Rig::fig1();
    let q = points(&r.send(this_is("multimeter")))[0];
    let out = r.send(pointed(q, target(det("cell phone", 100.0, Some(PHONE)))));
    let helix = only_arm(&collection_started(&mut r, &out));
    assert!(matches!(helix.command, ArmCommand::CollectHelix { .. }));
    let reason = "the best arc has 3 views, 8 needed";
    let out = r.send(Event::ArmReply { request_id: helix.request_id, result: Ok(ArmReply::Rejected { reason: reason.into() }) });
    assert_eq!(
        says(&out),
        ["My arm cannot reach around the multimeter to look at it. Please move it closer to me and tell me what it is."]
    );
    assert!(collects(&out).is_empty());
    r.finish_speaking();
    assert_eq!(r.name(), "Idle", "back to listening");
    let out = r.send(this_is("multimeter"));
    assert_eq!(points(&out).len(), 1, "the next 'this is' is served");
}

/// Only an arc of the helix is reachable: the robot says so before it moves and expects that many views.
#[test]
fn a_partial_collection_is_announced_with_its_views() {
    let mut r = Rig::fig1();
    let q = points(&r.send(this_is("multimeter")))[0];
    let out = r.send(pointed(q, target(det("cell phone", 100.0, Some(PHONE)))));
    let helix = only_arm(&collection_started(&mut r, &out));
    let reply = ArmReply::Accepted { motion_id: 9, views: 9, arc_deg: 120.0 };
    let out = r.send(Event::ArmReply { request_id: helix.request_id, result: Ok(reply) });
    assert_eq!(says(&out), ["I can only see the multimeter from one side, so I will learn it from 9 views."]);
    let State::Collecting { of, .. } = r.d.state() else { panic!("{}", r.name()) };
    assert_eq!(*of, 9);
}

/// The detector reports the running collection of the multimeter failed, with no crops.
fn fail_collection(r: &mut Rig, reason: &str) -> Vec<Action> {
    let State::Collecting { collection, .. } = r.d.state() else { panic!("not collecting: {}", r.name()) };
    let failed = CollectionStatus {
        collection_id: *collection,
        label: "multimeter".into(),
        views: 2,
        of: 14,
        crops: 0,
        phase: CollectPhase::Failed { reason: reason.into() },
    };
    r.send(Event::Collection(failed))
}

/// A collection that fails twice (retries = 1) ends in a spoken next step and the robot listens again.
#[test]
fn a_collection_failing_twice_asks_to_point_again() {
    let mut r = into("collection");
    let fail = |r: &mut Rig| fail_collection(r, "lost track");
    let out = fail(&mut r);
    let helix = only_arm(&collection_started(&mut r, &out));
    assert!(matches!(helix.command, ArmCommand::CollectHelix { .. }), "collected again");
    r.send(accepted(helix.request_id, 7));
    assert_eq!(r.name(), "Collecting");
    let out = fail(&mut r);
    assert_eq!(says(&out), ["I could not collect pictures of the multimeter: lost track. Please point at it again and tell me what it is."]);
    assert_eq!(only_arm(&out).command, ArmCommand::Home);
    r.finish_speaking();
    assert_eq!(r.name(), "Idle");
}

/// While the person waits on a long collection the robot is never silent for longer than `silence_ms`.
#[test]
fn the_watchdog_says_what_the_robot_is_doing_during_long_waits() {
    let mut r = into("collection");
    let silence = r.cfg.timeouts.silence_ms;
    let out = r.wait(silence + 200);
    let lines = says(&out);
    assert_eq!(lines.len(), 1, "{lines:?}");
    assert!(lines[0].starts_with("Still collecting the multimeter"), "{lines:?}");
    assert_eq!(r.d.counters().progress_lines, 1);
    assert_eq!(r.name(), "Collecting", "the watchdog does not change the state");
    let mut r = Rig::fig1();
    let out = r.wait(3 * silence);
    assert!(!says(&out).iter().any(|l| l.starts_with("Still")), "no progress lines while idle: {:?}", says(&out));
}

/// Pointing at a depth blob the detector could not name teaches it as a new class, with no
/// "I thought it was" and no correction for the learner.
#[test]
fn an_unknown_object_is_taught_without_a_correction() {
    let mut r = Rig::fig1();
    let (out, c) = teach_until_collecting(&mut r, "breadboard", det(hri_protocol::UNKNOWN_OBJECT, 200.0, Some(PHONE)), 5);
    assert_eq!(says(&out), ["So this is a breadboard.", "I am looking at the breadboard."]);
    assert_eq!(c.correction_of, None);
    let mut r = Rig::fig1();
    let (_, c) = teach_until_collecting(&mut r, "cup", det(hri_protocol::UNKNOWN_OBJECT, 200.0, Some(PHONE)), 5);
    assert_eq!(c.correction_of, None, "a known label on an unnamed blob refines it, without a correction");
}

/// A detection whose centroid is off the table (the new class firing on a wall behind the
/// robot) is neither named nor fetched; the one on the table is.
#[test]
fn detections_off_the_table_are_ignored() {
    let mut r = Rig::fig1();
    r.send(model(2, &["cell phone", "mouse", "cup", "probe"]));
    let mut wall = det("probe", 20.0, Some([-1.6, -0.5, 0.01]));
    wall.score = 0.99;
    let mut on_table = det("probe", 200.0, Some([0.6, 0.1, 0.02]));
    on_table.score = 0.6;
    r.send(seen(vec![wall.clone()]));
    let out = r.send(bring("probe"));
    assert_eq!(says(&out), ["I can't see a probe, can you show me?"], "the wall is no probe");
    r.finish_speaking();
    r.send(seen(vec![wall, on_table]));
    let q = only_arm(&r.send(bring("probe")));
    assert_eq!(q.command, ArmCommand::Pick { target: p([0.6, 0.1, 0.02]) });
}

/// Right after a lesson the new class may win on another object before it wins on the taught
/// one from the fixed camera: "bring me the X" takes the object standing where X was taught,
/// and says so; a detection of X there is taken as usual.
#[test]
fn a_taught_object_is_fetched_from_where_it_was_taught() {
    let elsewhere = [0.9, -0.4, 0.05];
    let mut r = into("new detections");
    let out = r.send(seen_v(2, vec![det("cell phone", 100.0, Some(PHONE)), det("multimeter", 300.0, Some(elsewhere))]));
    assert_eq!(says(&out), ["I learned multimeter."]);
    r.finish_speaking();
    let out = r.send(bring("multimeter"));
    assert_eq!(says(&out), ["I will bring you the multimeter from where you showed it to me."]);
    assert_eq!(only_arm(&out).command, ArmCommand::Pick { target: p(PHONE) });
    assert_eq!(r.d.counters().fetched_by_memory, 1);

    let mut r = into("new detections");
    r.send(seen_v(2, vec![det("multimeter", 100.0, Some(PHONE)), det("multimeter", 300.0, Some(elsewhere))]));
    r.finish_speaking();
    let out = r.send(bring("multimeter"));
    assert_eq!(says(&out), ["I will bring you the multimeter."]);
    assert_eq!(only_arm(&out).command, ArmCommand::Pick { target: p(PHONE) }, "the one where it was taught");
    assert_eq!(r.d.counters().fetched_by_memory, 0);
}

/// Nothing where the person points twice in a row: the robot asks for the object closer.
#[test]
fn nothing_seen_twice_where_the_person_points_asks_for_the_object_closer() {
    let mut r = Rig::fig1();
    let mut heard = Vec::new();
    for _ in 0..2 {
        let q = points(&r.send(this_is("tape measure")))[0];
        heard.extend(says(&r.send(pointed(q, PointingOutcome::NothingThere))));
        r.finish_speaking();
    }
    assert_eq!(
        heard,
        [
            "I don't see anything where you are pointing. Please point at the object again and tell me what it is.",
            "I still don't see anything where you are pointing. Please move it closer to me and tell me what it is.",
        ]
    );
    assert_eq!(r.name(), "Idle");
}

fn classes(a: &[Action]) -> Vec<ClassesRequest> {
    a.iter().filter_map(|a| if let Action::Classes(q) = a { Some(q.clone()) } else { None }).collect()
}

fn changed(request_id: u64, version: u64) -> Event {
    Event::Classes { request_id, result: Ok(ClassesReply::Changed { version, change: "forgot cup".into() }) }
}

/// Says "Shall I forget the cup?" and lets it be spoken.
fn asked_to_forget_the_cup() -> Rig {
    let mut r = Rig::fig1();
    let out = r.send(intent(Intent::Forget { label: "cup".into() }));
    assert_eq!(says(&out), ["Shall I forget the cup?"]);
    assert!(classes(&out).is_empty(), "nothing is forgotten before the person says yes");
    assert_eq!(r.name(), "ConfirmingForget");
    r.send(said(say_ids(&out)[0]));
    r
}

#[test]
fn forget_asks_first_and_only_a_yes_reaches_the_learner() {
    let mut r = asked_to_forget_the_cup();
    let out = r.send(intent(Intent::Yes));
    let q = classes(&out);
    assert_eq!(q.len(), 1);
    assert_eq!(q[0].command, ClassesCommand::Forget { label: "cup".into() });
    assert_eq!(r.name(), "ChangingClasses");
    assert!(says(&r.send(changed(q[0].request_id + 1, 2))).is_empty(), "another request's answer");
    let out = r.send(changed(q[0].request_id, 2));
    assert_eq!(says(&out), ["I forgot the cup."]);
    assert!(!r.d.known().contains("cup"), "the cup is no longer among the classes it can name");
    assert_eq!(r.d.counters().forgotten, 1);

    let mut r = asked_to_forget_the_cup();
    let out = r.send(intent(Intent::No));
    assert_eq!(says(&out), ["I will keep the cup."]);
    assert!(classes(&out).is_empty());
    assert_eq!(r.d.counters().forgotten, 0);

    // No answer at all keeps it too, and says so.
    let mut r = asked_to_forget_the_cup();
    let out = r.wait(r.cfg.timeouts.confirm_ms + 2 * r.cfg.tick_ms);
    assert_eq!(says(&out), ["Sorry, waiting for your answer about the cup took too long. I will keep the cup."]);
    assert!(classes(&out).is_empty());

    let mut r = Rig::fig1();
    let out = r.send(intent(Intent::Forget { label: "stapler".into() }));
    assert_eq!(says(&out), ["I don't know a stapler, so there is nothing to forget."]);
    assert!(classes(&out).is_empty());
}

#[test]
fn a_refused_or_unanswered_forget_is_spoken() {
    let mut r = asked_to_forget_the_cup();
    let q = classes(&r.send(intent(Intent::Yes)))[0].clone();
    let refused = Event::Classes { request_id: q.request_id, result: Ok(ClassesReply::Refused { reason: "cup is a base class".into() }) };
    assert_eq!(says(&r.send(refused)), ["I could not change what I know: cup is a base class. Please ask me again."]);
    let mut r = asked_to_forget_the_cup();
    let q = classes(&r.send(intent(Intent::Yes)))[0].clone();
    let lost = Event::Classes { request_id: q.request_id, result: Err("no answer from learner/classes".into()) };
    assert_eq!(says(&r.send(lost)), ["I could not change what I know: no answer from learner/classes. Please ask me again."]);
    let mut r = asked_to_forget_the_cup();
    r.send(intent(Intent::Yes));
    let out = r.wait(r.cfg.timeouts.classes_ms + 2 * r.cfg.tick_ms);
    assert_eq!(says(&out), ["I could not change what I know: the learner did not answer. Please ask me again."]);
    assert_eq!(r.d.counters().classes_failed, 1);
}

/// Teaches the multimeter to "I learned multimeter." (model 1 before, 2 after) and lets it be spoken.
fn just_learned_the_multimeter() -> Rig {
    just_learned_the_multimeter_from(Rig::fig1())
}

fn just_learned_the_multimeter_from(r: Rig) -> Rig {
    let mut r = into_from(r, "model update");
    r.send(model(2, &["cell phone", "mouse", "cup", "multimeter"]));
    let out = r.send(seen_v(2, vec![det("multimeter", 100.0, Some(METER))]));
    assert_eq!(says(&out), ["I learned multimeter."]);
    r.finish_speaking();
    r
}

#[test]
fn undo_or_no_right_after_a_lesson_rolls_it_back() {
    for words in [Intent::Undo, Intent::Wrong, Intent::No] {
        let mut r = just_learned_the_multimeter();
        let out = r.send(intent(words.clone()));
        let q = classes(&out);
        assert_eq!(q.len(), 1, "{words:?}");
        assert_eq!(q[0].command, ClassesCommand::Rollback { version: 1 }, "back to the model before the lesson");
        let out = r.send(changed(q[0].request_id, 3));
        assert_eq!(says(&out), ["All right, I took back what I just learned about the multimeter."]);
        assert_eq!(r.d.counters().undone, 1);
        r.finish_speaking();
        // Taken back once: a second undo has nothing to take back.
        let out = r.send(intent(Intent::Undo));
        assert!(classes(&out).is_empty());
        assert_eq!(says(&out), ["I have not just learned anything, so there is nothing to undo. You can ask me to forget an object."]);
    }
}

#[test]
fn a_no_right_after_a_lesson_heard_over_loud_noise_is_asked_about_first() {
    let no = |intent: Intent, snr_db: f32| Event::Heard { utterance: None, intent, source: UtteranceSource::Speech { confidence: 1.0, margin: Some(8.0), snr_db: Some(snr_db) } };
    // A sure "that's wrong" in a quiet room: taken back at once, as typed words are (a spoken
    // bare "no" is always asked about: `an_unsure_no_right_after_a_lesson_...`).
    let mut r = just_learned_the_multimeter();
    assert_eq!(classes(&r.send(no(Intent::Wrong, 30.0))).len(), 1);
    for (answer, rolled_back) in [(Intent::Yes, true), (Intent::No, false)] {
        let mut r = just_learned_the_multimeter();
        let out = r.send(no(Intent::Wrong, 8.0));
        assert!(classes(&out).is_empty(), "nothing changed yet");
        assert_eq!(says(&out), ["Shall I take back what I just learned about the multimeter?"]);
        r.finish_asking();
        let out = r.send(intent(answer.clone()));
        assert_eq!(classes(&out).len(), usize::from(rolled_back), "{answer:?}");
        if !rolled_back {
            assert_eq!(says(&out), ["Sorry, I misheard. Please say it again."]);
        }
    }
    // So is a "no, the X" over loud noise (a fetch was heard as one at 5 dB).
    let mut r = just_learned_the_multimeter();
    let out = r.send(no(Intent::Instead { label: "cup".into() }, 8.0));
    assert_eq!((says(&out), classes(&out).len()), (vec!["Shall I take back what I just learned about the multimeter?".to_owned()], 0));
    let mut r = just_learned_the_multimeter();
    assert_eq!(classes(&r.send(no(Intent::Instead { label: "cup".into() }, 30.0))).len(), 1, "in a quiet room at once");
    // With nothing to take back, a noisy no is what it was.
    let mut r = Rig::fig1();
    assert_eq!(says(&r.send(no(Intent::No, 8.0))), ["Sorry. Point at the object and tell me what it is."]);
}

#[test]
fn an_unsure_no_right_after_a_lesson_is_asked_about_and_otherwise_not_understood() {
    let unsure = |intent: Intent| Event::Heard { utterance: None, intent, source: UtteranceSource::Speech { confidence: 0.6, margin: Some(1.5), snr_db: Some(30.0) } };
    for words in [Intent::Wrong, Intent::No] {
        let mut r = just_learned_the_multimeter();
        let out = r.send(unsure(words.clone()));
        assert!(classes(&out).is_empty(), "{words:?}: nothing changed yet");
        assert_eq!(says(&out), ["Shall I take back what I just learned about the multimeter?"], "{words:?}");
        r.finish_asking();
        assert_eq!(classes(&r.send(intent(Intent::Yes))).len(), 1, "{words:?}: yes takes it back");
    }
    // A spoken bare "no" is asked about even when heard sure ("help" is heard so); a sure
    // "that's wrong" and a typed "no" take it back at once.
    let mut r = just_learned_the_multimeter();
    assert_eq!(says(&r.send(sure(Intent::No))), ["Shall I take back what I just learned about the multimeter?"]);
    r.finish_asking();
    assert!(classes(&r.send(intent(Intent::No))).is_empty(), "no: it is kept");
    for words in [sure(Intent::Wrong), intent(Intent::No)] {
        let mut r = just_learned_the_multimeter();
        assert_eq!(classes(&r.send(words)).len(), 1, "taken back at once");
    }
    // With no lesson to take back, an unsure "that's wrong" is not understood, as before.
    let mut r = Rig::fig1();
    assert_eq!(says(&r.send(unsure(Intent::Wrong))), ["I didn't understand. Please say it again."]);
}

#[test]
fn undo_is_only_for_the_lesson_just_learned() {
    // Too late.
    let mut r = just_learned_the_multimeter();
    r.wait(r.cfg.timeouts.undo_window_ms + r.cfg.tick_ms);
    let out = r.send(intent(Intent::Undo));
    assert!(classes(&out).is_empty());
    assert_eq!(r.name(), "Speaking");
    // "no" long after is the old apology, not an undo.
    let mut r = just_learned_the_multimeter();
    r.wait(r.cfg.timeouts.undo_window_ms + r.cfg.tick_ms);
    assert_eq!(says(&r.send(intent(Intent::No))), ["Sorry. Point at the object and tell me what it is."]);
    // Another request came in between.
    let mut r = just_learned_the_multimeter();
    r.send(bring("cell phone"));
    r.send(intent(Intent::Stop));
    r.finish_speaking();
    assert!(classes(&r.send(intent(Intent::Undo))).is_empty());
    // A newer model (a lesson elsewhere) since: undoing would take that back too.
    let mut r = just_learned_the_multimeter();
    r.send(model(3, &["cell phone", "mouse", "cup", "multimeter", "pliers"]));
    assert!(classes(&r.send(intent(Intent::Undo))).is_empty());
    // Nothing learned at all.
    let mut r = Rig::fig1();
    assert!(classes(&r.send(intent(Intent::Undo))).is_empty());
}

#[test]
fn forget_and_undo_wait_while_the_robot_is_busy() {
    let mut r = into("collection");
    let out = r.send(intent(Intent::Forget { label: "cup".into() }));
    assert!(classes(&out).is_empty());
    assert!(says(&out)[0].starts_with("I am busy collecting the multimeter"), "{:?}", says(&out));
    assert_eq!(r.name(), "Collecting");
    let out = r.send(intent(Intent::Undo));
    assert!(classes(&out).is_empty() && says(&out)[0].starts_with("I am busy"));
}

#[test]
fn a_forgotten_label_in_detections_of_the_older_model_is_not_named() {
    let mut r = just_learned_the_multimeter();
    r.send(model(3, &["cell phone", "mouse", "cup"]));
    // The detector still runs model 2 for a moment.
    r.send(seen_v(2, vec![det("multimeter", 100.0, Some(METER)), det("mouse", 300.0, Some(MOUSE))]));
    assert!(!r.d.known().contains("multimeter"));
    assert!(r.d.known().contains("mouse"));
    assert_eq!(says(&r.send(bring("multimeter"))), ["I don't know what a multimeter is."]);
}

#[test]
fn a_request_while_asking_whether_to_forget_keeps_the_class_and_is_served() {
    let mut r = asked_to_forget_the_cup();
    let out = r.send(bring("cell phone"));
    assert!(classes(&out).is_empty(), "nothing forgotten");
    assert_eq!(says(&out), ["I will bring you the cell phone."]);
    assert_eq!(r.name(), "Fetching");
}

/// Under every threshold of the default `ConfirmPolicy`, the yes's 0.4 among them.
fn unsure(i: Intent) -> Event {
    Event::Heard { utterance: None, intent: i, source: UtteranceSource::Speech { confidence: 0.35, margin: Some(5.0), snr_db: None } }
}

fn close_call(i: Intent) -> Event {
    Event::Heard { utterance: None, intent: i, source: UtteranceSource::Speech { confidence: 0.95, margin: Some(0.2), snr_db: None } }
}

fn sure(i: Intent) -> Event {
    Event::Heard { utterance: None, intent: i, source: UtteranceSource::Speech { confidence: 0.99, margin: Some(8.0), snr_db: None } }
}

#[test]
fn an_unsure_command_is_confirmed_before_acting() {
    // Low confidence or a runner-up of another intent close behind: asked, nothing moves.
    for ev in [unsure(Intent::Bring { label: "cell phone".into() }), close_call(Intent::Bring { label: "cell phone".into() })] {
        let mut r = Rig::fig1();
        let out = r.send(ev);
        assert_eq!(says(&out), ["Did you say the cell phone?"]);
        assert!(arms(&out).is_empty(), "nothing moves before the answer");
        assert_eq!(r.name(), "ConfirmingHeard");
        assert_eq!(r.d.counters().heard_confirmations, 1);
        r.finish_asking();
        let out = r.send(intent(Intent::Yes));
        assert_eq!(says(&out), ["I will bring you the cell phone."]);
        assert!(matches!(only_arm(&out).command, ArmCommand::Pick { .. }));
    }
    // A sure recognition is acted on at once.
    let mut r = Rig::fig1();
    let out = r.send(sure(Intent::Bring { label: "cell phone".into() }));
    assert_eq!(says(&out), ["I will bring you the cell phone."]);
    // "this is", "what do you see" and "undo" are asked about too.
    let mut r = Rig::fig1();
    assert_eq!(says(&r.send(unsure(Intent::ThisIs { label: "multimeter".into() }))), ["Did you say this is a multimeter?"]);
    r.finish_asking();
    assert_eq!(points(&r.send(intent(Intent::Yes))).len(), 1, "yes asks the gesture tracker");
    let mut r = Rig::fig1();
    assert_eq!(says(&r.send(unsure(Intent::WhatDoYouSee))), ["Did you ask what I see?"]);
    // An unsure "help" is asked about, and yes answers it (was "I didn't understand").
    let mut r = Rig::fig1();
    assert_eq!(says(&r.send(unsure(Intent::Help))), ["Did you ask what I can do?"]);
    r.finish_asking();
    let help = says(&r.send(intent(Intent::Yes)));
    assert_eq!(help.len(), 1);
    assert_eq!(help[0], r.cfg.sentences.help, "yes gives the help line");
    let mut r = just_learned_the_multimeter();
    assert_eq!(says(&r.send(unsure(Intent::Undo))), ["Did you say undo?"]);
    assert!(classes(&r.send(intent(Intent::No))).is_empty());
}

#[test]
fn a_second_miss_in_a_row_adds_what_the_person_can_say() {
    let mut r = Rig::fig1();
    let help = r.cfg.sentences.help.clone();
    // "help" heard as "no" after a lesson: the take-back asked about and declined, twice.
    let mut r2 = just_learned_the_multimeter();
    for line in ["Sorry, I misheard. Please say it again.".to_owned(), format!("Sorry, I misheard. Please say it again. {help}")] {
        assert_eq!(says(&r2.send(sure(Intent::No))), ["Shall I take back what I just learned about the multimeter?"]);
        r2.finish_asking();
        assert_eq!(says(&r2.send(sure(Intent::No))), [line]);
        r2.finish_speaking();
    }
    assert_eq!(r2.d.counters().help_offered, 1);
    // A denied question and words not understood count alike; the count starts again after.
    r.send(unsure(Intent::Bring { label: "cup".into() }));
    r.finish_asking();
    assert_eq!(says(&r.send(intent(Intent::No))), ["Sorry, I misheard. Please say it again."]);
    r.finish_speaking();
    let nu = || intent(Intent::NotUnderstood { text: String::new() });
    assert_eq!(says(&r.send(nu())), [format!("I didn't understand. Please say it again. {help}")]);
    r.finish_speaking();
    assert_eq!(says(&r.send(nu())), ["I didn't understand. Please say it again."]);
    r.finish_speaking();
    // A request acted on ends the run of misses.
    assert_eq!(says(&r.send(intent(Intent::Help))), [help]);
    r.finish_speaking();
    assert_eq!(says(&r.send(nu())), ["I didn't understand. Please say it again."]);
    r.finish_speaking();
    // Off with help_after_misses 0.
    let mut r = Rig::with(InteractionConfig { help_after_misses: 0, perception_stale_ms: 3_600_000, ..InteractionConfig::default() });
    for _ in 0..3 {
        assert_eq!(says(&r.send(nu())), ["I didn't understand. Please say it again."]);
        r.finish_speaking();
    }
}

#[test]
fn no_or_no_the_x_answers_a_confirmation() {
    let mut r = Rig::fig1();
    r.send(unsure(Intent::Bring { label: "cup".into() }));
    r.finish_asking();
    let out = r.send(intent(Intent::No));
    assert_eq!(says(&out), ["Sorry, I misheard. Please say it again."]);
    assert!(arms(&out).is_empty());
    assert_eq!(r.d.counters().heard_denied, 1);

    // "no, the mouse": the object meant is fetched at once.
    let mut r = Rig::fig1();
    r.send(unsure(Intent::Bring { label: "cup".into() }));
    r.finish_asking();
    let out = r.send(intent(Intent::Instead { label: "mouse".into() }));
    assert_eq!(says(&out), ["I will bring you the mouse."]);
    assert_eq!(only_arm(&out).command, ArmCommand::Pick { target: p(MOUSE) });
    assert_eq!(r.d.counters().heard_corrected, 1);

    // No answer: said, nothing done.
    let mut r = Rig::fig1();
    r.send(unsure(Intent::Bring { label: "cup".into() }));
    r.finish_asking();
    let out = r.wait(r.cfg.timeouts.confirm_ms + 2 * r.cfg.tick_ms);
    assert_eq!(says(&out), ["I did not hear an answer, so I did nothing. Please ask me again."]);
    assert!(arms(&out).is_empty());

    // "stop" during the question stops; a new sure request replaces the question.
    let mut r = Rig::fig1();
    r.send(unsure(Intent::Bring { label: "cup".into() }));
    assert_eq!(says(&r.send(intent(Intent::Stop))), ["OK, I stopped."]);
    let mut r = Rig::fig1();
    r.send(unsure(Intent::Bring { label: "cup".into() }));
    assert_eq!(says(&r.send(bring("mouse"))), ["I will bring you the mouse."]);
    // An unsure correction ("the mouse" or "no, the mouse" heard unsure) is not acted on but
    // asked about in its turn (it was not understood, and given up over noise); yes fetches it.
    for correction in [Intent::Name { label: "mouse".into() }, Intent::Instead { label: "mouse".into() }] {
        let mut r = Rig::fig1();
        r.send(unsure(Intent::Bring { label: "cup".into() }));
        r.finish_asking();
        let out = r.send(unsure(correction));
        assert_eq!(says(&out), ["Did you say the mouse?"]);
        assert!(arms(&out).is_empty(), "nothing moves on an unsure correction");
        r.finish_asking();
        let out = r.send(sure(Intent::Yes));
        assert_eq!(says(&out), ["I will bring you the mouse."]);
        assert_eq!(only_arm(&out).command, ArmCommand::Pick { target: p(MOUSE) });
    }
    // A correction naming the object asked about ("no, the cup" to "Did you say the cup?", heard
    // so however sure) is not understood: the question stays open, nothing moves.
    for correction in [sure(Intent::Instead { label: "cup".into() }), unsure(Intent::Name { label: "cup".into() })] {
        let mut r = Rig::fig1();
        r.send(unsure(Intent::Bring { label: "cup".into() }));
        r.finish_asking();
        let out = r.send(correction);
        assert_eq!(says(&out), ["I didn't understand. Please say it again."]);
        assert!(arms(&out).is_empty());
        assert_eq!(r.name(), "ConfirmingHeard");
        let out = r.send(sure(Intent::Name { label: "mouse".into() }));
        assert_eq!(says(&out), ["I will bring you the mouse."], "a sure one corrects");
    }
    // Where the question has no object ("Did you ask what I see?") an unsure one is not understood.
    let mut r = Rig::fig1();
    r.send(unsure(Intent::WhatDoYouSee));
    r.finish_asking();
    assert_eq!(says(&r.send(unsure(Intent::Instead { label: "cup".into() }))), ["I didn't understand. Please say it again."]);
    // "no, the X" outside a question is a "no".
    let mut r = Rig::fig1();
    assert_eq!(says(&r.send(intent(Intent::Instead { label: "mouse".into() }))), ["Sorry. Point at the object and tell me what it is."]);
}

#[test]
fn unsure_words_that_cannot_be_confirmed_are_not_understood_but_stop_always_stops() {
    let mut r = Rig::fig1();
    r.send(unsure(Intent::Bring { label: "mouse".into() }));
    r.finish_asking();
    // An unsure "yes" to the question is not taken: asked again by the not-understood line.
    let out = r.send(unsure(Intent::Yes));
    assert_eq!(says(&out), ["I didn't understand. Please say it again."]);
    assert_eq!(r.name(), "ConfirmingHeard");
    assert_eq!(r.d.counters().unsure_dropped, 1);
    // A yes or no answering a question needs less (`answer_min_confidence`): a "no" heard at
    // 0.8 is taken there, and not understood when nothing was asked.
    let fair = |i: Intent| Event::Heard { utterance: None, intent: i, source: UtteranceSource::Speech { confidence: 0.8, margin: Some(4.5), snr_db: None } };
    assert_eq!(says(&r.send(fair(Intent::No))), ["Sorry, I misheard. Please say it again."]);
    r.finish_speaking();
    // (The second miss in a row: with what the person can say.)
    assert_eq!(says(&r.send(fair(Intent::No))), [format!("I didn't understand. Please say it again. {}", r.cfg.sentences.help)]);
    r.finish_speaking();
    r.send(unsure(Intent::Bring { label: "mouse".into() }));
    r.finish_asking();
    assert_eq!(says(&r.send(sure(Intent::Yes))), ["I will bring you the mouse."]);
    // A yes needs less again (`yes_min_confidence` 0.4, against the other answers' 0.6): a
    // bare yes at 0.5 is taken, a no at 0.5 is not.
    let weak = |i: Intent| Event::Heard { utterance: None, intent: i, source: UtteranceSource::Speech { confidence: 0.5, margin: Some(2.0), snr_db: None } };
    let mut r = Rig::fig1();
    r.send(unsure(Intent::Bring { label: "mouse".into() }));
    r.finish_asking();
    assert_eq!(says(&r.send(weak(Intent::No))), ["I didn't understand. Please say it again."]);
    assert_eq!(says(&r.send(weak(Intent::Yes))), ["I will bring you the mouse."]);

    // An unsure "stop" stops the arm; to the idle robot, with nothing to stop, it is asked
    // about, and yes says it stopped.
    let mut r = Rig::fig1();
    let out = r.send(unsure(Intent::Stop));
    assert_eq!(says(&out), ["Did you say stop?"]);
    assert_eq!(only_arm(&out).command, ArmCommand::Stop);
    assert_eq!(r.d.counters().stops, 0);
    r.finish_asking();
    assert_eq!(says(&r.send(intent(Intent::Yes))), ["OK, I stopped."]);
    assert_eq!(r.d.counters().stops, 1);
    for which in ["point-at motion", "pick"] {
        let mut r = into(which);
        let out = r.send(unsure(Intent::Stop));
        assert_eq!(says(&out), ["OK, I stopped."], "{which}");
        assert_eq!(only_arm(&out).command, ArmCommand::Stop, "{which}");
    }
    // Typed words are never confirmed; unsure ones while busy are refused as sure ones are.
    let mut r = Rig::fig1();
    let typed = Event::Heard { utterance: None, intent: Intent::Bring { label: "cell phone".into() }, source: UtteranceSource::Typed };
    assert_eq!(says(&r.send(typed)), ["I will bring you the cell phone."]);
    let out = r.send(unsure(Intent::Bring { label: "mouse".into() }));
    assert!(says(&out)[0].starts_with("I am busy"), "{out:?}");
}

#[test]
fn words_not_understood_over_loud_noise_are_answered_with_why_and_what_to_do() {
    let heard = |intent: Intent, confidence: f32, snr_db: Option<f32>| Event::Heard { utterance: None, intent, source: UtteranceSource::Speech { confidence, margin: None, snr_db } };
    let noisy = "I didn't understand: it is too noisy here. Please come closer or speak up, and say it again.";
    let mut r = Rig::fig1();
    assert_eq!(says(&r.send(heard(Intent::NotUnderstood { text: String::new() }, 0.0, Some(4.0)))), [noisy]);
    r.finish_speaking();
    // The same words over a quiet room, or typed, get the plain line (the second miss in a row
    // with what the person can say).
    let help = r.cfg.sentences.help.clone();
    assert_eq!(says(&r.send(heard(Intent::NotUnderstood { text: String::new() }, 0.0, Some(25.0)))), [format!("I didn't understand. Please say it again. {help}")]);
    r.finish_speaking();
    assert_eq!(says(&r.send(intent(Intent::NotUnderstood { text: String::new() }))), ["I didn't understand. Please say it again."]);
    r.finish_speaking();
    r.send(intent(Intent::Help)); // a request acted on: the misses start again
    r.finish_speaking();
    // An unsure answer in the noise, while a question waits: the question stays open.
    r.send(unsure(Intent::Bring { label: "mouse".into() }));
    r.finish_asking();
    assert_eq!(says(&r.send(heard(Intent::Yes, 0.3, Some(6.0)))), [noisy]);
    assert_eq!(r.name(), "ConfirmingHeard");
    assert_eq!((r.d.counters().not_understood, r.d.counters().noisy_not_understood), (4, 2));
    // A bare "no" answering over loud noise needs more (`noisy_no_min_confidence`: a "yes" is
    // heard as "no" there): at 0.7 it is not understood, at 0.85 it is taken.
    assert_eq!(says(&r.send(heard(Intent::No, 0.7, Some(9.0)))), [noisy]);
    assert_eq!(r.name(), "ConfirmingHeard");
    assert_eq!(says(&r.send(heard(Intent::No, 0.7, Some(25.0)))), ["Sorry, I misheard. Please say it again."], "in a quiet room 0.6 is enough");
    r.finish_speaking();
    r.send(unsure(Intent::Bring { label: "mouse".into() }));
    r.finish_asking();
    // (Two denials in a row: with what the person can say.)
    assert_eq!(says(&r.send(heard(Intent::No, 0.85, Some(9.0)))), [format!("Sorry, I misheard. Please say it again. {help}")]);
    r.finish_speaking();
    r.send(unsure(Intent::Bring { label: "mouse".into() }));
    r.finish_asking();
    // A sure answer is acted on however loud the room.
    assert_eq!(says(&r.send(Event::Heard { utterance: None, intent: Intent::Yes, source: UtteranceSource::Speech { confidence: 0.99, margin: Some(8.0), snr_db: Some(3.0) } })), ["I will bring you the mouse."]);
    // Off when configured so.
    // A lesson over loud noise is asked about however sure (fetches were heard as sure lessons).
    let lesson = |snr_db: f32| Event::Heard { utterance: None, intent: Intent::ThisIs { label: "multimeter".into() }, source: UtteranceSource::Speech { confidence: 1.0, margin: Some(11.0), snr_db: Some(snr_db) } };
    let mut r = Rig::fig1();
    assert_eq!(says(&r.send(lesson(9.0))), ["Did you say this is a multimeter?"]);
    let mut r = Rig::fig1();
    assert_eq!(points(&r.send(lesson(25.0))).len(), 1, "in a quiet room it asks the gesture tracker at once");
    // So is a fetch, and an undo; neither when configured so.
    let loud = |snr_db: f32| UtteranceSource::Speech { confidence: 1.0, margin: Some(11.0), snr_db: Some(snr_db) };
    let fetch = |snr_db: f32| Event::Heard { utterance: None, intent: Intent::Bring { label: "mouse".into() }, source: loud(snr_db) };
    let mut r = Rig::fig1();
    assert_eq!(says(&r.send(fetch(9.0))), ["Did you say the mouse?"]);
    r.finish_asking();
    assert_eq!(says(&r.send(Event::Heard { utterance: None, intent: Intent::Yes, source: UtteranceSource::Speech { confidence: 0.9, margin: Some(5.0), snr_db: Some(9.0) } })), ["I will bring you the mouse."]);
    let mut r = Rig::fig1();
    assert_eq!(says(&r.send(fetch(25.0))), ["I will bring you the mouse."]);
    let on = ConfirmPolicy::default();
    let off = ConfirmPolicy { confirm_noisy_requests: false, ..on };
    let mouse = Intent::Bring { label: "mouse".into() };
    assert_eq!(on.judge(&loud(9.0), &Intent::Undo, false), Heard::Confirm);
    assert_eq!(on.judge(&loud(25.0), &Intent::Undo, false), Heard::Sure);
    assert_eq!((off.judge(&loud(9.0), &mouse, false), off.judge(&loud(9.0), &Intent::Undo, false)), (Heard::Sure, Heard::Sure));
    assert_eq!(on.judge(&loud(9.0), &Intent::WhatDoYouSee, false), Heard::Sure, "what it sees moves nothing");
    let cfg = InteractionConfig { confirm: ConfirmPolicy { noisy_below_db: None, ..ConfirmPolicy::default() }, ..InteractionConfig::default() };
    assert!(!cfg.confirm.too_noisy(&UtteranceSource::Speech { confidence: 0.0, margin: None, snr_db: Some(-5.0) }));
    assert!(ConfirmPolicy::default().too_noisy(&UtteranceSource::Speech { confidence: 0.0, margin: None, snr_db: Some(-5.0) }));
    assert!(!ConfirmPolicy::default().too_noisy(&UtteranceSource::Speech { confidence: 0.0, margin: None, snr_db: None }));
}

/// The utterances an action list says were heard right.
fn heard_right(a: &[Action]) -> Vec<u64> {
    a.iter().filter_map(|a| if let Action::HeardRight(id) = a { Some(*id) } else { None }).collect()
}

#[test]
fn utterances_acted_on_as_heard_are_told_to_the_speech_actor() {
    let speech = |intent: Intent, confidence: f32, utterance: u64| Event::Heard { utterance: Some(utterance), intent, source: UtteranceSource::Speech { confidence, margin: Some(6.0), snr_db: Some(30.0) } };
    let mouse = Intent::Bring { label: "mouse".into() };
    // Sure: at once.
    let mut r = Rig::fig1();
    assert_eq!(heard_right(&r.send(speech(mouse.clone(), 0.99, 7))), [7]);
    assert_eq!(r.d.counters().heard_right, 1);
    // Unsure: asked, and right with the yes (both utterances).
    let mut r = Rig::fig1();
    assert!(heard_right(&r.send(speech(mouse.clone(), 0.6, 8))).is_empty());
    r.finish_asking();
    assert_eq!(heard_right(&r.send(speech(Intent::Yes, 0.9, 9))), [9, 8]);
    // Denied, or corrected: the words asked about were not right.
    let mut r = Rig::fig1();
    r.send(speech(mouse.clone(), 0.6, 10));
    r.finish_asking();
    assert_eq!(heard_right(&r.send(speech(Intent::No, 0.9, 11))), [11], "the no itself was heard right");
    let mut r = Rig::fig1();
    r.send(speech(mouse.clone(), 0.6, 12));
    r.finish_asking();
    assert_eq!(heard_right(&r.send(speech(Intent::Instead { label: "cup".into() }, 0.99, 13))), [13]);
    // Not understood, an answer with no question, typed words and words without an id: none.
    let mut r = Rig::fig1();
    assert!(heard_right(&r.send(speech(Intent::NotUnderstood { text: String::new() }, 0.99, 14))).is_empty());
    r.finish_speaking();
    assert!(heard_right(&r.send(speech(Intent::Yes, 0.99, 15))).is_empty(), "a yes to nothing is more likely a command misheard");
    assert!(heard_right(&r.send(Event::Heard { utterance: Some(16), intent: mouse.clone(), source: UtteranceSource::Typed })).is_empty());
    let mut r = Rig::fig1();
    assert!(heard_right(&r.send(Event::Heard { utterance: None, intent: mouse, source: UtteranceSource::Speech { confidence: 0.99, margin: Some(6.0), snr_db: None } })).is_empty());
    assert_eq!(r.d.counters().heard_right, 0);
}

/// The utterances an action list says were taken back.
fn heard_wrong(a: &[Action]) -> Vec<u64> {
    a.iter().filter_map(|a| if let Action::HeardWrong(id) = a { Some(*id) } else { None }).collect()
}

/// A fig1 rig whose typed intents come as sure speech, utterances 100, 101, ...
fn spoken_rig() -> Rig {
    let mut r = Rig::fig1();
    r.spoken_from = Some(100);
    r
}

#[test]
fn what_the_person_takes_back_is_told_to_the_speech_actor() {
    // A lesson asked for by a sure "this is a multimeter" (100), taken back by "that's wrong",
    // "no" or "undo" (101): the lesson's utterance was likely misheard.
    for words in [Intent::Wrong, Intent::Undo] {
        let mut r = just_learned_the_multimeter_from(spoken_rig());
        assert_eq!(heard_right(&r.log), [100], "{words:?}: the lesson's words acted on as heard");
        let out = r.send(intent(words.clone()));
        assert_eq!(classes(&out).len(), 1, "{words:?}");
        assert_eq!(heard_wrong(&out), [100], "{words:?}");
        assert_eq!(r.d.counters().heard_wrong, 1);
    }
    // A typed lesson has no utterance to take back.
    let mut r = just_learned_the_multimeter();
    let out = r.send(intent(Intent::Undo));
    assert_eq!((classes(&out).len(), heard_wrong(&out).len()), (1, 0));
    // Past the undo window there is no lesson to take back, and nothing is told.
    let mut r = just_learned_the_multimeter_from(spoken_rig());
    r.wait(r.cfg.timeouts.undo_window_ms + r.cfg.tick_ms);
    assert!(heard_wrong(&r.send(intent(Intent::Undo))).is_empty(), "too late to take back");
    // A fetch heard sure (100), stopped while under way, or "no" said to it: taken back.
    for words in [Intent::Stop, Intent::No] {
        let mut r = spoken_rig();
        let q = only_arm(&r.send(bring("cell phone")));
        r.send(accepted(q.request_id, 3));
        let out = r.send(intent(words.clone()));
        assert_eq!(heard_wrong(&out), [100], "{words:?} to the fetch of utterance 100");
        // Once: a second stop has nothing more to take back.
        assert!(heard_wrong(&r.send(intent(Intent::Stop))).is_empty(), "{words:?}");
    }
    // An unsure fetch confirmed by a yes: the fetch's utterance (100), not the yes (101).
    let mut r = Rig::fig1();
    let unsure = Event::Heard { utterance: Some(100), intent: Intent::Bring { label: "cell phone".into() }, source: UtteranceSource::Speech { confidence: 0.6, margin: Some(6.0), snr_db: Some(30.0) } };
    r.send(unsure);
    r.finish_asking();
    r.spoken_from = Some(101);
    let q = only_arm(&r.send(intent(Intent::Yes)));
    r.send(accepted(q.request_id, 3));
    assert_eq!(heard_wrong(&r.send(intent(Intent::Stop))), [100]);
    // "stop" to the idle robot takes nothing back.
    let mut r = spoken_rig();
    assert!(heard_wrong(&r.send(intent(Intent::Stop))).is_empty());
    // "Did you say the cell phone?" "no" (101), then the person says the fetch again (102): the
    // no was misheard. Another command after the no tells nothing.
    for (again, wrong) in [(Intent::Bring { label: "cell phone".into() }, vec![101]), (Intent::WhatDoYouSee, vec![])] {
        let mut r = Rig::fig1();
        let unsure = Event::Heard { utterance: Some(100), intent: Intent::Bring { label: "cell phone".into() }, source: UtteranceSource::Speech { confidence: 0.6, margin: Some(6.0), snr_db: Some(30.0) } };
        r.send(unsure);
        r.finish_asking();
        r.spoken_from = Some(101);
        assert_eq!(says(&r.send(intent(Intent::No))), ["Sorry, I misheard. Please say it again."]);
        r.finish_speaking();
        assert_eq!(heard_wrong(&r.send(intent(again.clone()))), wrong, "{again:?}");
    }
}

// ---- asking "What is this?" ------------------------------------------------------------------

/// Knows cell phone, mouse and cup, with asking on.
fn asking_rig() -> Rig {
    let mut cfg = InteractionConfig { perception_stale_ms: 3_600_000, ..InteractionConfig::default() };
    cfg.ask.enabled = true;
    let mut r = Rig::with(cfg);
    r.send(model(1, &["cell phone", "mouse", "cup"]));
    r.log.clear();
    r
}

fn weak(label: &str, score: f32, at: [f64; 3]) -> Detection {
    Detection { score, ..det(label, 200.0, Some(at)) }
}

/// The Kinect sees `ds` every 200 ms for `ms`, the clock ticking between frames.
fn frames(r: &mut Rig, ms: u64, ds: &[Detection]) -> Vec<Action> {
    let mut out = Vec::new();
    let end = r.now + ms;
    while r.now < end {
        out.extend(r.send(seen(ds.to_vec())));
        out.extend(r.wait(200));
    }
    out
}

/// Finishes saying "What is this?".
fn finish_question(r: &mut Rig) {
    let State::Asking { asking: Some(id), .. } = r.d.state() else { panic!("not asking: {:?}", r.d.state()) };
    let id = *id;
    r.send(said(id));
}

#[test]
fn the_idle_robot_asks_about_an_object_it_cannot_name_and_learns_its_name() {
    let table = [det("mouse", 300.0, Some(MOUSE)), weak(UNKNOWN_OBJECT, 0.3, METER)];
    // Off by default.
    let mut off = Rig::fig1();
    assert!(says(&frames(&mut off, 10_000, &table)).is_empty());

    let mut r = asking_rig();
    // Not before it has been there `stable_ms` with the robot and the person quiet.
    assert!(says(&frames(&mut r, 2_800, &table)).is_empty());
    let out = frames(&mut r, 2_000, &table);
    assert_eq!(says(&out), ["What is this?"]);
    assert_eq!(arms(&out).iter().map(|a| a.command.clone()).collect::<Vec<_>>(), [ArmCommand::PointAt { target: p(METER), standoff: 0.25 }]);
    assert_eq!(r.name(), "Asking");
    assert!(r.d.state().detail().contains("unknown object at (0.70, 0.30, 0.04)"), "{}", r.d.state().detail());
    finish_question(&mut r);
    // Not understood: the question stays open.
    assert_eq!(says(&r.send(intent(Intent::NotUnderstood { text: "mmh".into() }))), ["I didn't understand. Please say it again."]);
    assert_eq!(r.name(), "Asking");
    // Had it run out now, the robot would say it heard but did not understand.
    let mut late = r.d.clone();
    let out = late.handle(r.now + r.cfg.timeouts.confirm_ms + r.cfg.timeouts.speak_ms + 1_000, Event::Tick);
    assert_eq!(says(&out), ["I could not understand the name. I will not ask about it again."]);
    let out = r.send(intent(Intent::Name { label: "multimeter".into() }));
    assert_eq!(says(&out), ["So this is a multimeter."]);
    let ArmCommand::CollectHelix { center, .. } = only_arm(&collection_started(&mut r, &out)).command else { panic!("no helix: {out:?}") };
    assert_eq!(center, p(METER));
    assert_eq!(r.name(), "StartingCollection");
    let c = r.d.counters();
    assert_eq!((c.questions_asked, c.answers_named, c.answers_unknown), (1, 1, 0));
}

#[test]
fn what_is_this_is_asked_once_per_object_and_never_over_a_command() {
    let mut r = asking_rig();
    let table = [det("mouse", 300.0, Some(MOUSE)), weak(UNKNOWN_OBJECT, 0.3, METER), weak("cell phone", 0.35, PHONE)];
    let out = frames(&mut r, 5_000, &table);
    assert_eq!(says(&out), ["What is this?"]);
    finish_question(&mut r);
    // "I don't know": home, and never asked again about it.
    let out = r.send(intent(Intent::DontKnow));
    assert_eq!(says(&out), ["All right, I will not ask about it again."]);
    assert_eq!(only_arm(&out).command, ArmCommand::Home);
    r.finish_speaking();
    // The weak cell phone is next; no answer at all leaves it too.
    let out = frames(&mut r, 5_000, &table);
    assert_eq!(says(&out), ["What is this?"]);
    let asked_at = arms(&out).iter().find_map(|a| if let ArmCommand::PointAt { target, .. } = a.command { Some(target) } else { None });
    assert_eq!(asked_at, Some(p(PHONE)));
    finish_question(&mut r);
    let out = r.wait(r.cfg.timeouts.confirm_ms + 200);
    assert_eq!(says(&out), ["I did not hear an answer. I will not ask about it again."]);
    r.finish_speaking();
    assert!(says(&frames(&mut r, 20_000, &table)).is_empty(), "asked twice about one object");
    assert_eq!(r.d.counters().answers_unknown, 2);

    // A command while asking wins: the question is dropped, the request served.
    let mut r = asking_rig();
    frames(&mut r, 5_000, &table);
    assert_eq!(r.name(), "Asking");
    let out = r.send(bring("mouse"));
    assert_eq!(says(&out), ["I will bring you the mouse."]);
    assert_eq!(r.name(), "Fetching");
    // Busy: nothing is asked, however long the weak cell phone stays.
    assert!(says(&frames(&mut r, 3_000, &table)).iter().all(|l| l != "What is this?"));
    // "undo" while asking drops the question as well.
    let mut r = asking_rig();
    frames(&mut r, 5_000, &table);
    let out = r.send(intent(Intent::Undo));
    assert!(says(&out)[0].starts_with("I have not just learned anything"), "{out:?}");
    assert!(arms(&out).iter().any(|a| a.command == ArmCommand::Home), "{out:?}");
    assert_eq!(r.d.counters().intents, 1);
    // A bare name or "I don't know" outside a question is not understood.
    let mut r = asking_rig();
    assert_eq!(says(&r.send(intent(Intent::Name { label: "cup".into() }))), ["I didn't understand. Please say it again."]);
}

#[test]
fn a_yes_asks_for_the_name_and_a_known_name_corrects_the_weak_label() {
    let mut r = asking_rig();
    let table = [weak("cell phone", 0.3, PHONE)];
    frames(&mut r, 5_000, &table);
    finish_question(&mut r);
    assert_eq!(says(&r.send(intent(Intent::Yes))), ["What is it called? Say I don't know to skip it."]);
    finish_question(&mut r);
    // A no is no answer to "what" either: asked again, still pointing.
    let out = r.send(intent(Intent::No));
    assert_eq!(says(&out), ["What is it called? Say I don't know to skip it."]);
    assert!(arms(&out).is_empty(), "{out:?}");
    assert_eq!((r.name(), r.d.counters().answers_unknown), ("Asking", 0));
    finish_question(&mut r);
    // An unsure name is asked about, still pointing; a no asks for the name again.
    let unsure = |label: &str| Event::Heard { utterance: None, intent: Intent::Name { label: label.into() }, source: UtteranceSource::Speech { confidence: 0.6, margin: Some(1.0), snr_db: None } };
    let out = r.send(unsure("mouse"));
    assert_eq!(says(&out), ["Did you say this is a mouse?"]);
    assert!(arms(&out).is_empty(), "the arm keeps pointing: {out:?}");
    r.finish_asking();
    assert_eq!(says(&r.send(intent(Intent::No))), ["Sorry, I misheard. Please say it again."]);
    assert_eq!(r.name(), "Asking");
    finish_question(&mut r);
    let out = r.send(this_is("mouse"));
    assert_eq!(says(&out), ["Sorry, I thought it was a cell phone."]);
    assert_eq!(r.name(), "StartingCollection");

    // A yes to "Did you say this is a X?" teaches the object asked about.
    let mut r = asking_rig();
    frames(&mut r, 5_000, &table);
    finish_question(&mut r);
    r.send(unsure("multimeter"));
    r.finish_asking();
    let out = r.send(intent(Intent::Yes));
    assert_eq!(says(&out), ["So this is a multimeter."]);
    let ArmCommand::CollectHelix { center, .. } = only_arm(&collection_started(&mut r, &out)).command else { panic!("no helix: {out:?}") };
    assert_eq!(center, p(PHONE));

    // Other unsure words while asking are most likely the answer misheard: not understood, the
    // question open ("a tape measure" was heard as "undo" at 0.54); a sure command still wins.
    let mut r = asking_rig();
    frames(&mut r, 5_000, &table);
    finish_question(&mut r);
    for i in [Intent::Undo, Intent::Bring { label: "mouse".into() }] {
        let out = r.send(Event::Heard { utterance: None, intent: i, source: UtteranceSource::Speech { confidence: 0.54, margin: Some(0.8), snr_db: None } });
        assert_eq!(says(&out), ["I didn't understand. Please say it again."]);
        assert_eq!(r.name(), "Asking");
    }
    let out = r.send(Event::Heard { utterance: None, intent: Intent::Bring { label: "cell phone".into() }, source: UtteranceSource::Speech { confidence: 0.99, margin: Some(9.0), snr_db: None } });
    assert_eq!(says(&out), ["I will bring you the cell phone."]);
}
