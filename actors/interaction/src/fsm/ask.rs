//! Asking: the idle robot points at an object it cannot name and asks "What is this?"; the
//! answer teaches it, corrects it, or marks the object as not to be asked about again.

use crate::config::AskPolicy;

use super::*;

/// Detections unseen this long (ms) are gone.
const GONE_MS: u64 = 1_000;

/// An object the robot cannot name, seen at one place since `since`.
#[derive(Debug, Clone, PartialEq)]
struct Unnamed {
    object: Object,
    at: Point3<f64>,
    since: u64,
    seen: u64,
}

/// The objects the robot could ask about and the places it has asked about: one question per
/// place, however the answer went.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Curiosity {
    candidates: Vec<Unnamed>,
    asked: Vec<Point3<f64>>,
    questions: u32,
}

impl Curiosity {
    /// Whether `d` names nothing the robot is sure of.
    fn unnamed(d: &Detection, policy: &AskPolicy) -> bool {
        d.label == hri_protocol::UNKNOWN_OBJECT || d.score < policy.max_score
    }

    /// Updates the candidates with one frame's detections (already limited to the table): an
    /// object seen named with confidence at a candidate's place is no longer one.
    pub fn observe(&mut self, now: u64, detections: &[Detection], policy: &AskPolicy) {
        let near = |a: &Point3<f64>, b: &Point3<f64>| (a - b).norm() <= policy.same_object_m;
        for d in detections {
            let Some(c) = d.centroid else { continue };
            if !Self::unnamed(d, policy) {
                self.candidates.retain(|u| !near(&u.at, &c));
                continue;
            }
            match self.candidates.iter_mut().find(|u| near(&u.at, &c)) {
                Some(u) => {
                    u.object = Object::from(d);
                    u.seen = now;
                }
                None => self.candidates.push(Unnamed { object: Object::from(d), at: c, since: now, seen: now }),
            }
        }
        self.candidates.retain(|u| now.saturating_sub(u.seen) <= GONE_MS);
    }

    /// The object to ask about now: unnamed at one place for `stable_ms`, at a place not asked
    /// about; the longest-seen first.
    pub fn pick(&self, now: u64, policy: &AskPolicy) -> Option<Object> {
        if policy.max_questions > 0 && self.questions >= policy.max_questions {
            return None;
        }
        self.candidates
            .iter()
            .filter(|u| now.saturating_sub(u.since) >= policy.stable_ms)
            .filter(|u| !self.asked.iter().any(|a| (a - u.at).norm() <= policy.same_object_m))
            .min_by_key(|u| u.since)
            .map(|u| u.object.clone())
    }

    /// The robot asks about the object at `at`: never again there.
    pub fn asked(&mut self, at: Point3<f64>) {
        self.questions += 1;
        self.asked.push(at);
        self.candidates.retain(|u| (u.at - at).norm() > 0.0);
    }

    pub fn questions(&self) -> u32 {
        self.questions
    }
}

impl Dialogue {
    /// On the clock, while idle and quiet: asks about an object the robot cannot name.
    pub(super) fn maybe_ask(&mut self) {
        let policy = self.cfg.ask;
        let quiet = |t: u64| self.now.saturating_sub(t) >= policy.quiet_ms;
        if !policy.enabled || !matches!(self.state, State::Idle) || !self.perception_ok || !quiet(self.last_said) || !quiet(self.last_heard) {
            return;
        }
        let Some(object) = self.curiosity.pick(self.now, &policy) else { return };
        let Some(target) = object.centroid else { return };
        self.curiosity.asked(target);
        self.counters.questions_asked += 1;
        self.arm(ArmCommand::PointAt { target, standoff: self.cfg.point_standoff });
        let t = self.sentences().ask_what.clone();
        self.ask_object(object, &t);
    }

    /// Says `question` about `object` (pointed at already) and waits for the answer.
    pub(super) fn ask_object(&mut self, object: Object, question: &str) {
        let asking = self.say(question, &[("label", &object.label)]);
        let deadline = self.question_deadline();
        self.go(State::Asking { object, asking: Some(asking), misheard: false, deadline });
    }

    /// No name for the object asked about: the arm goes home and `sentence` says so.
    pub(super) fn leave_unnamed(&mut self, sentence: &str) {
        self.counters.answers_unknown += 1;
        self.home();
        self.speak(sentence, &[]);
    }

    /// The person's answer to "What is this?": a name teaches (or corrects, or confirms) the
    /// object pointed at; "I don't know" or "that's wrong" leaves it; "yes" or "no", no answer
    /// to a "what" question, asks for the name (a name at 5 dB was heard as a sure "no": "a
    /// bowl", `hri bench speech`, and the object would never have been asked about again).
    pub(super) fn ask_answer(&mut self, answer: Intent) {
        let State::Asking { object, .. } = &self.state else { return };
        let object = object.clone();
        let s = self.sentences().clone();
        match answer {
            Intent::Name { label } | Intent::ThisIs { label } => self.teach_answer(label, object),
            Intent::Yes | Intent::No => self.ask_object(object, &s.ask_name_please),
            _ => self.leave_unnamed(&s.ask_skip),
        }
    }
}

impl Dialogue {
    /// The object asked about is named `label`: taught (or corrected, or confirmed) as a lesson.
    pub(super) fn teach_answer(&mut self, label: String, object: Object) {
        self.request_utterance = self.acted_on.take();
        self.request += 1;
        self.counters.requests += 1;
        self.counters.answers_named += 1;
        self.last_lesson = None;
        self.state = State::Idle;
        self.teach(label, object);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hri_protocol::BBox;

    fn det(label: &str, score: f32, x: f64) -> Detection {
        Detection {
            label_id: 1,
            label: label.into(),
            score,
            objectness: 0.9,
            bbox: BBox::from_xywh(10.0, 10.0, 20.0, 20.0),
            centroid: Some(Point3::new(x, 0.1, 0.05)),
        }
    }

    #[test]
    fn an_unnamed_object_is_asked_about_once_it_stays_and_only_once() {
        let p = AskPolicy { enabled: true, ..AskPolicy::default() };
        let mut c = Curiosity::default();
        let frame = [det(hri_protocol::UNKNOWN_OBJECT, 0.3, 0.6), det("cup", 0.9, 0.4), det("book", 0.2, 0.8)];
        for t in (0..=2_900).step_by(100) {
            c.observe(t, &frame, &p);
            assert_eq!(c.pick(t, &p), None, "asked before {} ms", p.stable_ms);
        }
        c.observe(3_000, &frame, &p);
        let first = c.pick(3_000, &p).expect("stable for 3 s");
        assert_eq!(first.label, hri_protocol::UNKNOWN_OBJECT);
        c.asked(first.centroid.expect("centroid"));
        // Slightly moved by noise: the same place, never asked again; the weak book is next.
        let moved = [det(hri_protocol::UNKNOWN_OBJECT, 0.3, 0.61), det("book", 0.2, 0.8)];
        c.observe(3_100, &moved, &p);
        assert_eq!(c.pick(3_100, &p).map(|o| o.label), Some("book".into()));
        c.asked(Point3::new(0.8, 0.1, 0.05));
        c.observe(9_000, &moved, &p);
        assert_eq!(c.pick(9_000, &p), None);
        assert_eq!(c.questions(), 2);
    }

    #[test]
    fn an_object_named_with_confidence_or_gone_is_no_candidate() {
        let p = AskPolicy { enabled: true, ..AskPolicy::default() };
        let mut c = Curiosity::default();
        c.observe(0, &[det("cell phone", 0.4, 0.6)], &p);
        // Named with confidence at 2 s: the clock starts again when it is weak again.
        c.observe(2_000, &[det("cell phone", 0.8, 0.6)], &p);
        c.observe(2_100, &[det("cell phone", 0.4, 0.6)], &p);
        assert_eq!(c.pick(4_000, &p), None);
        assert!(c.pick(5_100, &p).is_some());
        // Unseen for more than a second: gone.
        c.observe(6_200, &[], &p);
        assert_eq!(c.pick(6_200, &p), None);
        let limited = AskPolicy { max_questions: 1, ..p };
        c.observe(7_000, &[det("cell phone", 0.4, 0.6)], &p);
        c.asked(Point3::new(0.0, 0.0, 0.0));
        assert_eq!(c.pick(20_000, &limited), None, "max_questions");
    }
}
