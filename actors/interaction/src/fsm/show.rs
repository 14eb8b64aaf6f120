//! The ground-truth world representation: "what do you see", pointing at each object in turn.

use super::*;

impl Dialogue {
    pub(super) fn show(&mut self) {
        let mut objects: Vec<(f32, Object)> = self.detections.iter().map(|d| (d.bbox.x1, Object::from(d))).collect();
        objects.sort_by(|a, b| a.0.total_cmp(&b.0));
        let objects: Vec<Object> = objects.into_iter().map(|(_, o)| o).take(self.cfg.max_shown).collect();
        let s = self.sentences().clone();
        if objects.is_empty() {
            return self.speak(&s.see_nothing, &[]);
        }
        self.say(&s.show_intro, &[]);
        self.show_step(objects, 0);
    }

    pub(super) fn show_step(&mut self, objects: Vec<Object>, index: usize) {
        let Some(o) = objects.get(index).cloned() else {
            self.home();
            return self.go(State::Idle);
        };
        match o.centroid {
            Some(target) => {
                let request = self.arm(ArmCommand::PointAt { target, standoff: self.cfg.point_standoff });
                let deadline = self.arm_reply_deadline();
                self.go(State::Showing { objects, index, step: ShowStep::Requested { request }, deadline });
            }
            None => {
                let t = self.sentences().show_no_centroid.clone();
                let say = self.say(&t, &[("label", &o.label), ("a_label", &with_article(&o.label))]);
                let deadline = self.now + self.cfg.timeouts.speak_ms;
                self.go(State::Showing { objects, index, step: ShowStep::Saying { say }, deadline });
            }
        }
    }
}
