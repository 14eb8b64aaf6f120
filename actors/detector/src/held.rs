//! Self-filter for the object in the robot's hand: while the gripper holds something, boxes
//! whose 3D centroid lies at the grasp centre are the robot's own load (MoveIt's attached
//! object), seen from unusual angles, and are not reported as objects on the table.

use std::collections::VecDeque;

use hri_protocol::{ArmEventKind, ArmState, ArmStatus, Detection};
use nalgebra::{Isometry3, Point3, Translation3};
use serde::{Deserialize, Serialize};

/// Where the held object is, relative to the tool.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HeldFilter {
    /// Grasp centre along the tool's z axis, metres (the gripper's; the simulator's
    /// `grasp_offset_m`).
    pub offset_m: f64,
    /// Detections whose centroid lies within this distance of the grasp centre while the
    /// gripper holds are dropped; 0 turns the filter off.
    pub radius_m: f64,
}

impl Default for HeldFilter {
    fn default() -> Self {
        Self { offset_m: 0.15, radius_m: 0.15 }
    }
}

/// Arm states kept to find the tool pose at a frame's capture time (2.5 s at 100 Hz).
const POSES: usize = 256;
/// Hand openings and closings kept.
const CHANGES: usize = 16;

/// What the detector knows of its own gripper over the last seconds: when the hand closed and
/// opened, and where the tool was. Looked up at a frame's capture time, since inference
/// finishes after the arm has moved on (a frame taken just before a hand-over still shows the
/// object in hand).
#[derive(Debug, Clone, Default)]
pub struct Gripper {
    /// (time ns, closed), by time.
    changes: VecDeque<(u64, bool)>,
    /// (time ns, tool pose), by arrival.
    poses: VecDeque<(u64, Isometry3<f64>)>,
}

impl Gripper {
    /// A grasp closes the hand, a release opens it; `stamp_ns` is when the arm sent the event.
    pub fn on_event(&mut self, kind: &ArmEventKind, stamp_ns: u64) {
        match kind {
            ArmEventKind::Grasped => self.change(stamp_ns, true),
            ArmEventKind::Released => self.change(stamp_ns, false),
            _ => {}
        }
    }

    /// The tool pose at the state's time; an arm at rest says whether the hand is closed (a
    /// detector restarted while the arm holds learns it here).
    pub fn on_state(&mut self, s: &ArmState) {
        if self.poses.len() == POSES {
            self.poses.pop_front();
        }
        self.poses.push_back((s.stamp_ns, s.tool_pose));
        match s.status {
            ArmStatus::Idle => self.change(s.stamp_ns, false),
            ArmStatus::Holding => self.change(s.stamp_ns, true),
            _ => {}
        }
    }

    fn change(&mut self, t: u64, closed: bool) {
        if self.closed_at(t) == closed {
            return;
        }
        let i = self.changes.partition_point(|(at, _)| *at <= t);
        self.changes.insert(i, (t, closed));
        if self.changes.len() > CHANGES {
            self.changes.pop_front();
        }
    }

    /// Whether the hand was closed at time `t` (open before anything is known).
    pub fn closed_at(&self, t: u64) -> bool {
        let i = self.changes.partition_point(|(at, _)| *at <= t);
        i > 0 && self.changes[i - 1].1
    }

    /// The grasp centre at time `t`, world frame, if the hand was closed then.
    pub fn held_at(&self, f: &HeldFilter, t: u64) -> Option<Point3<f64>> {
        if f.radius_m <= 0.0 || !self.closed_at(t) {
            return None;
        }
        let (_, tool) = self.poses.iter().min_by_key(|(at, _)| at.abs_diff(t))?;
        Some(tool * Translation3::new(0.0, 0.0, f.offset_m) * Point3::origin())
    }

    /// `dets` of a frame captured at `stamp_ns` without those at the grasp centre, and how many
    /// were dropped.
    pub fn filter(&self, f: &HeldFilter, stamp_ns: u64, dets: Vec<Detection>) -> (Vec<Detection>, usize) {
        let Some(at) = self.held_at(f, stamp_ns) else { return (dets, 0) };
        let n = dets.len();
        let kept: Vec<Detection> =
            dets.into_iter().filter(|d| d.centroid.map_or(true, |c| (c - at).norm() > f.radius_m)).collect();
        let dropped = n - kept.len();
        (kept, dropped)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hri_protocol::BBox;

    fn det(label: &str, at: Option<[f64; 3]>) -> Detection {
        Detection {
            bbox: BBox::from_xywh(10.0, 10.0, 20.0, 20.0),
            label_id: 1,
            label: label.into(),
            score: 0.9,
            objectness: 0.9,
            centroid: at.map(|p| Point3::new(p[0], p[1], p[2])),
        }
    }

    fn state(t: u64, tool: [f64; 3], status: ArmStatus) -> ArmState {
        // Tool z pointing down, as when the gripper holds an object above the table.
        let down = nalgebra::UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
        ArmState {
            stamp_ns: t,
            joints: [0.0; 7],
            velocities: [0.0; 7],
            tool_pose: Isometry3::from_parts(Translation3::new(tool[0], tool[1], tool[2]), down),
            camera_pose: Isometry3::identity(),
            motion_id: None,
            status,
            overruns: 0,
        }
    }

    #[test]
    fn only_boxes_at_the_grasp_centre_while_holding_are_dropped() {
        let f = HeldFilter::default();
        let mut g = Gripper::default();
        g.on_state(&state(10, [0.6, 0.25, 0.40], ArmStatus::Moving));
        // Grasp centre 0.15 m below the tool: (0.6, 0.25, 0.25).
        let dets = vec![det("orange", Some([0.61, 0.25, 0.24])), det("book", Some([0.50, 0.30, 0.02])), det("cup", None)];
        assert_eq!(g.filter(&f, 20, dets.clone()).1, 0, "open hand: nothing is held");
        g.on_event(&ArmEventKind::Grasped, 15);
        let (kept, dropped) = g.filter(&f, 20, dets.clone());
        assert_eq!(dropped, 1);
        assert_eq!(kept.iter().map(|d| d.label.as_str()).collect::<Vec<_>>(), ["book", "cup"]);
        assert_eq!(g.filter(&f, 12, dets.clone()).1, 0, "a frame from before the grasp shows the object on the table");
        assert_eq!(g.filter(&HeldFilter { radius_m: 0.0, ..f }, 20, dets.clone()).1, 0, "0 turns it off");
        g.on_event(&ArmEventKind::Released, 30);
        assert_eq!(g.filter(&f, 31, dets.clone()).1, 0, "released");
        assert_eq!(g.filter(&f, 29, dets.clone()).1, 1, "a frame taken just before the hand-over, finished after it");
        // A state sent before the release but arriving after it does not close the hand again.
        g.on_state(&state(28, [0.6, 0.25, 0.40], ArmStatus::Holding));
        assert!(!g.closed_at(31));
        g.on_state(&state(40, [0.6, 0.25, 0.40], ArmStatus::Holding));
        assert_eq!(g.filter(&f, 41, dets.clone()).1, 1, "a restarted detector learns the hand is closed from the state");
        g.on_state(&state(50, [0.6, 0.25, 0.40], ArmStatus::Idle));
        assert_eq!(g.filter(&f, 51, dets).1, 0);
    }

    #[test]
    fn the_tool_pose_nearest_the_frame_time_places_the_grasp_centre() {
        let f = HeldFilter::default();
        let mut g = Gripper::default();
        g.on_event(&ArmEventKind::Grasped, 0);
        assert_eq!(g.held_at(&f, 5), None, "no tool pose yet");
        g.on_state(&state(10, [0.6, 0.0, 0.40], ArmStatus::Moving));
        g.on_state(&state(20, [0.6, 0.5, 0.40], ArmStatus::Moving));
        let at = |t| g.held_at(&f, t).map(|p| (p.y * 10.0).round() / 10.0);
        assert_eq!((at(12), at(19)), (Some(0.0), Some(0.5)));
    }
}
