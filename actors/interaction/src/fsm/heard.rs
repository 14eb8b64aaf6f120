//! Commands the recogniser was unsure of: "Did you say the cup?" before acting; "yes" acts,
//! "no" asks the person to say it again, "no, the scissors" acts on the scissors.

use hri_protocol::UtteranceSource;

use crate::config::Heard;

use super::*;

impl Dialogue {
    /// An intent with how it was heard: sure ones are acted on, unsure commands confirmed,
    /// other unsure words not understood.
    pub(super) fn on_heard(&mut self, intent: Intent, source: UtteranceSource) {
        // The person says again what the robot asked about and was told "no": the no was
        // misheard (a yes at 5 dB was heard as "nope"), so it is not adapted to.
        if let Some((question, no, at)) = self.last_denied.take() {
            let again = match (&question, &intent) {
                (Intent::ThisIs { label: a }, Intent::Name { label: b }) => a == b,
                (q, i) => q == i,
            };
            if again && self.now <= at + self.cfg.timeouts.confirm_ms {
                self.heard_wrong(no);
            }
        }
        let asked = self.state.asks();
        let verdict = self.cfg.confirm.judge(&source, &intent, asked);
        self.heard_noisy = self.cfg.confirm.too_noisy(&source);
        // Unsure words while "What is this?" waits are most likely its answer: an unsure name is
        // asked about ("Did you say this is a X?", the object kept), anything else is not
        // understood and the question stays open (an "a tape measure" heard as "undo" at 0.54
        // dropped the question).
        if let (State::Asking { object, .. }, true) = (&self.state, verdict != Heard::Sure) {
            return match intent {
                Intent::ThisIs { label } | Intent::Name { label } if verdict == Heard::Confirm => {
                    let object = object.clone();
                    self.ask_name_heard(label, object)
                }
                _ => {
                    self.counters.unsure_dropped += 1;
                    self.on_intent(Intent::NotUnderstood { text: String::new() })
                }
            };
        }
        // "no, the X" or a bare name answering "Did you say ...?": one naming the object asked
        // about contradicts itself ("no, the clock" was heard as a sure "no, the fork" after "Did
        // you say the fork?") and is not understood, the question staying open; an unsure one is
        // not acted on but asked about in its turn ("Did you say the X?"), or not understood
        // where the question has no object.
        if let State::ConfirmingHeard { intent: asked, about, .. } = &self.state {
            if let Intent::Name { label } | Intent::Instead { label } = &intent {
                let corrected = corrected(asked, label);
                if corrected.as_ref().map(|(_, l)| *l) == Some(label.as_str()) || (verdict != Heard::Sure && corrected.is_none()) {
                    self.counters.unsure_dropped += 1;
                    return self.on_intent(Intent::NotUnderstood { text: String::new() });
                }
                if let Some((c, _)) = corrected.filter(|_| verdict != Heard::Sure) {
                    return match (c, about.clone()) {
                        (Intent::ThisIs { label }, Some(object)) => self.ask_name_heard(label, object),
                        (c, _) => self.ask_heard(c),
                    };
                }
            }
        }
        // "stop" always stops the arm, but an unsure one to the idle robot, with nothing to stop,
        // is asked about like another command ("what can you do" was heard as "stop" over loud
        // noise); the arm is stopped anyway.
        if intent == Intent::Stop && self.state.idle_like() && !self.cfg.confirm.is_sure(&source, &intent, asked) {
            self.arm(ArmCommand::Stop);
            return self.ask_heard(intent);
        }
        // A bare "no", "that's wrong" or "no, the X" right after a lesson takes it back. A spoken
        // bare "no" is asked about first ("help" is heard as a sure "no", `hri bench speech`), and
        // so is any of them over loud noise or heard unsure (short words often are: it went
        // unanswered; "bring me the pliers" at 5 dB was heard as a sure "no, the toothbrush").
        let spoken_no = intent == Intent::No && matches!(source, UtteranceSource::Speech { .. });
        let take_back_heard = match verdict {
            Heard::Sure => self.heard_noisy || spoken_no,
            Heard::NotSure => true,
            Heard::Confirm => false,
        };
        if take_back_heard && matches!(intent, Intent::No | Intent::Wrong | Intent::Instead { .. }) && self.state.idle_like() {
            if let Some(label) = self.undoable().map(|l| l.label.clone()) {
                return self.ask_take_back(label);
            }
        }
        match verdict {
            Heard::Sure => {
                // Words the robot takes as they were heard; an answer with no question waiting
                // is more likely a command misheard.
                if !matches!(intent, Intent::NotUnderstood { .. }) && (asked || !is_answer(&intent)) {
                    self.heard_right(self.utterance);
                }
                self.on_intent(intent)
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
            Intent::Help => render(&s.heard_help, &[]),
            Intent::Stop => render(&s.heard_stop, &[]),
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
        let deadline = self.question_deadline();
        self.go(State::ConfirmingHeard { intent, about: None, asking: Some(asking), deadline, utterance: self.utterance });
    }

    /// "Shall I take back what I just learned about the X?" about a spoken "no", or a "that's
    /// wrong" heard unsure or over loud noise.
    fn ask_take_back(&mut self, label: String) {
        self.counters.heard_confirmations += 1;
        let t = self.sentences().heard_take_back.clone();
        let asking = self.say(&t, &[("label", &label)]);
        let deadline = self.question_deadline();
        self.go(State::ConfirmingHeard { intent: Intent::Undo, about: None, asking: Some(asking), deadline, utterance: self.utterance });
    }

    /// "Did you say this is a X?" about an unsure answer to "What is this?" (or an unsure
    /// correction of the name), still pointing at `object`.
    fn ask_name_heard(&mut self, label: String, object: Object) {
        self.counters.heard_confirmations += 1;
        let t = self.sentences().heard_this_is.clone();
        let asking = self.say(&t, &[("label", &label), ("a_label", &with_article(&label))]);
        let deadline = self.question_deadline();
        self.go(State::ConfirmingHeard { intent: Intent::ThisIs { label }, about: Some(object), asking: Some(asking), deadline, utterance: self.utterance });
    }

    /// The answer to "Did you say ...?": `Yes`, `No` / `Wrong`, or `Instead` naming the object.
    pub(super) fn heard_answer(&mut self, answer: Intent) {
        let State::ConfirmingHeard { intent, about, utterance, .. } = std::mem::replace(&mut self.state, State::Idle) else { return };
        if answer == Intent::Yes {
            self.heard_right(utterance);
        }
        if let Some(object) = about {
            return self.name_heard_answer(intent, object, answer);
        }
        match answer {
            Intent::Yes => self.on_intent(intent),
            Intent::Instead { label } => {
                self.counters.heard_corrected += 1;
                match corrected(&intent, &label) {
                    Some((c, _)) => self.on_intent(c),
                    // "what do you see", "help" and "undo" have no object to correct: ask again.
                    None => {
                        let t = self.miss_line(&self.sentences().heard_no.clone());
                        self.speak(&t, &[]);
                    }
                }
            }
            _ => {
                self.counters.heard_denied += 1;
                self.last_denied = Some((intent, self.utterance, self.now));
                let t = self.miss_line(&self.sentences().heard_no.clone());
                self.speak(&t, &[]);
            }
        }
    }

    /// The answer to "Did you say this is a X?" about the object asked about: yes teaches X,
    /// "no, the Y" teaches Y, no asks for the name again, still pointing.
    fn name_heard_answer(&mut self, heard: Intent, object: Object, answer: Intent) {
        match (heard, answer) {
            (Intent::ThisIs { label }, Intent::Yes) => self.teach_answer(label, object),
            (_, Intent::Instead { label }) => {
                self.counters.heard_corrected += 1;
                self.teach_answer(label, object)
            }
            (heard, _) => {
                self.counters.heard_denied += 1;
                self.last_denied = Some((heard, self.utterance, self.now));
                let t = self.sentences().heard_no.clone();
                self.ask_object(object, &t);
            }
        }
    }

    /// Tells the speech actor that `utterance` (if speech) was acted on as heard.
    fn heard_right(&mut self, utterance: Option<u64>) {
        if let Some(id) = utterance {
            self.counters.heard_right += 1;
            self.acted_on = Some(id);
            self.out.push(Action::HeardRight(id));
        }
    }

    /// The person took back what the robot did on the request's utterance: it was likely
    /// misheard, so the speech actor should not adapt to it (a right one lost costs one sample,
    /// a wrong one kept trains the confusion).
    pub(super) fn heard_wrong(&mut self, utterance: Option<u64>) {
        if let Some(id) = utterance {
            self.counters.heard_wrong += 1;
            self.out.push(Action::HeardWrong(id));
        }
    }

    /// `line` for a miss (words not understood, a question denied); the `help_after_misses`th
    /// miss in a row adds what the person can say. Not while a question waits for its answer:
    /// the question says what to answer.
    pub(super) fn miss_line(&mut self, line: &str) -> String {
        if self.state.asks() {
            return line.to_owned();
        }
        self.misses += 1;
        let after = self.cfg.help_after_misses;
        if after == 0 || self.misses < after {
            return line.to_owned();
        }
        self.misses = 0;
        self.counters.help_offered += 1;
        format!("{line} {}", self.sentences().help)
    }
}

/// `question` about `label` instead ("no, the X" to "Did you say the Y?"), with the object it
/// asked about; `None` for a question with no object ("what do you see", "help", "undo").
fn corrected<'q>(question: &'q Intent, label: &str) -> Option<(Intent, &'q str)> {
    let label_owned = label.to_owned();
    match question {
        Intent::Bring { label: asked } => Some((Intent::Bring { label: label_owned }, asked.as_str())),
        Intent::ThisIs { label: asked } => Some((Intent::ThisIs { label: label_owned }, asked.as_str())),
        _ => None,
    }
}
