//! Speech in and out: what the robot finished saying and what the person asked for.

use super::*;

impl Dialogue {
    pub(super) fn on_spoken(&mut self, s: Spoken) {
        self.last_said = self.now;
        if matches!(s.outcome, SpokenOutcome::Failed { .. }) {
            self.counters.spoken_failed += 1;
        }
        match &mut self.state {
            State::Speaking { say, .. } if *say == s.id => self.go(State::Idle),
            State::Showing { step: ShowStep::Saying { say }, objects, index, .. } if *say == s.id => {
                let (objects, next) = (std::mem::take(objects), *index + 1);
                self.show_step(objects, next);
            }
            State::Confirming { asking, deadline, .. } if *asking == Some(s.id) => {
                *asking = None;
                *deadline = self.now + self.cfg.timeouts.confirm_ms;
            }
            State::Learning { announcing, .. } if *announcing == Some(s.id) => *announcing = None,
            State::ConfirmingForget { asking, deadline, .. }
            | State::ConfirmingHeard { asking, deadline, .. }
            | State::Asking { asking, deadline, .. }
                if *asking == Some(s.id) =>
            {
                *asking = None;
                *deadline = self.now + self.cfg.timeouts.confirm_ms;
            }
            _ => {}
        }
    }

    pub(super) fn on_intent(&mut self, intent: Intent) {
        self.counters.intents += 1;
        // "forget the X" or "undo" drops a question the robot asked unprompted.
        if matches!(self.state, State::Asking { .. }) && matches!(intent, Intent::Undo | Intent::Forget { .. }) {
            self.home();
            self.state = State::Idle;
        }
        let s = self.sentences().clone();
        let (idle_like, interruptible, arm_out) = (self.state.idle_like(), self.state.interruptible(), self.state.arm_out());
        let asking = matches!(self.state, State::Asking { .. });
        let heard = matches!(self.state, State::ConfirmingHeard { .. });
        // "no, the X" answers "Did you say ...?"; anywhere else it is a "no". A bare name
        // answers "What is this?" or corrects "Did you say ...?"; elsewhere it says nothing.
        let intent = match intent {
            Intent::Instead { .. } if !heard => Intent::No,
            Intent::Name { label } if heard => Intent::Instead { label },
            Intent::Name { .. } | Intent::DontKnow if !asking => Intent::NotUnderstood { text: String::new() },
            other => other,
        };
        // A request acted on (not an answer, not words not understood) ends a run of misses.
        if !(is_answer(&intent) || matches!(intent, Intent::NotUnderstood { .. } | Intent::Wrong)) {
            self.misses = 0;
        }
        match intent {
            Intent::Stop => {
                self.counters.stops += 1;
                if !idle_like {
                    let u = self.request_utterance.take();
                    self.heard_wrong(u);
                }
                self.arm(ArmCommand::Stop);
                let text = render(&s.stopped, &[]);
                let say = self.say_text(text.clone(), true);
                let deadline = self.now + self.cfg.timeouts.speak_ms;
                self.go(State::Speaking { say, text, deadline });
            }
            Intent::Help => {
                if idle_like {
                    self.speak(&s.help, &[]);
                } else {
                    self.say(&s.help, &[]);
                }
            }
            Intent::NotUnderstood { .. } => {
                self.counters.not_understood += 1;
                if let State::Asking { misheard, .. } = &mut self.state {
                    *misheard = true;
                }
                let line = if self.heard_noisy {
                    self.counters.noisy_not_understood += 1;
                    &s.not_understood_noisy
                } else {
                    &s.not_understood
                };
                let line = self.miss_line(line);
                if idle_like {
                    self.speak(&line, &[]);
                } else {
                    self.say(&line, &[]);
                }
            }
            Intent::Name { .. } | Intent::ThisIs { .. } | Intent::DontKnow | Intent::Yes | Intent::No | Intent::Wrong if asking => {
                self.ask_answer(intent);
            }
            // Only reached inside "What is this?" (mapped to NotUnderstood above otherwise).
            Intent::Name { .. } | Intent::DontKnow => {}
            Intent::Yes | Intent::No if matches!(self.state, State::Confirming { .. }) => {
                self.confirm(intent == Intent::Yes);
            }
            Intent::Yes | Intent::No | Intent::Wrong if matches!(self.state, State::ConfirmingForget { .. }) => {
                self.forget_answer(intent == Intent::Yes);
            }
            Intent::Yes | Intent::No | Intent::Wrong | Intent::Instead { .. } if matches!(self.state, State::ConfirmingHeard { .. }) => {
                self.heard_answer(intent);
            }
            // Only reached inside a "Did you say ...?" question (mapped to No above otherwise).
            Intent::Instead { .. } => {}
            // "no, that's wrong" right after "I learned X": the lesson is taken back.
            Intent::Wrong | Intent::No if idle_like && self.undoable().is_some() => self.undo(),
            Intent::Undo | Intent::Forget { .. } if !idle_like => {
                self.counters.busy_refusals += 1;
                let what = self.state.detail();
                self.say(&s.busy, &[("what", &what)]);
            }
            Intent::Undo => {
                self.counters.requests += 1;
                self.undo();
            }
            Intent::Forget { label } => {
                self.request += 1;
                self.counters.requests += 1;
                self.last_lesson = None;
                self.forget(label);
            }
            Intent::Yes => {
                if idle_like {
                    self.speak(&s.nothing_to_confirm, &[]);
                } else {
                    self.say(&s.nothing_to_confirm, &[]);
                }
            }
            Intent::Wrong | Intent::No => {
                // Said to what the robot is doing or just did (a fetch of the wrong object).
                let u = self.request_utterance.take();
                self.heard_wrong(u);
                if idle_like || matches!(self.state, State::WaitingForPerception { .. }) {
                    self.speak(&s.sorry_correct, &[]);
                } else if interruptible {
                    if arm_out {
                        self.home();
                    }
                    self.speak(&s.sorry_correct, &[]);
                } else {
                    self.home();
                    self.speak(&s.sorry_abort, &[]);
                }
            }
            request @ (Intent::Bring { .. } | Intent::WhatDoYouSee | Intent::ThisIs { .. }) => {
                if idle_like {
                    self.start_request(request);
                } else if interruptible {
                    if arm_out {
                        self.home();
                    }
                    self.state = State::Idle;
                    self.start_request(request);
                } else if let State::WaitingForPerception { pending, .. } = &mut self.state {
                    *pending = request;
                } else {
                    self.counters.busy_refusals += 1;
                    let what = self.state.detail();
                    self.say(&s.busy, &[("what", &what)]);
                }
            }
        }
    }

    pub(super) fn start_request(&mut self, request: Intent) {
        self.request_utterance = self.acted_on.take();
        self.request += 1;
        self.counters.requests += 1;
        // "undo" is about the lesson just learned, not one before another request.
        self.last_lesson = None;
        if !self.perception_ok {
            self.told_lost = true;
            let t = self.sentences().perception_wait.clone();
            self.say(&t, &[]);
            let deadline = self.now + self.cfg.timeouts.perception_wait_ms;
            self.go(State::WaitingForPerception { pending: request, deadline });
            return;
        }
        match request {
            Intent::Bring { label } => self.bring(label),
            Intent::WhatDoYouSee => self.show(),
            Intent::ThisIs { label } => {
                let request = self.id();
                self.counters.pointing_queries += 1;
                self.out.push(Action::Point(PointingRequest { id: request }));
                let deadline = self.now + self.cfg.timeouts.pointing_ms + self.cfg.tick_ms;
                self.go(State::AwaitingPointing { request, label, deadline });
            }
            other => self.on_intent(other),
        }
    }
}
