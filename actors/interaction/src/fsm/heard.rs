//! Commands the recogniser was unsure of: "Did you say the cup?" before acting; "yes" acts,
//! "no" asks the person to say it again, "no, the scissors" acts on the scissors.

use hri_protocol::UtteranceSource;

use crate::config::Heard;

use super::*;

impl Dialogue {
    /// An intent with how it was heard: sure ones are acted on, unsure commands confirmed,
    /// other unsure words not understood.
    pub(super) fn on_heard(&mut self, intent: Intent, source: UtteranceSource) {
        let asked = self.state.asks();
        // An unsure name answering "What is this?" is not asked about in turn: the question
        // stays open and the person says it again.
        let naming = matches!(self.state, State::Asking { .. }) && matches!(intent, Intent::ThisIs { .. } | Intent::Name { .. });
        match self.cfg.confirm.judge(&source, &intent, asked) {
            Heard::Sure => self.on_intent(intent),
            Heard::NotSure | Heard::Confirm if naming => {
                self.counters.unsure_dropped += 1;
                self.on_intent(Intent::NotUnderstood { text: String::new() })
            }
            Heard::NotSure => {
                self.counters.unsure_dropped += 1;
                self.on_intent(Intent::NotUnderstood { text: String::new() })
            }
            Heard::Confirm => self.ask_heard(intent),
        }
    }

    fn ask_heard(&mut self, intent: Intent) {
        let s = self.sentences().clone();
        // Where a sure request would be served (busy states refuse it as they would a sure one).
        let askable = self.state.idle_like() || self.state.interruptible() || matches!(self.state, State::WaitingForPerception { .. });
        let question = match &intent {
            Intent::Bring { label } => render(&s.heard_bring, &[("label", label), ("a_label", &with_article(label))]),
            Intent::ThisIs { label } => render(&s.heard_this_is, &[("label", label), ("a_label", &with_article(label))]),
            Intent::WhatDoYouSee => render(&s.heard_see, &[]),
            Intent::Undo if self.undoable().is_some() => render(&s.heard_undo, &[]),
            // "forget" is always asked about; nothing to undo is said so at once; while busy
            // the request is refused as a sure one would be.
            _ => return self.on_intent(intent),
        };
        if !askable {
            return self.on_intent(intent);
        }
        if self.state.arm_out() {
            self.home();
        }
        self.counters.heard_confirmations += 1;
        let asking = self.say_text(question, false);
        let deadline = self.now + self.cfg.timeouts.speak_ms + self.cfg.timeouts.confirm_ms;
        self.go(State::ConfirmingHeard { intent, asking: Some(asking), deadline });
    }

    /// The answer to "Did you say ...?": `Yes`, `No` / `Wrong`, or `Instead` naming the object.
    pub(super) fn heard_answer(&mut self, answer: Intent) {
        let State::ConfirmingHeard { intent, .. } = std::mem::replace(&mut self.state, State::Idle) else { return };
        match answer {
            Intent::Yes => self.on_intent(intent),
            Intent::Instead { label } => {
                self.counters.heard_corrected += 1;
                let corrected = match intent {
                    Intent::Bring { .. } => Intent::Bring { label },
                    Intent::ThisIs { .. } => Intent::ThisIs { label },
                    // "what do you see" / "undo" have no object to correct: ask again.
                    _ => {
                        let t = self.sentences().heard_no.clone();
                        return self.speak(&t, &[]);
                    }
                };
                self.on_intent(corrected);
            }
            _ => {
                self.counters.heard_denied += 1;
                let t = self.sentences().heard_no.clone();
                self.speak(&t, &[]);
            }
        }
    }
}
