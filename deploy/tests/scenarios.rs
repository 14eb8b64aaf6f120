//! `hri demo` plays the built-in scenarios end to end in one process (every actor, the
//! shipped detector, the simulated person in text mode): the ones that must pass do, with the
//! right object handed over and the report on disk.

#[allow(dead_code)]
mod common;

use std::process::{Command, Stdio};

use common::{serial, HRI};

/// Runs `hri demo --scenario NAME` and returns its report.
fn demo(name: &str) -> serde_json::Value {
    demo_with(name, &[]).0
}

/// Runs `hri demo --scenario NAME EXTRA..` and returns its report and standard output.
fn demo_with(name: &str, extra: &[&str]) -> (serde_json::Value, String) {
    let dir = tempfile::tempdir().expect("dir");
    let out = dir.path().join(name);
    let run = Command::new(HRI)
        .args(["demo", "--scenario", name, "--timeout-s", "240"])
        .args(extra)
        .arg("--out")
        .arg(&out)
        // One negative bank for every scenario, rendered by the first (about 20 s each otherwise).
        .arg("--bank")
        .arg(common::repo().join("target/hri-deploy-tests/scenario-bank"))
        // From another folder than the repository: the shipped weights are found anyway.
        .current_dir(dir.path())
        .env("OMP_WAIT_POLICY", "PASSIVE")
        .stdin(Stdio::null())
        .output()
        .expect("hri demo");
    let text = std::fs::read_to_string(out.join("report.json")).unwrap_or_default();
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(run.status.success(), "hri demo --scenario {name} failed ({})\n{stdout}\n{}", run.status, String::from_utf8_lossy(&run.stderr));
    let report = serde_json::from_str(&text).unwrap_or_else(|e| panic!("report.json of {name}: {e}\n{stdout}"));
    (report, stdout.into_owned())
}

fn handed_over(report: &serde_json::Value) -> Vec<String> {
    report["handed_over"].as_array().map(|a| a.iter().filter_map(|h| h["class_name"].as_str().map(str::to_owned)).collect()).unwrap_or_default()
}

/// The scenario passed and the person was handed exactly `object`.
fn assert_passed_handing_over(report: &serde_json::Value, object: &str) {
    assert_eq!(report["passed"], serde_json::Value::Bool(true), "{report}");
    assert_eq!(handed_over(report), [object], "{report}");
}

fn lines_of(report: &serde_json::Value, who: &str) -> Vec<String> {
    report["transcript"]
        .as_array()
        .map(|t| t.iter().filter(|e| e["who"] == who).filter_map(|e| e["text"].as_str().map(str::to_lowercase)).collect())
        .unwrap_or_default()
}

/// The dialogues, in a module of their own so that `scripts/test.sh` can run them beside the rest
/// of the suite (`--skip scenario_dialogues::` there, this binary alone here).
mod scenario_dialogues {
    use super::*;

    /// Asked for a cup that is not on the table, the robot says it cannot see one and fetches
    /// nothing; then it fetches the book.
    #[test]
    fn an_object_not_on_the_table_is_not_fetched() {
        let _g = serial();
        let r = demo("not_on_table");
        assert_passed_handing_over(&r, "book");
        let robot_lines = lines_of(&r, "robot");
        assert!(robot_lines.iter().any(|l| l.contains("see") && l.contains("cup")), "no 'I can't see a cup': {robot_lines:?}");
    }

    /// "This is a fork" about a fork the robot took for a toothbrush: the robot says it was
    /// wrong, refines its fork class and then fetches the fork.
    #[test]
    fn a_mislabelled_known_class_is_corrected_then_fetched() {
        let _g = serial();
        let r = demo("correct_existing");
        assert_passed_handing_over(&r, "fork");
        let robot = lines_of(&r, "robot");
        assert!(robot.iter().any(|l| l.starts_with("sorry, i thought it was")), "no correction was made: {robot:?}");
    }

    /// Pointing between the multimeter and the cup: the robot asks about each while pointing at
    /// it, the person says yes only to the multimeter, and the robot learns and fetches that one.
    #[test]
    fn ambiguous_pointing_is_resolved_by_asking() {
        let _g = serial();
        let r = demo("ambiguous");
        assert_passed_handing_over(&r, "multimeter");
        let robot = lines_of(&r, "robot");
        assert!(robot.iter().any(|l| l.starts_with("did you mean this")), "no confirmation question: {robot:?}");
        let person = lines_of(&r, "person");
        assert!(person.iter().any(|l| l.starts_with("yes")), "the person never confirmed: {person:?}");
    }

    /// Fig. 1 with the person's lines as audio (espeak-ng) recognised by PocketSphinx: every line
    /// is heard as the intent it was meant as, and the multimeter is fetched.
    #[test]
    fn fig1_with_the_person_speaking() {
        let _g = serial();
        let (r, stdout) = demo_with("fig1", &["--voice"]);
        assert_passed_handing_over(&r, "multimeter");
        assert_eq!(r["voice"], serde_json::Value::Bool(true), "{r}");
        let spoken = lines_of(&r, "person");
        assert!(spoken.iter().all(|l| l.contains("[voice,")), "a line went as text: {spoken:?}");
        let heard = stdout.lines().filter(|l| l.contains("speech: heard")).count();
        assert!(heard >= spoken.len(), "{heard} recognitions for {} spoken lines\n{stdout}", spoken.len());
    }

    /// "No, that's wrong" right after "I learned multimeter" takes the lesson back; taught again,
    /// "forget the multimeter" is asked first and, after a yes, the robot no longer knows it: it
    /// says so when asked for it, and its detector no longer names it.
    #[test]
    fn a_lesson_is_taken_back_and_a_class_forgotten_by_voice() {
        let _g = serial();
        let r = demo("forget_undo");
        assert_eq!(r["passed"], serde_json::Value::Bool(true), "{r}");
        assert!(handed_over(&r).is_empty(), "{r}");
        let robot = lines_of(&r, "robot");
        let at = |p: &str| robot.iter().position(|l| l.contains(p)).unwrap_or_else(|| panic!("no {p:?} in {robot:?}"));
        assert!(at("took back what i just learned about the multimeter") < at("shall i forget the multimeter"));
        assert!(at("shall i forget the multimeter") < at("i forgot the multimeter"));
        assert!(robot.last().is_some_and(|l| l.contains("don't know what a multimeter is")), "{robot:?}");
        let boxes = r["final_frame"]["Ok"]["boxes"].as_array().cloned().unwrap_or_default();
        assert!(!boxes.is_empty(), "the final frame was scored: {}", r["final_frame"]);
        assert!(boxes.iter().all(|b| b["label"] != "multimeter"), "the forgotten class is still detected: {boxes:?}");
    }

    /// Nobody starts a lesson: the idle robot points at the two objects it cannot name, asks
    /// "What is this?" about each, learns both from the person's answers and fetches one.
    #[test]
    fn the_robot_learns_two_objects_only_by_asking() {
        let _g = serial();
        let r = demo("ask");
        assert_passed_handing_over(&r, "rubik's cube");
        let robot = lines_of(&r, "robot");
        assert_eq!(robot.iter().filter(|l| l.starts_with("what is this")).count(), 2, "{robot:?}");
        let person = lines_of(&r, "person");
        assert!(person.iter().all(|l| !l.contains("this is")), "the person started a lesson: {person:?}");
        let lessons = r["cost"]["lessons"].as_array().cloned().unwrap_or_default();
        let asked: Vec<_> = lessons.iter().filter(|l| l["asked_by_robot"] == true).filter_map(|l| l["label"].as_str()).collect();
        assert_eq!(asked.len(), 2, "{lessons:?}");
        assert!(asked.contains(&"tape measure") && asked.contains(&"rubik's cube"), "{asked:?}");
    }
}
