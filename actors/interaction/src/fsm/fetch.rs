//! Fetch: "bring me the X" as pick and hand-over.

use super::*;

impl Dialogue {
    pub(super) fn bring(&mut self, label: String) {
        let s = self.sentences().clone();
        let a = with_article(&label);
        if !self.is_known(&label) {
            return self.speak(&s.dont_know, &[("label", &label), ("a_label", &a)]);
        }
        let seen: Vec<&Detection> = self.detections.iter().filter(|d| d.label == label).collect();
        let best_of = |ds: &[&Detection]| {
            ds.iter().filter_map(|d| d.centroid.map(|c| (d.score, c))).max_by(|x, y| x.0.total_cmp(&y.0)).map(|(_, c)| c)
        };
        // Where this dialogue taught the class: a detection of it there first; with none, the
        // object standing there (the new class may not win on it yet from the fixed camera).
        let spot = self.taught.iter().rev().find(|(l, _)| *l == label).map(|(_, p)| *p);
        let r = self.cfg.memory_radius;
        let near = |d: &&Detection| spot.zip(d.centroid).is_some_and(|(p, c)| (c - p).norm() <= r);
        let at_spot: Vec<&Detection> = seen.iter().copied().filter(near).collect();
        let remembered = match spot {
            Some(p) if at_spot.is_empty() => self
                .detections
                .iter()
                .filter(near)
                .filter_map(|d| d.centroid)
                .min_by(|a, b| (a - p).norm().total_cmp(&(b - p).norm())),
            _ => None,
        };
        let best = best_of(&at_spot).or(best_of(&seen));
        let (seen_any, best, from_memory) = match remembered {
            Some(c) => (true, Some(c), true),
            None => (!seen.is_empty(), best, false),
        };
        match (seen_any, best) {
            (false, _) => self.speak(&s.cannot_see, &[("label", &label), ("a_label", &a)]),
            (true, None) => self.speak(&s.no_location, &[("label", &label)]),
            (true, Some(target)) => {
                if from_memory {
                    self.counters.fetched_by_memory += 1;
                    self.say(&s.bring_from_memory, &[("label", &label)]);
                } else {
                    self.say(&s.bring_start, &[("label", &label)]);
                }
                let request = self.arm(ArmCommand::Pick { target });
                let deadline = self.arm_reply_deadline();
                self.go(State::Fetching { label, step: FetchStep::PickRequested { request }, deadline });
            }
        }
    }
}
