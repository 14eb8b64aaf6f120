//! What a dialogue cost the person, from its transcript: their turns, the robot's questions
//! and confirmations, each taught class's time to learn, and failures the dialogue recovered
//! from (a failure line followed by a later success).

use hri_sim::{Entry, Who};
use serde::Serialize;

/// Robot lines that ask the person to confirm something.
const CONFIRMATIONS: &[&str] = &["Did you say", "Did you ask", "Did you mean", "Or this", "Shall I forget"];
/// Robot lines that report a failure (the default sentences' openings; "Sorry, I thought it
/// was a X" counts: the robot had named it wrong).
const FAILURES: &[&str] = &[
    "Sorry",
    "I could not",
    "I can't",
    "I don't see anything",
    "I still don't see",
    "I didn't understand",
    "My arm",
    "I did not",
    "Then I don't see",
    "I trained on",
    "I was interrupted",
];
/// Robot lines that end a request well.
const SUCCESSES: &[&str] = &["Here is the", "I learned", "I forgot the", "All right, I took back"];

/// One taught class.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Lesson {
    pub label: String,
    /// From the person's "this is a X" (or the robot's "What is this?") to "I learned X".
    pub time_to_learn_s: f64,
    /// The person's turns in between (the "this is" included).
    pub person_turns: usize,
    /// The robot started it by asking "What is this?".
    pub asked_by_robot: bool,
}

/// A lesson from its start ("this is a X", or the robot's "What is this?") until "I learned".
struct OpenLesson {
    label: String,
    since_s: f64,
    person_turns: usize,
    asked_by_robot: bool,
}

impl OpenLesson {
    fn new(label: String, since_s: f64, asked_by_robot: bool) -> Self {
        OpenLesson { label, since_s, person_turns: 0, asked_by_robot }
    }

    /// Closed by "I learned `learned`" at `at_s` (the robot's label wins over the person's).
    fn learned(self, learned: String, at_s: f64) -> Lesson {
        let label = if learned.is_empty() { self.label } else { learned };
        Lesson { label, time_to_learn_s: at_s - self.since_s, person_turns: self.person_turns, asked_by_robot: self.asked_by_robot }
    }
}

/// The interaction cost of one dialogue.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Cost {
    pub person_turns: usize,
    pub robot_lines: usize,
    pub robot_questions: usize,
    pub confirmations: usize,
    pub failures: usize,
    /// Failures after which a later request still succeeded.
    pub failures_recovered: usize,
    pub lessons: Vec<Lesson>,
}

/// A transcript line without its notes (" [voice, 1.2 s]", " [interrupted]").
fn words(line: &str) -> &str {
    line.split(" [").next().unwrap_or(line)
}

/// The label of "this is a X" / "that's the X" (the person's line, annotations dropped).
fn taught_label(line: &str) -> Option<String> {
    let l = words(line).trim().trim_end_matches("(reply)").trim().to_lowercase();
    let l = l.trim_end_matches(['.', '!']).replace("that's", "that is").replace("it's", "it is");
    for lead in ["this is a ", "this is an ", "this is the ", "that is a ", "that is an ", "that is the ", "it is a ", "it is an "] {
        if let Some(i) = l.find(lead) {
            return Some(l[i + lead.len()..].trim().to_owned()).filter(|s| !s.is_empty());
        }
    }
    None
}

/// Counts `transcript`.
pub fn cost(transcript: &[Entry]) -> Cost {
    let mut c = Cost::default();
    let mut open: Option<OpenLesson> = None;
    let mut pending_failures = 0;
    for e in transcript {
        match e.who {
            Who::Person => {
                c.person_turns += 1;
                if let Some(label) = taught_label(&e.text) {
                    if !open.as_ref().is_some_and(|o| o.asked_by_robot) {
                        open = Some(OpenLesson::new(label, e.t_s, false));
                    }
                }
                if let Some(o) = &mut open {
                    o.person_turns += 1;
                }
            }
            Who::Robot => {
                let t = words(&e.text);
                c.robot_lines += 1;
                if t.starts_with("What is this") {
                    open = Some(OpenLesson::new(String::new(), e.t_s, true));
                }
                if t.trim_end().ends_with('?') {
                    c.robot_questions += 1;
                }
                if CONFIRMATIONS.iter().any(|p| t.starts_with(p)) {
                    c.confirmations += 1;
                }
                if FAILURES.iter().any(|p| t.starts_with(p)) {
                    c.failures += 1;
                    pending_failures += 1;
                }
                if SUCCESSES.iter().any(|p| t.starts_with(p)) {
                    c.failures_recovered += pending_failures;
                    pending_failures = 0;
                }
                if let Some(rest) = t.strip_prefix("I learned ") {
                    if let Some(o) = open.take() {
                        c.lessons.push(o.learned(rest.trim_end_matches('.').to_lowercase(), e.t_s));
                    }
                }
            }
            // The person taking the fetched object ends that request well.
            Who::Gesture if e.text.starts_with("receives the") => {
                c.failures_recovered += pending_failures;
                pending_failures = 0;
            }
            Who::Gesture | Who::Script => {}
        }
    }
    c
}

#[cfg(test)]
mod tests {
    use super::*;

    fn e(t_s: f64, who: Who, text: &str) -> Entry {
        Entry { t_s, who, text: text.into() }
    }

    #[test]
    fn a_dialogue_is_counted() {
        let t = [
            e(1.0, Who::Person, "bring me the multimeter"),
            e(2.0, Who::Robot, "I don't know what a multimeter is."),
            e(3.0, Who::Gesture, "points at the multimeter"),
            e(4.0, Who::Person, "this is a multimeter"),
            e(5.0, Who::Robot, "Did you mean this cell phone?"),
            e(6.0, Who::Person, "yes (reply)"),
            e(7.0, Who::Robot, "I could not finish looking at the multimeter: lost. I will look at it again."),
            e(20.5, Who::Robot, "I learned multimeter."),
            e(21.0, Who::Person, "bring me the multimeter [voice, 1.2 s]"),
            e(22.0, Who::Robot, "Did you say the multimeter?"),
            e(23.0, Who::Person, "yes"),
            e(30.0, Who::Robot, "Here is the multimeter. [interrupted]"),
        ];
        let c = cost(&t);
        assert_eq!((c.person_turns, c.robot_lines, c.robot_questions, c.confirmations), (5, 6, 2, 2));
        assert_eq!((c.failures, c.failures_recovered), (1, 1));
        assert_eq!(c.lessons, [Lesson { label: "multimeter".into(), time_to_learn_s: 16.5, person_turns: 2, asked_by_robot: false }]);
        // A lesson the robot started by asking runs from its question.
        let asked = [
            e(1.0, Who::Robot, "What is this?"),
            e(3.0, Who::Person, "a rubik's cube (reply)"),
            e(4.0, Who::Robot, "So this is a rubik's cube."),
            e(31.0, Who::Robot, "I learned rubik's cube."),
        ];
        let c = cost(&asked);
        assert_eq!(c.robot_questions, 1);
        assert_eq!(c.lessons, [Lesson { label: "rubik's cube".into(), time_to_learn_s: 30.0, person_turns: 1, asked_by_robot: true }]);
        // A failure nothing succeeded after is not recovered.
        let stopped = e(1.0, Who::Robot, "My arm stopped: e-stop. Ask me again to bring you the cup.");
        let c = cost(std::slice::from_ref(&stopped));
        assert_eq!((c.failures, c.failures_recovered), (1, 0));
        let c = cost(&[stopped, e(9.0, Who::Gesture, "receives the book (book)")]);
        assert_eq!((c.failures, c.failures_recovered), (1, 1));
        assert_eq!(taught_label("that's a rubik's cube (reply)").as_deref(), Some("rubik's cube"));
        assert_eq!(taught_label("bring me the cup"), None);
    }
}
