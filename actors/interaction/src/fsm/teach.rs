//! Teaching: the person's pointing, the robot's question, the collection, the learner's
//! progress and "I learned X".

use super::*;

impl Dialogue {
    pub(super) fn on_pointing(&mut self, request_id: u64, result: Result<PointingTarget, String>) {
        let State::AwaitingPointing { request, label, .. } = &self.state else { return };
        if *request != request_id {
            return;
        }
        let label = label.clone();
        let s = self.sentences().clone();
        let target = match result {
            Ok(t) => t,
            Err(reason) => return self.speak(&s.pointing_failed, &[("reason", &short(&reason))]),
        };
        if !matches!(target.outcome, PointingOutcome::NothingThere) {
            self.nothing_there = 0;
        }
        match target.outcome {
            PointingOutcome::Target(PointedObject { detection, angle_deg }) if angle_deg > self.cfg.confirm_angle_deg => {
                // Far off the ray: perhaps the object meant is one the fixed camera does not see.
                self.counters.confirmations += 1;
                self.ask_about(label, Object::from(&detection), None, &s.ask_ambiguous);
            }
            PointingOutcome::Target(PointedObject { detection, .. }) => self.teach(label, Object::from(&detection)),
            PointingOutcome::Ambiguous { first, second } => {
                self.counters.confirmations += 1;
                let (first, second) = (Object::from(&first.detection), Object::from(&second.detection));
                self.ask_about(label, first, Some(second), &s.ask_ambiguous);
            }
            PointingOutcome::NothingThere => {
                // Twice nothing: the object may lie where the fixed camera cannot see it well.
                self.nothing_there += 1;
                let t = if self.nothing_there >= 2 { &s.nothing_there_move } else { &s.nothing_there };
                self.speak(t, &[]);
            }
            PointingOutcome::NoPerson => self.speak(&s.no_person, &[]),
        }
    }

    /// Yes: the object pointed at is the one. No: point at the other candidate and ask about
    /// it, or, when both were denied, ask the person to point again.
    pub(super) fn confirm(&mut self, yes: bool) {
        let State::Confirming { label, first, second, .. } = &self.state else { return };
        let label = label.clone();
        if yes {
            let chosen = first.clone();
            return self.teach(label, chosen);
        }
        let s = self.sentences().clone();
        let Some(other) = second.clone() else {
            self.home();
            // Twice no to what lies near the ray: the object may be where the camera cannot see it.
            self.denied += 1;
            if self.denied >= 2 {
                return self.speak(&s.nothing_there_move, &[]);
            }
            return self.speak(&s.not_that, &[("label", &label)]);
        };
        self.ask_about(label, other, None, &s.ask_ambiguous_other);
    }

    /// Points at `asked` and asks `template` about it (`{first}`: its label, `{second}`: the
    /// other candidate's, or its own when none is left), then waits for yes or no.
    pub(super) fn ask_about(&mut self, label: String, asked: Object, other: Option<Object>, template: &str) {
        if let Some(target) = asked.centroid {
            self.arm(ArmCommand::PointAt { target, standoff: self.cfg.point_standoff });
        }
        let second = other.as_ref().map_or(asked.label.as_str(), |o| o.label.as_str()).to_owned();
        let asking = self.say(template, &[("first", &asked.label), ("second", &second)]);
        let deadline = self.question_deadline();
        self.go(State::Confirming { label, first: asked, second: other, asking: Some(asking), deadline });
    }

    pub(super) fn teach(&mut self, label: String, object: Object) {
        self.denied = 0;
        let s = self.sentences().clone();
        let a = with_article(&label);
        let Some(target) = object.centroid else {
            return self.speak(&s.no_location, &[("label", &object.label)]);
        };
        if object.label == label {
            self.home();
            return self.speak(&s.already_known, &[("label", &label), ("a_label", &a)]);
        }
        // A depth blob the model has no name for is no wrong label to correct.
        let unnamed = object.label == hri_protocol::UNKNOWN_OBJECT;
        let correction_of = (self.is_known(&label) && !unnamed).then(|| object.label.clone());
        match &correction_of {
            Some(other) => {
                let a_other = with_article(other);
                self.say(&s.correction, &[("label", &label), ("a_label", &a), ("other", other), ("a_other", &a_other)])
            }
            None => self.say(&s.new_class, &[("label", &label), ("a_label", &a), ("other", &object.label)]),
        };
        self.start_collection(Teach { label, correction_of, seen_as: object.label, target, attempt: 0 });
    }

    /// Tells the detector what to collect and on which arm request; the helix is asked for when
    /// the detector says it collects, so no event of the helix can reach it before the request.
    pub(super) fn start_collection(&mut self, mut teach: Teach) {
        let (collection, request) = (self.id(), self.id());
        self.out.push(Action::Collect(CollectRequest {
            collection_id: collection,
            arm_request_id: request,
            label: teach.label.clone(),
            correction_of: teach.correction_of.clone(),
            target: teach.target,
            // The actor fills in what the person said (the machine sees intents only).
            words: String::new(),
        }));
        teach.attempt += 1;
        let deadline = self.arm_reply_deadline();
        self.go(State::StartingCollection { request, collection, helix_sent: false, teach, deadline });
    }

    /// The detector took the collection: asks for its helix around the lesson's target, as the
    /// arm request the collection names.
    fn send_helix(&mut self) {
        let deadline = self.arm_reply_deadline();
        let State::StartingCollection { request, teach, helix_sent: sent @ false, deadline: d, .. } = &mut self.state else { return };
        (*sent, *d) = (true, deadline);
        let (request, center) = (*request, teach.target);
        let h = self.cfg.helix.clone();
        self.arm_as(request, ArmCommand::CollectHelix { center, radius: h.radius, pitch: h.pitch, turns: h.turns, views: h.views });
    }

    /// A collection failed: run it again while retries are left, else say so and ask the person.
    pub(super) fn collection_failed(&mut self, teach: Teach, reason: &str) {
        let s = self.sentences().clone();
        if teach.attempt <= self.cfg.helix.retries {
            self.counters.collection_retries += 1;
            self.say(&s.collect_retry, &[("label", &teach.label), ("reason", reason)]);
            return self.start_collection(teach);
        }
        self.home();
        let label = teach.label.clone();
        self.speak(&s.collect_failed, &[("label", &label), ("reason", reason), ("next", &s.next_teach)]);
    }

    pub(super) fn on_collection(&mut self, c: CollectionStatus) {
        if let State::StartingCollection { collection, helix_sent, teach, .. } = &self.state {
            if *collection != c.collection_id || *helix_sent {
                return;
            }
            match c.phase {
                CollectPhase::Collecting => self.send_helix(),
                CollectPhase::Failed { reason } => {
                    let teach = teach.clone();
                    self.collection_failed(teach, &short(&reason));
                }
                CollectPhase::Sent { .. } => {}
            }
            return;
        }
        let State::Collecting { collection, views, of, crops, .. } = &mut self.state else { return };
        if *collection != c.collection_id {
            return;
        }
        (*views, *of, *crops) = (c.views, c.of, c.crops);
        match c.phase {
            CollectPhase::Collecting => {}
            CollectPhase::Sent { request_id } => self.enter_learning(Some(request_id)),
            CollectPhase::Failed { reason } => {
                let State::Collecting { teach, .. } = &self.state else { return };
                let teach = teach.clone();
                self.collection_failed(teach, &short(&reason));
            }
        }
    }

    pub(super) fn enter_learning(&mut self, request: Option<u64>) {
        let State::Collecting { teach, request: helix, arm_done, .. } = std::mem::replace(&mut self.state, State::Idle) else {
            return;
        };
        let deadline = self.now + self.cfg.timeouts.learn_ms;
        self.go(State::Learning {
            teach,
            request,
            helix: (!arm_done).then_some(helix),
            since_version: self.model_version,
            done_version: None,
            model_version: None,
            phase: LearnStep::CropsSent,
            announce: Some(self.now + self.cfg.timeouts.learning_line_ms),
            announcing: None,
            deadline,
        });
    }

    pub(super) fn on_learner(&mut self, l: LearnerStatus) {
        if let State::Collecting { teach, .. } = &self.state {
            if teach.label == l.label {
                self.enter_learning(Some(l.request_id));
            }
        }
        if let LearnPhase::Resumed { .. } = l.phase {
            self.resumed.insert(l.request_id, l.label.clone());
        }
        // Ours: the request being waited for (or, before its id is known, its label).
        let waited_on = match &self.state {
            State::Learning { request: Some(r), .. } => *r == l.request_id,
            State::Learning { request: None, teach, .. } => teach.label == l.label,
            _ => false,
        };
        if !waited_on {
            return self.resumed_outcome(&l);
        }
        let (model_version, now, wait_model) = (self.model_version, self.now, self.cfg.timeouts.model_update_ms);
        let State::Learning { teach, request, phase, done_version, deadline, announce, .. } = &mut self.state else {
            return;
        };
        *request = Some(l.request_id);
        let label = teach.label.clone();
        match l.phase {
            LearnPhase::Queued { position } => *phase = LearnStep::Queued { position },
            LearnPhase::Extracting => *phase = LearnStep::Extracting,
            LearnPhase::Training { progress, loss } => *phase = LearnStep::Training { progress, loss },
            LearnPhase::Done { model_version: v } => {
                *phase = LearnStep::Trained { version: v };
                *done_version = Some(v);
                // Trained: "Learning." would only delay "I learned X" behind it.
                *announce = None;
                *deadline = now + wait_model;
                if model_version >= v && self.known.contains(&label) {
                    self.model_arrived(model_version);
                }
            }
            LearnPhase::Failed { reason } => {
                self.resumed.remove(&l.request_id);
                let s = self.sentences().clone();
                self.speak(&s.learn_failed, &[("label", &label), ("reason", &short(&reason)), ("next", &s.next_teach)]);
            }
            LearnPhase::Resumed { attempt } => *phase = LearnStep::Resumed { attempt },
        }
    }

    /// The end of a lesson the learner resumed after a restart while the dialogue had moved
    /// on (it timed out, or the interaction restarted too): said, so the person knows.
    pub(super) fn resumed_outcome(&mut self, l: &LearnerStatus) {
        let s = self.sentences().clone();
        let (template, reason) = match &l.phase {
            LearnPhase::Done { .. } => (s.learned_after_restart, String::new()),
            LearnPhase::Failed { reason } => (s.resume_failed, short(reason)),
            _ => return,
        };
        let Some(label) = self.resumed.remove(&l.request_id) else { return };
        if matches!(l.phase, LearnPhase::Done { .. }) {
            self.known.insert(label.clone());
        }
        let vars = [("label", label.as_str()), ("reason", reason.as_str()), ("next", s.next_teach.as_str())];
        if matches!(self.state, State::Idle) {
            self.speak(&template, &vars);
        } else {
            self.say(&template, &vars);
        }
    }

    pub(super) fn learned(&mut self) {
        let State::Learning { teach, helix, announcing, request, since_version, done_version, model_version, .. } = &self.state else { return };
        let (label, helix_running, cut) = (teach.label.clone(), helix.is_some(), announcing.is_some());
        let after = model_version.or(*done_version).unwrap_or(self.model_version);
        self.last_lesson = (*since_version < after).then(|| LastLesson { label: label.clone(), before: *since_version, after, at: self.now, utterance: None });
        let resumed = request.is_some_and(|r| self.resumed.remove(&r).is_some());
        if let Some(l) = self.last_lesson.as_mut().filter(|_| !resumed) {
            l.utterance = self.request_utterance.take();
        }
        self.taught.retain(|(l, _)| *l != label);
        self.taught.push((label.clone(), teach.target));
        self.known.insert(label.clone());
        self.counters.learned += 1;
        if helix_running {
            self.home();
        }
        let s = self.sentences();
        let t = if resumed { s.learned_after_restart.clone() } else { s.learned.clone() };
        self.speak_over(&t, &[("label", &label)], cut);
    }
}
