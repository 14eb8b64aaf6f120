//! The clock and perception: ticks, deadlines, the progress line, detections and model updates.

use super::*;

impl Dialogue {
    pub(super) fn on_tick(&mut self) {
        let fresh = self.last_detections.is_some_and(|t| self.now.saturating_sub(t) <= self.cfg.perception_stale_ms);
        if self.perception_ok && !fresh {
            self.perception_ok = false;
            self.counters.perception_lost += 1;
            if self.cfg.announce_perception {
                self.told_lost = true;
                let t = self.sentences().perception_lost.clone();
                self.say(&t, &[]);
            }
        }
        if let State::Learning { teach, announce, .. } = &mut self.state {
            if announce.is_some_and(|at| self.now >= at) {
                *announce = None;
                let label = teach.label.clone();
                let t = self.sentences().learning.clone();
                let id = self.say(&t, &[("label", &label)]);
                if let State::Learning { announcing, .. } = &mut self.state {
                    *announcing = Some(id);
                }
            }
        }
        if self.state.deadline().is_some_and(|d| self.now >= d) {
            self.counters.timeouts += 1;
            self.on_timeout();
        } else if self.state.person_waits() && self.now.saturating_sub(self.last_said) >= self.cfg.timeouts.silence_ms {
            self.counters.progress_lines += 1;
            let (t, what) = (self.sentences().progress.clone(), self.state.detail());
            self.say(&t, &[("what", &what)]);
        } else {
            self.maybe_ask();
        }
    }

    /// What the person can do after the current activity fails.
    pub(super) fn next_step(&self) -> String {
        let s = self.sentences();
        match &self.state {
            State::AwaitingPointing { .. }
            | State::Confirming { .. }
            | State::StartingCollection { .. }
            | State::Collecting { .. }
            | State::Learning { .. } => s.next_teach.clone(),
            State::Fetching { label, .. } => render(&s.next_fetch, &[("label", label)]),
            _ => s.next_ask.clone(),
        }
    }

    pub(super) fn on_detections(&mut self, d: Detections) {
        if d.camera != CameraId::Kinect {
            return;
        }
        let table = &self.cfg.table;
        // Made with a model older than the latest one: a label that model no longer has (a
        // class just forgotten or taken back) is not named until the detector swaps heads.
        let (stale, known) = (d.model_version < self.model_version, &self.known);
        self.detections = d
            .detections
            .into_iter()
            .filter(|x| x.centroid.is_none_or(|c| table.contains(&c)))
            .filter(|x| !stale || x.label == hri_protocol::UNKNOWN_OBJECT || known.contains(&x.label))
            .collect();
        self.last_detections = Some(self.now);
        if self.cfg.ask.enabled {
            self.curiosity.observe(self.now, &self.detections, &self.cfg.ask);
        }
        if let State::Learning { model_version: Some(v), .. } = &self.state {
            if d.model_version >= *v {
                self.learned();
            }
        }
        if self.perception_ok {
            return;
        }
        self.perception_ok = true;
        if self.told_lost {
            self.told_lost = false;
            let t = self.sentences().perception_back.clone();
            self.say(&t, &[]);
        }
        if let State::WaitingForPerception { pending, .. } = &self.state {
            let pending = pending.clone();
            self.state = State::Idle;
            self.start_request(pending);
        }
    }

    pub(super) fn on_model(&mut self, m: ModelInfo) {
        if m.version < self.model_version {
            return;
        }
        self.model_version = m.version;
        self.known = m.classes.iter().cloned().collect();
        if let State::Learning { teach, since_version, done_version, .. } = &self.state {
            let arrived = self.known.contains(&teach.label)
                && (m.version > *since_version || done_version.is_some_and(|v| m.version >= v));
            if arrived {
                self.model_arrived(m.version);
            }
        }
    }

    /// The model with the label is there: the robot says it learned once the detector sees
    /// with it, so that "bring me the X" right after finds it.
    pub(super) fn model_arrived(&mut self, version: u64) {
        if !self.cfg.wait_for_new_detections {
            return self.learned();
        }
        let (now, wait) = (self.now, self.cfg.timeouts.model_update_ms);
        if let State::Learning { model_version, phase, deadline, .. } = &mut self.state {
            if model_version.is_none() {
                *model_version = Some(version);
                *phase = LearnStep::ModelArrived { version };
                *deadline = now + wait;
            }
        }
    }
}
