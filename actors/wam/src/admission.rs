//! How a motion request meets what the loop is doing (the queue / preempt rule) and the Stop
//! epoch that cancels requests a `Stop` overtook: plain functions over the loop's settled
//! snapshot, so the rules are tested without a bus, threads or a clock.

use hri_kinematics::kinematics::Joints;

use crate::config::QueueRule;
use crate::control::ArmState;

/// What the loop is busy with, from a settled [`ArmState`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Load {
    pub running: Option<u64>,
    pub queued: usize,
    /// Where a motion sent now would start (end of the queue, or the held pose).
    pub plan_from: Joints,
}

impl From<&ArmState> for Load {
    fn from(s: &ArmState) -> Self {
        Load { running: s.motion_id, queued: s.queued, plan_from: s.plan_from }
    }
}

/// What to do with a motion request.
#[derive(Debug, Clone, PartialEq)]
pub enum Admission {
    /// Plan from this pose and send (behind the queue, or onto an idle arm).
    PlanFrom(Joints),
    /// Validate by planning from `validate_from`, then stop what runs, wait for rest and plan
    /// again from the rest pose.
    Preempt { validate_from: Joints },
    Reject(String),
}

/// The rule for one request arriving while the loop carries `load`.
pub fn admit(rule: QueueRule, max_queued: usize, load: &Load) -> Admission {
    let busy = load.running.is_some() || load.queued > 0;
    match rule {
        QueueRule::Queue if load.queued >= max_queued => {
            Admission::Reject(format!("{} motions already queued (at most {max_queued})", load.queued))
        }
        QueueRule::Queue => Admission::PlanFrom(load.plan_from),
        QueueRule::Preempt if busy => Admission::Preempt { validate_from: load.plan_from },
        QueueRule::Preempt => Admission::PlanFrom(load.plan_from),
    }
}

/// The reason a request is refused when a `Stop` arrived after it (`at_request` and `now` are
/// the count of Stops then and now); `None` when it may go on.
pub fn stopped_since(at_request: u64, now: u64) -> Option<String> {
    (now != at_request).then(|| "cancelled by a Stop".to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(running: Option<u64>, queued: usize) -> Load {
        Load { running, queued, plan_from: Joints::from_element(0.25) }
    }

    #[test]
    fn preempt_plans_from_the_held_pose_when_idle_and_stops_first_when_busy() {
        let from = Joints::from_element(0.25);
        assert_eq!(admit(QueueRule::Preempt, 4, &load(None, 0)), Admission::PlanFrom(from));
        assert_eq!(admit(QueueRule::Preempt, 4, &load(Some(3), 0)), Admission::Preempt { validate_from: from });
        assert_eq!(admit(QueueRule::Preempt, 4, &load(None, 1)), Admission::Preempt { validate_from: from }, "a queued motion is work too");
    }

    #[test]
    fn queue_appends_until_full_whatever_runs() {
        let from = Joints::from_element(0.25);
        assert_eq!(admit(QueueRule::Queue, 2, &load(Some(3), 1)), Admission::PlanFrom(from));
        assert_eq!(admit(QueueRule::Queue, 2, &load(None, 0)), Admission::PlanFrom(from));
        assert_eq!(admit(QueueRule::Queue, 2, &load(Some(3), 2)), Admission::Reject("2 motions already queued (at most 2)".into()));
        assert!(matches!(admit(QueueRule::Queue, 0, &load(None, 0)), Admission::Reject(_)), "a zero-length queue takes nothing");
    }

    #[test]
    fn a_stop_after_the_request_cancels_it() {
        assert_eq!(stopped_since(4, 4), None);
        assert_eq!(stopped_since(4, 5).as_deref(), Some("cancelled by a Stop"));
    }
}
