//! What the robot knows, changed by voice: "forget the X" (asked first) and "undo" or "no,
//! that's wrong" right after "I learned X", both answered by the learner's class registry.

use hri_protocol::{ClassesCommand, ClassesReply, ClassesRequest};

use super::*;

impl Dialogue {
    /// "forget the X": asks first; a class the robot does not know is said so at once.
    pub(super) fn forget(&mut self, label: String) {
        let s = self.sentences().clone();
        if !self.is_known(&label) {
            return self.speak(&s.forget_unknown, &[("label", &label), ("a_label", &with_article(&label))]);
        }
        self.counters.confirmations += 1;
        let asking = self.say(&s.forget_confirm, &[("label", &label)]);
        let deadline = self.question_deadline();
        self.go(State::ConfirmingForget { label, asking: Some(asking), deadline });
    }

    /// The yes or no to "Shall I forget the X?".
    pub(super) fn forget_answer(&mut self, yes: bool) {
        let State::ConfirmingForget { label, .. } = std::mem::replace(&mut self.state, State::Idle) else { return };
        if yes {
            self.change_classes(ClassChange::Forget { label });
        } else {
            let t = self.sentences().forget_kept.clone();
            self.speak(&t, &[("label", &label)]);
        }
    }

    /// The lesson "undo" would take back: the last one, within the undo window, with no newer
    /// model since (a lesson taught elsewhere in between would be taken back too).
    pub(super) fn undoable(&self) -> Option<&LastLesson> {
        self.last_lesson.as_ref().filter(|l| self.now <= l.at + self.cfg.timeouts.undo_window_ms && self.model_version <= l.after)
    }

    pub(super) fn undo(&mut self) {
        match self.undoable().cloned() {
            Some(l) => {
                self.heard_wrong(l.utterance);
                self.change_classes(ClassChange::Undo { label: l.label, to: l.before })
            }
            None => {
                let t = self.sentences().nothing_to_undo.clone();
                self.speak(&t, &[]);
            }
        }
    }

    fn change_classes(&mut self, change: ClassChange) {
        let request = self.id();
        let command = match &change {
            ClassChange::Forget { label } => ClassesCommand::Forget { label: label.clone() },
            ClassChange::Undo { to, .. } => ClassesCommand::Rollback { version: *to },
        };
        self.out.push(Action::Classes(ClassesRequest { request_id: request, command }));
        let deadline = self.now + self.cfg.timeouts.classes_ms;
        self.go(State::ChangingClasses { request, change, deadline });
    }

    pub(super) fn on_classes_reply(&mut self, request_id: u64, result: Result<ClassesReply, String>) {
        let State::ChangingClasses { request, change, .. } = &self.state else { return };
        if *request != request_id {
            return;
        }
        let change = change.clone();
        let s = self.sentences().clone();
        let label = change.label().to_owned();
        let reason = match result {
            Ok(ClassesReply::Changed { version, change: what }) => {
                tracing::info!(version, change = %what, "class registry changed");
                self.taught.retain(|(l, _)| *l != label);
                self.last_lesson = None;
                return match change {
                    ClassChange::Forget { .. } => {
                        self.known.remove(&label);
                        self.counters.forgotten += 1;
                        self.speak(&s.forgot, &[("label", &label)]);
                    }
                    ClassChange::Undo { .. } => {
                        self.counters.undone += 1;
                        self.speak(&s.undone, &[("label", &label)]);
                    }
                };
            }
            Ok(ClassesReply::Refused { reason }) => reason,
            Ok(other) => format!("the learner answered {}", reply_kind(&other)),
            Err(e) => e,
        };
        self.counters.classes_failed += 1;
        self.speak(&s.classes_failed, &[("label", &label), ("reason", &short(&reason)), ("next", &s.next_ask)]);
    }
}

fn reply_kind(r: &ClassesReply) -> &'static str {
    match r {
        ClassesReply::Registry { .. } => "with its registry",
        ClassesReply::Class { .. } => "with a class",
        ClassesReply::Changed { .. } => "changed",
        ClassesReply::Refused { .. } => "refused",
        ClassesReply::History { .. } => "with a history",
        ClassesReply::Exported { .. } => "with an export",
    }
}
