//! Timeouts: what the robot says and does when a wait runs out.

use super::*;

impl Dialogue {
    pub(super) fn on_timeout(&mut self) {
        let s = self.sentences().clone();
        let next = self.next_step();
        let next = next.as_str();
        match std::mem::replace(&mut self.state, State::Idle) {
            State::Idle => {}
            State::Speaking { say, .. } => {
                tracing::warn!(say, "no Spoken in time; going on");
                self.go(State::Idle);
            }
            State::WaitingForPerception { .. } => self.speak(&s.perception_gone, &[]),
            State::Showing { objects, index, step: ShowStep::Saying { say }, .. } => {
                tracing::warn!(say, "no Spoken in time; going on");
                self.show_step(objects, index + 1);
            }
            State::Showing { objects, index, .. } => {
                self.home();
                let what = format!("pointing at the {}", objects[index].label);
                self.speak(&s.timeout, &[("what", &what), ("next", next)]);
            }
            State::AwaitingPointing { .. } => {
                self.speak(&s.timeout, &[("what", "finding where you point"), ("next", next)]);
            }
            State::Confirming { .. } => {
                self.home();
                self.speak(&s.point_again, &[]);
            }
            State::StartingCollection { teach, .. } => {
                let what = format!("starting to look at the {}", teach.label);
                self.speak(&s.timeout, &[("what", &what), ("next", next)]);
            }
            State::Collecting { teach, .. } => self.collection_failed(teach, "it took too long"),
            State::Learning { teach, helix, model_version: Some(v), .. } => {
                tracing::warn!(model_version = v, "no detections with the new model in time");
                self.state = State::Learning {
                    teach,
                    request: None,
                    helix,
                    since_version: v,
                    done_version: None,
                    model_version: Some(v),
                    phase: LearnStep::NoDetections,
                    announce: None,
                    announcing: None,
                    deadline: self.now,
                };
                self.learned();
            }
            State::Learning { teach, done_version: Some(_), .. } => {
                self.speak(&s.no_model, &[("label", &teach.label), ("next", next)]);
            }
            State::Learning { teach, .. } => {
                let what = format!("learning the {}", teach.label);
                self.speak(&s.timeout, &[("what", &what), ("next", next)]);
            }
            State::Fetching { label, .. } => {
                self.home();
                let what = format!("fetching the {label}");
                self.speak(&s.timeout, &[("what", &what), ("next", next)]);
            }
            State::ConfirmingForget { label, .. } => {
                let what = format!("waiting for your answer about the {label}");
                self.speak(&s.timeout, &[("what", &what), ("next", &render(&s.forget_kept, &[("label", &label)]))]);
            }
            State::ConfirmingHeard { about: Some(_), .. } => self.leave_unnamed(&s.ask_no_answer),
            State::ConfirmingHeard { .. } => self.speak(&s.heard_timeout, &[]),
            State::Asking { misheard, .. } => self.leave_unnamed(if misheard { &s.ask_misheard } else { &s.ask_no_answer }),
            State::ChangingClasses { change, .. } => {
                self.counters.classes_failed += 1;
                let label = change.label().to_owned();
                self.speak(&s.classes_failed, &[("label", &label), ("reason", "the learner did not answer"), ("next", &s.next_ask)]);
            }
        }
    }
}
