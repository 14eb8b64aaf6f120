//! The arm: replies to motion requests and the events of each motion.

use super::*;

impl Dialogue {
    pub(super) fn on_arm_reply(&mut self, request_id: u64, result: Result<ArmReply, String>) {
        if self.state.arm_reply_due() != Some(request_id) {
            if let Ok(ArmReply::Rejected { reason }) = &result {
                self.counters.arm_rejected += 1;
                tracing::debug!(request_id, reason = %reason, "untracked arm request rejected");
            }
            return;
        }
        let s = self.sentences().clone();
        match result {
            Ok(ArmReply::Accepted { motion_id, views, arc_deg }) => {
                tracing::debug!(request_id, motion_id, "arm request accepted");
                self.on_arm_accepted(Some((views, arc_deg)));
            }
            Ok(ArmReply::Rejected { reason }) => {
                self.counters.arm_rejected += 1;
                let reason = short(&reason);
                if let State::Showing { objects, index, .. } = &self.state {
                    let (objects, index) = (objects.clone(), *index);
                    let o = &objects[index];
                    let say = self.say(&s.show_unreachable, &[("a_label", &with_article(&o.label)), ("reason", &reason)]);
                    let deadline = self.now + self.cfg.timeouts.speak_ms;
                    return self.go(State::Showing { objects, index, step: ShowStep::Saying { say }, deadline });
                }
                if let State::StartingCollection { teach, .. } = &self.state {
                    let label = teach.label.clone();
                    tracing::warn!(label = %label, reason = %reason, "helix collection refused by the arm");
                    return self.speak(&s.collect_unreachable, &[("label", &label), ("reason", &reason)]);
                }
                let next = self.next_step();
                self.speak(&s.arm_rejected, &[("reason", &reason), ("next", &next)]);
            }
            Err(reason) => {
                let next = self.next_step();
                self.home();
                self.speak(&s.arm_no_answer, &[("reason", &short(&reason)), ("next", &next)]);
            }
        }
    }

    /// The arm took the request the state waits on: by its reply (`planned` views and arc of a
    /// helix), or by a first event of its motion that overtook the reply (`None`).
    fn on_arm_accepted(&mut self, planned: Option<(u32, f32)>) {
        let Some(request) = self.state.arm_reply_due() else { return };
        let s = self.sentences().clone();
        let now = self.now;
        let t = self.cfg.timeouts.clone();
        match std::mem::replace(&mut self.state, State::Idle) {
            State::Showing { objects, index, .. } => self.go(State::Showing {
                objects,
                index,
                step: ShowStep::Moving { request },
                deadline: now + t.point_ms,
            }),
            State::StartingCollection { teach, collection, .. } => {
                self.counters.collections += 1;
                let asked = self.cfg.helix.views;
                let of = match planned {
                    Some((views, arc_deg)) if views > 0 && views < asked => {
                        let side = if arc_deg < 150.0 { "one side" } else { "part of the way around" };
                        let n = views.to_string();
                        self.say(&s.collect_partial, &[("label", &teach.label), ("side", side), ("views", &n)]);
                        views
                    }
                    _ => {
                        self.say(&s.looking, &[("label", &teach.label)]);
                        asked
                    }
                };
                self.go(State::Collecting {
                    teach,
                    request,
                    collection,
                    arm_done: false,
                    views: 0,
                    of,
                    crops: 0,
                    deadline: now + t.collect_ms,
                });
            }
            State::Fetching { label, step: FetchStep::PickRequested { .. }, .. } => self.go(State::Fetching {
                label,
                step: FetchStep::Picking { request, grasped: false },
                deadline: now + t.pick_ms,
            }),
            State::Fetching { label, .. } => {
                self.go(State::Fetching { label, step: FetchStep::HandingOver { request }, deadline: now + t.hand_over_ms })
            }
            other => self.state = other,
        }
    }

    pub(super) fn on_arm_event(&mut self, e: ArmEvent) {
        if self.state.arm_reply_due() == Some(e.request_id) {
            // The motion's event overtook the arm's reply: the request was accepted.
            self.on_arm_accepted(None);
        }
        if self.state.arm_motion() != Some(e.request_id) {
            if matches!(e.kind, ArmEventKind::Failed { .. }) {
                self.counters.arm_failed += 1;
            }
            tracing::debug!(request_id = e.request_id, motion_id = e.motion_id, "event of a motion the dialogue no longer waits on");
            return;
        }
        let s = self.sentences().clone();
        let failure = match &e.kind {
            ArmEventKind::Failed { reason } => Some(short(reason)),
            ArmEventKind::Preempted => Some("another motion replaced mine".to_owned()),
            _ => None,
        };
        if let Some(reason) = failure {
            self.counters.arm_failed += 1;
            if let State::Learning { helix, .. } = &mut self.state {
                *helix = None;
                return;
            }
            if let State::Collecting { teach, crops, .. } = &self.state {
                // Too few views to learn from: look again (the crops so far are dropped).
                if *crops == 0 {
                    let teach = teach.clone();
                    let why = format!("my arm stopped: {reason}");
                    return self.collection_failed(teach, &why);
                }
            }
            let next = self.next_step();
            self.home();
            return self.speak(&s.arm_failed, &[("reason", &reason), ("next", &next)]);
        }
        let now = self.now;
        match (&mut self.state, e.kind) {
            (State::Showing { objects, index, .. }, ArmEventKind::Finished) => {
                let (objects, index) = (std::mem::take(objects), *index);
                let o = &objects[index];
                let say = self.say(&s.show_item, &[("label", &o.label), ("a_label", &with_article(&o.label))]);
                let deadline = now + self.cfg.timeouts.speak_ms;
                self.go(State::Showing { objects, index, step: ShowStep::Saying { say }, deadline });
            }
            (State::Collecting { views, of: total, .. }, ArmEventKind::ViewReached { index, of, .. }) => {
                *views = (*views).max(index + 1);
                *total = of;
            }
            (State::Collecting { arm_done, .. }, ArmEventKind::Finished) => {
                *arm_done = true;
                self.home();
            }
            (State::Learning { helix, .. }, ArmEventKind::Finished) => {
                *helix = None;
                self.home();
            }
            (State::Fetching { step: FetchStep::Picking { grasped, .. }, .. }, ArmEventKind::Grasped) => *grasped = true,
            (State::Fetching { label, step: FetchStep::Picking { .. }, .. }, ArmEventKind::Finished) => {
                let label = label.clone();
                let hand = self.hand.filter(|(t, _)| now.saturating_sub(*t) <= self.cfg.skeleton_max_age_ms);
                match hand {
                    Some((_, to)) => {
                        let request = self.arm(ArmCommand::HandOver { to });
                        let deadline = self.arm_reply_deadline();
                        self.go(State::Fetching { label, step: FetchStep::HandOverRequested { request }, deadline });
                    }
                    None => self.speak(&s.no_hand, &[("label", &label)]),
                }
            }
            (State::Fetching { label, step: FetchStep::HandingOver { .. }, .. }, ArmEventKind::Finished) => {
                let label = label.clone();
                self.counters.fetched += 1;
                self.speak(&s.here_is, &[("label", &label)]);
                self.home();
            }
            _ => {}
        }
    }
}
