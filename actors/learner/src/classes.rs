//! `hri classes` on the learner's side: the versioned registry as protocol summaries, and
//! forget and rollback as new versions. Plain functions over the [`Learner`]; the actor only
//! routes the query and publishes the resulting `ModelUpdate`.

use hri_protocol::validate::fit_text;
use hri_protocol::{ClassSummary, ClassesCommand, ClassesReply, LessonSummary, ModelUpdate, VersionSummary, MAX_REGISTRY_ENTRIES, MAX_THUMBNAILS, MAX_THUMBNAIL_BYTES};

use crate::learner::Learner;
use crate::store::Change;

/// The answer to `command`, and the new model when it made a version.
pub fn answer(core: &mut Learner, robot: &str, command: &ClassesCommand) -> (ClassesReply, Option<ModelUpdate>) {
    let refused = |e: &dyn std::fmt::Display| ClassesReply::Refused { reason: fit_text(&e.to_string()) };
    match command {
        ClassesCommand::List => match core.versions() {
            Ok(versions) => {
                let m = core.model();
                let classes = m
                    .classes
                    .iter()
                    .map(|c| ClassSummary { label: c.name.clone(), base: c.base, lessons: c.lessons.len() as u32 })
                    .take(MAX_REGISTRY_ENTRIES)
                    .collect();
                let versions = versions.into_iter().take(MAX_REGISTRY_ENTRIES).map(summary).collect();
                (ClassesReply::Registry { version: m.version, classes, versions }, None)
            }
            Err(e) => (refused(&e), None),
        },
        ClassesCommand::Show { label } => {
            let Some(c) = core.model().classes.iter().find(|c| &c.name == label) else {
                return (refused(&format!("there is no class {label:?} in version {}", core.model().version)), None);
            };
            let lessons = c
                .lessons
                .iter()
                .take(MAX_REGISTRY_ENTRIES)
                .map(|l| LessonSummary {
                    version: l.version,
                    request_id: l.request_id,
                    robot: fit_text(&l.robot),
                    stamp_ns: l.stamp_ns,
                    correction_of: l.correction_of.clone(),
                    crops: l.crops as u32,
                    thumbnails: core.thumbnails(l).take(MAX_THUMBNAILS).filter(|b| b.len() <= MAX_THUMBNAIL_BYTES).collect(),
                    words: fit_text(&l.words),
                })
                .collect();
            (ClassesReply::Class { label: c.name.clone(), base: c.base, lessons }, None)
        }
        ClassesCommand::Forget { label } => changed(core.forget(label), Change::Forgot { label: label.clone() }),
        ClassesCommand::Rollback { version } => changed(core.rollback(*version), Change::RolledBack { to: *version }),
        ClassesCommand::History { label } => match core.history(label) {
            Ok(v) if v.is_empty() => (refused(&format!("no version kept taught, forgot or imported {label:?}")), None),
            Ok(v) => (ClassesReply::History { label: label.clone(), versions: v.into_iter().take(MAX_REGISTRY_ENTRIES).map(summary).collect() }, None),
            Err(e) => (refused(&e), None),
        },
        ClassesCommand::Export { label } => match core.export(label) {
            Ok(file) => (ClassesReply::Exported { label: label.clone(), file }, None),
            Err(e) => (refused(&e), None),
        },
        ClassesCommand::Import { file } => match core.import(robot, file, &mut |_| {}) {
            Ok(out) => (ClassesReply::Changed { version: out.update.version, change: fit_text(&out.change.to_string()) }, Some(out.update)),
            Err(e) => (refused(&e), None),
        },
    }
}

fn summary(v: crate::learner::VersionInfo) -> VersionSummary {
    VersionSummary {
        version: v.version,
        parent: v.parent,
        change: fit_text(&v.change.map_or_else(|| "(before version history)".to_owned(), |c| c.to_string())),
    }
}

fn changed(r: Result<ModelUpdate, crate::LearnerError>, change: Change) -> (ClassesReply, Option<ModelUpdate>) {
    match r {
        Ok(u) => (ClassesReply::Changed { version: u.version, change: fit_text(&change.to_string()) }, Some(u)),
        Err(e) => (ClassesReply::Refused { reason: fit_text(&e.to_string()) }, None),
    }
}
