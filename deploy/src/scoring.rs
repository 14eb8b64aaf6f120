//! Labelled boxes of one view against the simulator's objects: precision, recall, duplicates
//! and each box's verdict, shared by `hri eval table` and the demo's final frame.

use hri_protocol::{BBox, Detection, UNKNOWN_OBJECT};
use serde::{Deserialize, Serialize};

/// IoU at which a box counts as an object's.
pub const MATCH_IOU: f32 = 0.5;
/// Share of a box inside an object's box above which it lies on that object (a part of it).
pub const PART_INSIDE: f32 = 0.7;
/// One object of the fixed camera's view, as the simulator knows it.
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    pub class: String,
    pub bbox: BBox,
    /// The model has the class (a base class, or one taught so far).
    pub known: bool,
    /// Taught on this table so far.
    pub taught: bool,
}

/// How one view's labelled boxes compare with its objects.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Score {
    /// Objects in view.
    pub objects: usize,
    /// Boxes with a class label (depth blobs labelled "unknown object" are not counted).
    pub labelled: usize,
    /// Labelled boxes on an object of their class, one per object.
    pub correct: usize,
    /// Objects of a class the model has.
    pub known: usize,
    /// Of those, objects with a correct box.
    pub found: usize,
    /// Boxes beyond the first on one object, whatever their labels.
    pub duplicates: usize,
    /// Labelled boxes on objects of classes the model does not have (not yet taught).
    pub on_untaught: usize,
    /// The first box on an object the model knows, with another label.
    pub mislabelled: usize,
    /// Labelled boxes on no object (the table, the arm, the room).
    pub on_nothing: usize,
    /// Objects of the checkpoint's classes, and those found.
    pub base: usize,
    pub base_found: usize,
    /// Taught objects in view, and those whose best box carries their label.
    pub taught: usize,
    pub taught_top1: usize,
}

impl Score {
    pub fn add(&mut self, o: &Score) {
        self.labelled += o.labelled;
        self.correct += o.correct;
        self.known += o.known;
        self.found += o.found;
        self.duplicates += o.duplicates;
        self.on_untaught += o.on_untaught;
        self.objects += o.objects;
        self.mislabelled += o.mislabelled;
        self.on_nothing += o.on_nothing;
        self.base += o.base;
        self.base_found += o.base_found;
        self.taught += o.taught;
        self.taught_top1 += o.taught_top1;
    }

    pub fn precision(&self) -> f64 {
        ratio(self.correct, self.labelled)
    }

    pub fn recall(&self) -> f64 {
        ratio(self.found, self.known)
    }
}

pub fn ratio(a: usize, b: usize) -> f64 {
    if b == 0 {
        f64::NAN
    } else {
        a as f64 / b as f64
    }
}

/// What one box was judged: its label and score, the object it lies on, and the verdict.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Judged {
    pub label: String,
    pub score: f32,
    pub object: Option<String>,
    pub verdict: &'static str,
}

/// A known object with no correct box: the box that overlaps it most (IoU), if any.
#[derive(Debug, Clone, PartialEq)]
pub struct Miss {
    pub class: String,
    pub taught: bool,
    /// The object's box in the view, pixels.
    pub bbox: BBox,
    /// Label, score and IoU of the box overlapping it most.
    pub nearest: Option<(String, f32, f32)>,
}

/// The known objects not found (`found` from [`judge`] of the same `dets` and `truth`).
pub fn misses(dets: &[Detection], truth: &[Truth], found: &[bool]) -> Vec<Miss> {
    truth
        .iter()
        .zip(found)
        .filter(|(t, f)| t.known && !**f)
        .map(|(t, _)| {
            let nearest = dets
                .iter()
                .map(|d| (d, d.bbox.iou(&t.bbox)))
                .filter(|(_, v)| *v > 0.0)
                .max_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(d, v)| (d.label.clone(), d.score, v));
            Miss { class: t.class.clone(), taught: t.taught, bbox: t.bbox, nearest }
        })
        .collect()
}

/// Scores `dets` against `truth`: each box (best score first) belongs to the object it
/// overlaps most at IoU >= [`MATCH_IOU`], else to the one it lies inside by [`PART_INSIDE`]
/// (a part: on the object, finding nothing); the first matched box of its object's class is
/// correct, any further box on that object a duplicate; a box on no object, or with another
/// label, is wrong. Also the verdict on each box (best score first) and whether each object
/// was found.
pub fn judge(dets: &[Detection], truth: &[Truth]) -> (Score, Vec<Judged>, Vec<bool>) {
    let mut judged = Vec::new();
    let mut order: Vec<&Detection> = dets.iter().collect();
    order.sort_by(|a, b| b.score.total_cmp(&a.score));
    let mut s = Score {
        objects: truth.len(),
        known: truth.iter().filter(|t| t.known).count(),
        taught: truth.iter().filter(|t| t.taught).count(),
        base: truth.iter().filter(|t| t.known && !t.taught).count(),
        ..Score::default()
    };
    let mut boxes_on = vec![0usize; truth.len()];
    let mut found = vec![false; truth.len()];
    for d in order {
        let labelled = d.label != UNKNOWN_OBJECT;
        s.labelled += usize::from(labelled);
        let best = truth.iter().enumerate().map(|(i, t)| (i, d.bbox.iou(&t.bbox))).filter(|(_, v)| *v >= MATCH_IOU).max_by(|a, b| a.1.total_cmp(&b.1));
        // A box mostly inside one object's (a part of it) is on that object, but finds nothing.
        let part = || {
            truth.iter().enumerate().map(|(i, t)| (i, d.bbox.share_inside(&t.bbox))).filter(|(_, v)| *v >= PART_INSIDE).max_by(|a, b| a.1.total_cmp(&b.1))
        };
        let (i, matched) = match (best, part()) {
            (Some((i, _)), _) => (i, true),
            (None, Some((i, _))) => (i, false),
            (None, None) => {
                s.on_nothing += usize::from(labelled);
                judged.push(Judged { label: d.label.clone(), score: d.score, object: None, verdict: if labelled { "on nothing" } else { "unknown object" } });
                continue;
            }
        };
        let t = &truth[i];
        boxes_on[i] += 1;
        let mut verdict = if boxes_on[i] > 1 { "duplicate" } else if matched { "" } else { "part" };
        if boxes_on[i] > 1 {
            s.duplicates += 1;
        }
        if !labelled {
            judged.push(Judged { label: d.label.clone(), score: d.score, object: Some(t.class.clone()), verdict: "unknown object" });
            continue;
        }
        if !t.known {
            s.on_untaught += 1;
            verdict = "on an untaught object";
        } else if matched && d.label == t.class && !found[i] {
            found[i] = true;
            s.correct += 1;
            verdict = "correct";
        } else if boxes_on[i] == 1 && d.label != t.class {
            s.mislabelled += 1;
            verdict = "wrong label";
        }
        if t.taught && boxes_on[i] == 1 && matched && d.label == t.class {
            s.taught_top1 += 1;
        }
        let verdict = if verdict.is_empty() { "wrong label" } else { verdict };
        judged.push(Judged { label: d.label.clone(), score: d.score, object: Some(t.class.clone()), verdict });
    }
    s.found = found.iter().filter(|f| **f).count();
    s.base_found = truth.iter().zip(&found).filter(|(t, f)| **f && t.known && !t.taught).count();
    (s, judged, found)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn score(dets: &[Detection], truth: &[Truth]) -> Score {
        judge(dets, truth).0
    }

    fn det(label: &str, score: f32, x: f32) -> Detection {
        Detection { bbox: BBox::from_xywh(x, 10.0, 20.0, 20.0), label_id: 1, label: label.into(), score, objectness: 1.0, centroid: None }
    }

    fn truth(class: &str, x: f32, known: bool, taught: bool) -> Truth {
        Truth { class: class.into(), bbox: BBox::from_xywh(x, 10.0, 20.0, 20.0), known, taught }
    }

    #[test]
    fn one_correct_box_per_object_and_the_rest_counted_by_kind() {
        let t = vec![truth("cup", 0.0, true, false), truth("multimeter", 100.0, true, true), truth("clock", 200.0, false, false), truth("book", 300.0, true, false)];
        let d = vec![
            det("cup", 0.9, 0.0),
            det("cup", 0.6, 1.0),           // second box on the cup: duplicate, not correct
            det("book", 0.5, 99.0),         // the multimeter's best box is wrong: taught top-1 missed
            det("multimeter", 0.4, 101.0),  // a later right box still finds it
            det("multimeter", 0.8, 201.0),  // on an object not taught
            det("cup", 0.7, 500.0),         // on nothing
            det(UNKNOWN_OBJECT, 0.3, 300.0), // a depth blob on the book: not labelled
            Detection { bbox: BBox::from_xywh(2.0, 12.0, 8.0, 8.0), ..det("cup", 0.2, 0.0) }, // a part of the cup: a duplicate
        ];
        let s = score(&d, &t);
        let want = Score { objects: 4, labelled: 7, correct: 2, known: 3, found: 2, duplicates: 3, on_untaught: 1, mislabelled: 1, on_nothing: 1, base: 2, base_found: 1, taught: 1, taught_top1: 0 };
        assert_eq!(s, want);
        assert!((s.precision() - 2.0 / 7.0).abs() < 1e-9 && (s.recall() - 2.0 / 3.0).abs() < 1e-9);
        let lone_part = score(&[Detection { bbox: BBox::from_xywh(2.0, 12.0, 8.0, 8.0), ..det("cup", 0.9, 0.0) }], &t[..1]);
        assert_eq!((lone_part.labelled, lone_part.correct, lone_part.found), (1, 0, 0), "a part alone finds nothing");
        assert!(score(&[], &[]).precision().is_nan());
        // The book is found only by an unlabelled blob: missed, nearest box the blob.
        let m = misses(&d, &t, &judge(&d, &t).2);
        assert_eq!(m.len(), 1, "{m:?}");
        assert_eq!((m[0].class.as_str(), m[0].nearest.as_ref().map(|n| n.0.as_str())), ("book", Some(UNKNOWN_OBJECT)));
        assert!(misses(&[], &t[..1], &judge(&[], &t[..1]).2)[0].nearest.is_none(), "no box near it");
    }

}
