//! Versions of the class registry: forgetting and rolling back make new versions, each with its
//! parent and change on disk, every lesson keeps its provenance, bad requests change nothing,
//! and a stop at any write of a forget or a rollback restarts with a complete version.

use crate::common;

use common::*;
use hri_learner::{Change, Learner, LearnerError};

#[test]
fn forgetting_and_rolling_back_make_new_versions_and_keep_the_history() -> Result<(), LearnerError> {
    let dir = tempfile::tempdir().map_err(|e| LearnerError::io("tmp", e))?;
    let (mut l, _) = Learner::open(config(dir.path()))?;
    l.teach("wam1", &teach(1, "multimeter", [220, 220, 20], 6), &mut |_| {})?;
    l.teach("wam1", &teach(2, "pliers", [20, 220, 220], 6), &mut |_| {})?;
    let taught = l.model().version;
    let (taught_names, taught_head) = (names(&l), l.model().head.clone());

    let m = l.model().classes.iter().find(|c| c.name == "multimeter").expect("taught");
    let lesson = m.lessons.first().expect("provenance");
    assert_eq!((m.lessons.len(), lesson.robot.as_str(), lesson.request_id, lesson.crops), (1, "wam1", 1, 6));
    assert_eq!(lesson.thumbnails.len(), hri_learner::learner::LESSON_THUMBNAILS);
    for t in &lesson.thumbnails {
        let png = std::fs::read(dir.path().join(t)).map_err(|e| LearnerError::io(t, e))?;
        assert_eq!(&png[1..4], b"PNG", "{t}");
    }

    let pliers = l.model().row_of("pliers").expect("pliers");
    let u = l.forget("multimeter")?;
    assert_eq!(u.version, taught + 1);
    assert!(!names(&l).contains(&"multimeter".to_owned()) && names(&l).contains(&"pliers".to_owned()));
    assert_eq!(l.model().head.rows, taught_head.rows - 1);
    let moved = l.model().row_of("pliers").expect("pliers");
    assert_eq!(moved, pliers - 1, "the rows after the forgotten one move up");
    assert_eq!(bits(l.model().head.row(moved).expect("row")), bits(taught_head.row(pliers).expect("row")), "and keep their weights");

    let forgotten = l.model().version;
    for (what, r) in [
        ("forgotten twice", l.forget("multimeter")),
        ("a base class", l.forget("cup")),
        ("an unknown label", l.forget("unicorn")),
        ("a version that does not exist", l.rollback(999)),
        ("the current version", l.rollback(forgotten)),
    ] {
        assert!(matches!(r, Err(LearnerError::Rejected(_))), "{what}: {r:?}");
    }
    assert!(matches!(l.rollback(999), Err(LearnerError::Rejected(ref why)) if why.contains("does not exist")));
    assert_eq!(l.model().version, forgotten, "refused requests make no version");

    let u = l.rollback(taught)?;
    assert_eq!(u.version, forgotten + 1);
    assert_eq!(names(&l), taught_names);
    assert_eq!(bits(&l.model().head.weight), bits(&taught_head.weight));

    let history = l.versions()?;
    let recent: Vec<(u64, Option<u64>, Option<Change>)> = history.iter().take(4).map(|v| (v.version, v.parent, v.change.clone())).collect();
    assert_eq!(
        recent,
        vec![
            (forgotten + 1, Some(forgotten), Some(Change::RolledBack { to: taught })),
            (forgotten, Some(taught), Some(Change::Forgot { label: "multimeter".into() })),
            (taught, Some(taught - 1), Some(Change::Taught { label: "pliers".into(), request_id: 2, correction_of: None })),
            (taught - 1, Some(taught - 2), Some(Change::Taught { label: "multimeter".into(), request_id: 1, correction_of: None })),
        ]
    );
    assert_eq!(history.last().and_then(|v| v.change.clone()), Some(Change::Start));

    drop(l);
    let (l, report) = Learner::open(config(dir.path()))?;
    assert!(report.skipped.is_empty(), "{:?}", report.skipped);
    assert_eq!((l.model().version, names(&l)), (forgotten + 1, taught_names));
    Ok(())
}

/// A class's history names the versions that taught, forgot or rolled it in or out; its export
/// file makes another installation know it (trained there, provenance kept); a damaged file, a
/// shipped class or an unknown one changes nothing.
#[test]
fn a_class_has_a_history_and_moves_to_another_installation_by_its_export_file() -> Result<(), LearnerError> {
    let dir = tempfile::tempdir().map_err(|e| LearnerError::io("tmp", e))?;
    let (mut a, _) = Learner::open(config(dir.path()))?;
    a.teach("wam1", &teach(1, "multimeter", [220, 220, 20], 6), &mut |_| {})?;
    let taught = a.model().version;
    a.teach("wam1", &teach(2, "pliers", [20, 220, 220], 6), &mut |_| {})?;
    a.forget("multimeter")?;
    a.rollback(taught + 1)?;
    let history: Vec<u64> = a.history("multimeter")?.iter().map(|v| v.version).collect();
    assert_eq!(history, [taught + 3, taught + 2, taught], "rolled back in, forgotten, taught; not the pliers' lesson");
    assert!(a.history("unicorn")?.is_empty());

    let file = a.export("multimeter")?;
    for (what, r) in [("a shipped class", a.export("cup")), ("an unknown one", a.export("unicorn"))] {
        assert!(matches!(r, Err(LearnerError::Rejected(_))), "{what}: {r:?}");
    }

    let other = tempfile::tempdir().map_err(|e| LearnerError::io("tmp", e))?;
    let (mut b, _) = Learner::open(config(other.path()))?;
    let before = b.model().version;
    let mut damaged = file.clone();
    let at = damaged.len() / 2;
    damaged[at] ^= 0x55;
    for (what, bytes) in [("damaged", damaged.as_slice()), ("truncated", &file[..file.len() - 9]), ("not an export", b"hello".as_slice())] {
        let r = b.import("wam2", bytes, &mut |_| {});
        assert!(matches!(&r, Err(LearnerError::Rejected(why)) if why.contains("not a usable class export")), "{what}: {r:?}");
    }
    assert_eq!(b.model().version, before, "refused imports make no version");

    let out = b.import("wam2", &file, &mut |_| {})?;
    assert_eq!(out.update.version, before + 1);
    assert!(names(&b).contains(&"multimeter".to_owned()));
    let row = b.model().row_of("multimeter").expect("imported");
    let m = &b.model().classes[row - 1];
    assert_eq!(m.lessons.len(), 1);
    assert_eq!(m.lessons[0].robot, "wam2 (import of wam1)");
    assert_eq!(m.lessons[0].thumbnails.len(), hri_learner::learner::LESSON_THUMBNAILS, "the exported thumbnails came along");
    let from_a = a.model().positives[a.model().row_of("multimeter").expect("a") - 1].rows();
    assert_eq!(b.model().positives[row - 1].rows(), from_a, "every positive came along");
    assert_eq!(
        b.history("multimeter")?.first().and_then(|v| v.change.clone()),
        Some(Change::Imported { label: "multimeter".into(), from: "wam1".into() })
    );
    // The imported class survives a restart like a taught one.
    drop(b);
    let (b, report) = Learner::open(config(other.path()))?;
    assert!(report.skipped.is_empty(), "{:?}", report.skipped);
    assert!(names(&b).contains(&"multimeter".to_owned()));
    Ok(())
}

/// Writes of a forget or a rollback: head, registry.
const CHANGE_WRITES: usize = 2;

#[test]
fn a_stop_during_a_forget_or_a_rollback_restarts_with_a_complete_version() -> Result<(), LearnerError> {
    let seed_dir = tempfile::tempdir().map_err(|e| LearnerError::io("tmp", e))?;
    let first = {
        let (mut l, _) = Learner::open(config(seed_dir.path()))?;
        let first = l.model().version;
        l.teach("", &teach(1, "multimeter", [220, 220, 20], 6), &mut |_| {})?;
        first
    };
    for rollback in [false, true] {
        for k in 0..=CHANGE_WRITES {
            let (dir, mut l) = copy_stopping_after(seed_dir.path(), k)?;
            let v = l.model().version;
            let r = if rollback { l.rollback(first) } else { l.forget("multimeter") };
            assert_eq!(r.is_ok(), k >= CHANGE_WRITES, "rollback {rollback}, stop after {k} writes: {r:?}");
            drop(l);
            let (l, report) = Learner::open(config(dir.path()))?;
            assert!(report.skipped.is_empty(), "{:?}", report.skipped);
            let done = k >= CHANGE_WRITES;
            assert_eq!(l.model().version, if done { v + 1 } else { v }, "rollback {rollback}, stop after {k}");
            assert_eq!(names(&l).contains(&"multimeter".to_owned()), !done, "rollback {rollback}, stop after {k}");
        }
    }
    Ok(())
}
