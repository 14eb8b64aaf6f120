//! Scenario scripts for the simulated person: a small TOML format (files under
//! `sim/scenarios/`) with the table, the person, standing reactions and the steps to play.
//!
//! ```toml
//! name = "fig1"                       # required
//! description = "Fig. 1 of the paper"
//!
//! [person]                            # optional; defaults shown
//! noise_deg = 2.0                     # pointing error, drawn once per gesture
//! jitter_deg = 0.3                    # tremor, drawn per skeleton
//! rate_hz = 12.0                      # skeletons per second
//! feet = [1.65, 0.45, -0.75]          # where the person stands (floor point)
//! eye_height = 1.62
//! arm_length = 0.62
//!
//! [defaults]
//! timeout_s = 30.0                    # for expect / expect_each / receive / wait_quiet
//! quiet_s = 0.8                       # robot silence the person waits for before speaking
//!
//! [scene]                             # the table (see `scene::SceneSpec`)
//! seed = 7
//! [[scene.objects]]
//! class = "multimeter"
//! at = [0.62, 0.10]                   # x, y on the table top, metres; random when absent
//! yaw_deg = 10
//! name = "meter"                      # optional; the class label by default
//!
//! [[rule]]                            # a standing reaction, checked on every robot line
//! when = ["did you mean", "cell phone"]   # every phrase must appear in the line
//! say = "yes"
//! max = 3                             # optional: fire at most this often
//! [[rule]]
//! when = ["did you mean"]
//! confirm = "multimeter"              # instead of say: once the arm holds still, "yes" if it
//!                                     # points at this object, "no" otherwise
//!
//! [[rule]]
//! when = ["what is this"]
//! name = true                         # instead of say: once the arm holds still, the name of
//! dont_know = ["clock"]               # what it points at ("a multimeter"); "I don't know"
//!                                     # for these objects and when it points at nothing
//!
//! [robot]                             # optional: what the robot does unprompted
//! ask = true                          # asks "What is this?" about objects it cannot name
//!
//! [[step]]                            # each step has exactly one action key:
//! say = "bring me the multimeter"     # speak (after the robot falls silent)
//! [[step]]
//! expect = ["multimeter"]             # one robot line with every phrase...
//! any = ["know", "see"]               # ...and at least one of these (optional)
//! timeout_s = 20
//! [[step]]
//! expect_each = ["cup", "book"]       # each phrase in some robot line, any order
//! [[step]]
//! point = "multimeter"                # point at an object (scene name or class)
//! [[step]]
//! point_between = ["cup", "book"]     # point at the midpoint of two objects
//! [[step]]
//! rest = true                         # lower the arm
//! [[step]]
//! wait_s = 1.5                        # just wait
//! [[step]]
//! wait_quiet = 1.0                    # wait until the robot has been silent this long
//! [[step]]
//! receive = "multimeter"              # wait to be handed this object (another one fails)
//! [[step]]
//! move = "multimeter"                 # put the object down elsewhere on the table
//! to = [0.55, 0.0]                    # x, y, metres
//! ```
//!
//! A rule may also `move` an object (with `to`) before it points and replies, e.g. when the
//! robot asks for the object closer.
//!
//! Robot lines are what the Tts actor reports as spoken. Phrases match whole words,
//! case-insensitively, ignoring punctuation (`"don't know"` matches "I DON'T know."). An
//! `expect` only considers lines heard since the person last spoke through a `say` step, and
//! consumes the line it matched, so two `expect`s need two lines.

use std::path::Path;
use std::time::Duration;

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use crate::catalog;
use crate::person::{Person, DEFAULT_POINTING_NOISE_DEG};
use crate::scene::SceneSpec;

/// The scenarios shipped in `sim/scenarios/`, by name.
pub const BUILTIN: &[(&str, &str)] = &[
    ("fig1", include_str!("../scenarios/fig1.toml")),
    ("correct_existing", include_str!("../scenarios/correct_existing.toml")),
    ("ambiguous", include_str!("../scenarios/ambiguous.toml")),
    ("not_on_table", include_str!("../scenarios/not_on_table.toml")),
    ("forget_undo", include_str!("../scenarios/forget_undo.toml")),
    ("ask", include_str!("../scenarios/ask.toml")),
];

/// Name of the default scenario (Fig. 1 of the paper).
pub const DEFAULT_SCENARIO: &str = "fig1";

/// Why a scenario cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("cannot read scenario {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    /// Not TOML, or not this format (unknown key, wrong type); the message has the line.
    #[error("scenario {origin}: {message}")]
    Syntax { origin: String, message: String },
    /// Well-formed but meaningless (no action in a step, an object not on the table, ...).
    #[error("scenario {origin}: {what}")]
    Invalid { origin: String, what: String },
    #[error("no built-in scenario {0:?} (built-in: fig1, correct_existing, ambiguous, not_on_table)")]
    UnknownBuiltin(String),
}

/// The simulated person's body and pointing behaviour.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PersonSpec {
    /// Pointing error (degrees, standard deviation per axis), drawn once per gesture.
    pub noise_deg: f64,
    /// Tremor (degrees) added to every skeleton.
    pub jitter_deg: f64,
    /// Skeletons published per second.
    pub rate_hz: f64,
    /// Floor point between the feet, world frame.
    pub feet: [f64; 3],
    pub eye_height: f64,
    pub arm_length: f64,
}

impl Default for PersonSpec {
    fn default() -> Self {
        let p = Person::default();
        Self {
            noise_deg: DEFAULT_POINTING_NOISE_DEG,
            jitter_deg: 0.3,
            rate_hz: 12.0,
            feet: [p.feet.x, p.feet.y, p.feet.z],
            eye_height: p.eye_height,
            arm_length: p.arm_length,
        }
    }
}

impl PersonSpec {
    /// The skeleton model.
    pub fn person(&self) -> Person {
        Person { feet: Point3::from(self.feet), eye_height: self.eye_height, arm_length: self.arm_length }
    }
}

/// Timeouts used when a step gives none.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Defaults {
    pub timeout_s: f64,
    pub quiet_s: f64,
}

impl Default for Defaults {
    fn default() -> Self {
        Self { timeout_s: 30.0, quiet_s: 0.8 }
    }
}

/// What the person points at.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum PointTarget {
    /// One object, by scene name (or class, when one object has it).
    Object(String),
    /// The midpoint of two objects' centres.
    Between(String, String),
}

/// Words to listen for in one robot line.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct LineMatch {
    /// Every phrase must appear.
    pub all: Vec<String>,
    /// At least one of these must appear (ignored when empty).
    pub any: Vec<String>,
}

impl LineMatch {
    /// Whether `line` satisfies the match.
    pub fn matches(&self, line: &str) -> bool {
        let w = words(line);
        self.all.iter().all(|p| contains_phrase(&w, p)) && (self.any.is_empty() || self.any.iter().any(|p| contains_phrase(&w, p)))
    }
}

/// One step of the script.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Step {
    Say { text: String },
    Expect { line: LineMatch, timeout: Duration },
    ExpectEach { each: Vec<String>, timeout: Duration },
    Point(PointTarget),
    Rest,
    Wait(Duration),
    WaitQuiet { quiet: Duration, timeout: Duration },
    Receive { object: String, timeout: Duration },
    /// Put the object down at (x, y) on the table (metres, world frame).
    Move { object: String, to: [f64; 2] },
}

impl Step {
    /// One-line description for transcripts and errors.
    pub fn describe(&self) -> String {
        match self {
            Step::Say { text } => format!("say {text:?}"),
            Step::Expect { line, .. } if line.any.is_empty() => format!("expect a line with {:?}", line.all),
            Step::Expect { line, .. } => format!("expect a line with {:?} and one of {:?}", line.all, line.any),
            Step::ExpectEach { each, .. } => format!("expect to hear each of {each:?}"),
            Step::Point(PointTarget::Object(o)) => format!("point at the {o}"),
            Step::Point(PointTarget::Between(a, b)) => format!("point between the {a} and the {b}"),
            Step::Rest => "lower the arm".into(),
            Step::Wait(d) => format!("wait {:.1} s", d.as_secs_f64()),
            Step::WaitQuiet { quiet, .. } => format!("wait for {:.1} s of robot silence", quiet.as_secs_f64()),
            Step::Receive { object, .. } => format!("receive the {object}"),
            Step::Move { object, to } => format!("move the {object} to ({:.2}, {:.2})", to[0], to[1]),
        }
    }
}

/// A standing reaction: when a robot line matches, say something.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rule {
    pub when: LineMatch,
    pub reply: Reply,
    /// Moves this object to (x, y) on the table before pointing and replying.
    pub moves: Option<(String, [f64; 2])>,
    /// Points at this object again (a fresh gesture) before replying.
    pub point: Option<String>,
    /// Most times it fires (unlimited when `None`).
    pub max: Option<u32>,
}

/// A parsed, checked scenario.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    pub person: PersonSpec,
    pub quiet: Duration,
    pub scene: SceneSpec,
    pub robot: RobotSpec,
    pub rules: Vec<Rule>,
    pub steps: Vec<Step>,
}

#[derive(Deserialize)]
#[serde(untagged)]
enum Phrases {
    One(String),
    Many(Vec<String>),
}

impl Phrases {
    fn into_vec(self) -> Vec<String> {
        match self {
            Phrases::One(s) => vec![s],
            Phrases::Many(v) => v,
        }
    }
}

/// What a rule answers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Reply {
    /// This line.
    Say(String),
    /// "yes" when the arm points at this object (scene name), "no" otherwise: the person
    /// looks at what the robot points at while it asks.
    Confirm(String),
    /// The class of the object the arm points at ("a multimeter"); "I don't know" for these
    /// objects (scene names) or when it points at nothing.
    Name { dont_know: Vec<String> },
}

/// What the robot does unprompted in this scenario.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RobotSpec {
    /// Ask "What is this?" about objects it cannot name (the interaction's `ask.enabled`).
    pub ask: bool,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawRule {
    when: Phrases,
    #[serde(default)]
    any: Option<Phrases>,
    #[serde(default)]
    say: Option<String>,
    #[serde(default)]
    confirm: Option<String>,
    #[serde(default)]
    name: bool,
    #[serde(default)]
    dont_know: Vec<String>,
    #[serde(default)]
    point: Option<String>,
    #[serde(default, rename = "move")]
    move_object: Option<String>,
    #[serde(default)]
    to: Option<[f64; 2]>,
    #[serde(default)]
    max: Option<u32>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawStep {
    say: Option<String>,
    expect: Option<Phrases>,
    any: Option<Phrases>,
    expect_each: Option<Phrases>,
    point: Option<String>,
    point_between: Option<Vec<String>>,
    rest: Option<bool>,
    wait_s: Option<f64>,
    wait_quiet: Option<f64>,
    receive: Option<String>,
    #[serde(rename = "move")]
    move_object: Option<String>,
    to: Option<[f64; 2]>,
    timeout_s: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: String,
    #[serde(default)]
    description: String,
    #[serde(default)]
    person: PersonSpec,
    #[serde(default)]
    defaults: Defaults,
    #[serde(default)]
    scene: Option<SceneSpec>,
    #[serde(default)]
    robot: RobotSpec,
    #[serde(default, rename = "rule")]
    rules: Vec<RawRule>,
    #[serde(default, rename = "step")]
    steps: Vec<RawStep>,
}

/// A table position (x, y) in metres, finite and on the table.
fn on_table(origin: &str, what: &str, to: [f64; 2]) -> Result<[f64; 2], ScenarioError> {
    let [x, y] = to;
    if x.is_finite() && y.is_finite() && (-0.3..=1.4).contains(&x) && (-0.75..=0.75).contains(&y) {
        Ok(to)
    } else {
        Err(ScenarioError::Invalid { origin: origin.into(), what: format!("{what}: ({x}, {y}) is off the table (x in -0.3..1.4, y in -0.75..0.75)") })
    }
}

/// Lower-case words of `s`: letters, digits and apostrophes; everything else separates.
pub fn words(s: &str) -> Vec<String> {
    s.chars()
        .map(|c| match c {
            '\u{2019}' | '\u{2018}' | '`' => '\'',
            c if c.is_alphanumeric() || c == '\'' => c.to_ascii_lowercase(),
            _ => ' ',
        })
        .collect::<String>()
        .split_whitespace()
        .map(str::to_owned)
        .collect()
}

/// Whether the words of `phrase` appear consecutively in `line_words`.
pub fn contains_phrase(line_words: &[String], phrase: &str) -> bool {
    let p = words(phrase);
    !p.is_empty() && line_words.windows(p.len()).any(|w| w == p.as_slice())
}

fn secs(origin: &str, what: &str, v: f64, max: f64) -> Result<Duration, ScenarioError> {
    if !(v.is_finite() && v >= 0.0 && v <= max) {
        return Err(ScenarioError::Invalid { origin: origin.into(), what: format!("{what} = {v} is not in 0..={max} s") });
    }
    Ok(Duration::from_secs_f64(v))
}

fn phrases(origin: &str, what: &str, p: Phrases) -> Result<Vec<String>, ScenarioError> {
    let v = p.into_vec();
    if v.is_empty() || v.iter().any(|s| words(s).is_empty()) {
        return Err(ScenarioError::Invalid { origin: origin.into(), what: format!("{what}: every phrase needs at least one word") });
    }
    Ok(v)
}

fn check_say(origin: &str, what: &str, text: &str) -> Result<(), ScenarioError> {
    let bad = |why: String| ScenarioError::Invalid { origin: origin.into(), what: format!("{what}: {why}") };
    if text.trim().is_empty() {
        return Err(bad("nothing to say".into()));
    }
    hri_protocol::validate::check_text("say", text).map_err(|e| bad(e.to_string()))
}

impl Scenario {
    /// Reads and checks a scenario file.
    pub fn load(path: &Path) -> Result<Self, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io { path: path.display().to_string(), source })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// A scenario shipped with the crate, by name (`fig1`, `correct_existing`, ...).
    pub fn builtin(name: &str) -> Result<Self, ScenarioError> {
        let (n, text) = BUILTIN.iter().find(|(n, _)| *n == name).ok_or_else(|| ScenarioError::UnknownBuiltin(name.into()))?;
        Self::parse(text, &format!("sim/scenarios/{n}.toml"))
    }

    /// Parses and checks scenario text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Self, ScenarioError> {
        let raw: RawScenario =
            toml::from_str(text).map_err(|e| ScenarioError::Syntax { origin: origin.into(), message: e.to_string().trim_end().to_owned() })?;
        let invalid = |what: String| ScenarioError::Invalid { origin: origin.into(), what };
        if raw.name.trim().is_empty() {
            return Err(invalid("`name` is empty".into()));
        }
        let p = &raw.person;
        let person_ok = [p.noise_deg, p.jitter_deg].iter().all(|v| v.is_finite() && (0.0..=30.0).contains(v))
            && p.rate_hz.is_finite()
            && (0.5..=60.0).contains(&p.rate_hz)
            && p.feet.iter().all(|v| v.is_finite())
            && (0.5..=2.5).contains(&p.eye_height)
            && (0.2..=1.2).contains(&p.arm_length);
        if !person_ok {
            return Err(invalid(
                "[person]: noise_deg and jitter_deg must be in 0..=30, rate_hz in 0.5..=60, eye_height in 0.5..=2.5 m, arm_length in 0.2..=1.2 m"
                    .into(),
            ));
        }
        let default_timeout = secs(origin, "defaults.timeout_s", raw.defaults.timeout_s, 3600.0)?;
        let quiet = secs(origin, "defaults.quiet_s", raw.defaults.quiet_s, 60.0)?;
        let scene = raw.scene.unwrap_or_default();
        scene.validate().map_err(|e| invalid(format!("[scene]: {e}")))?;
        let names = scene.names().map_err(|e| invalid(format!("[scene]: {e}")))?;
        let known = |what: &str, name: &str| -> Result<String, ScenarioError> {
            let key = name.trim().to_lowercase();
            if names.contains(&key) {
                return Ok(key);
            }
            let n = scene.objects.iter().zip(&names).filter(|(o, _)| o.class == key).count();
            match n {
                1 => Ok(key),
                0 => Err(invalid(format!("{what}: {name:?} is not on the table (objects: {})", names.join(", ")))),
                _ => Err(invalid(format!("{what}: {n} objects are a {name:?}; name one of them ({})", names.join(", ")))),
            }
        };

        let mut rules = Vec::new();
        for (i, r) in raw.rules.into_iter().enumerate() {
            let what = format!("rule {}", i + 1);
            if !r.name && !r.dont_know.is_empty() {
                return Err(invalid(format!("{what}: dont_know goes with name = true")));
            }
            let reply = match (r.say, r.confirm, r.name) {
                (Some(text), None, false) => {
                    check_say(origin, &what, &text)?;
                    Reply::Say(text)
                }
                (None, Some(o), false) => Reply::Confirm(known(&format!("{what}.confirm"), &o)?),
                (None, None, true) => Reply::Name {
                    dont_know: r.dont_know.iter().map(|o| known(&format!("{what}.dont_know"), o)).collect::<Result<_, _>>()?,
                },
                _ => return Err(invalid(format!("{what}: needs exactly one of say, confirm, name"))),
            };
            let all = phrases(origin, &format!("{what}.when"), r.when)?;
            let any = r.any.map(|a| phrases(origin, &format!("{what}.any"), a)).transpose()?.unwrap_or_default();
            let point = r.point.map(|o| known(&format!("{what}.point"), &o)).transpose()?;
            let moves = match (r.move_object, r.to) {
                (Some(o), Some(to)) => Some((known(&format!("{what}.move"), &o)?, on_table(origin, &format!("{what}.to"), to)?)),
                (None, None) => None,
                _ => return Err(invalid(format!("{what}: `move` and `to` go together"))),
            };
            rules.push(Rule { when: LineMatch { all, any }, reply, moves, point, max: r.max });
        }

        if raw.steps.is_empty() {
            return Err(invalid("no [[step]]: the person has nothing to do".into()));
        }
        let mut steps = Vec::new();
        for (i, s) in raw.steps.into_iter().enumerate() {
            let what = format!("step {}", i + 1);
            let actions = [
                s.say.is_some(),
                s.expect.is_some(),
                s.expect_each.is_some(),
                s.point.is_some(),
                s.point_between.is_some(),
                s.rest.is_some(),
                s.wait_s.is_some(),
                s.wait_quiet.is_some(),
                s.receive.is_some(),
                s.move_object.is_some(),
            ];
            let n = actions.iter().filter(|a| **a).count();
            if n != 1 {
                return Err(invalid(format!(
                    "{what}: needs exactly one of say, expect, expect_each, point, point_between, rest, wait_s, wait_quiet, receive, move (found {n})"
                )));
            }
            if s.to.is_some() != s.move_object.is_some() {
                return Err(invalid(format!("{what}: `move` and `to` go together")));
            }
            if s.any.is_some() && s.expect.is_none() {
                return Err(invalid(format!("{what}: `any` only goes with `expect`")));
            }
            let timeout = match s.timeout_s {
                Some(t) => secs(origin, &format!("{what}.timeout_s"), t, 3600.0)?,
                None => default_timeout,
            };
            let takes_timeout = s.expect.is_some() || s.expect_each.is_some() || s.wait_quiet.is_some() || s.receive.is_some();
            if s.timeout_s.is_some() && !takes_timeout {
                return Err(invalid(format!("{what}: `timeout_s` only goes with expect, expect_each, wait_quiet or receive")));
            }
            let step = if let Some(text) = s.say {
                check_say(origin, &what, &text)?;
                Step::Say { text }
            } else if let Some(e) = s.expect {
                let all = phrases(origin, &format!("{what}.expect"), e)?;
                let any = s.any.map(|a| phrases(origin, &format!("{what}.any"), a)).transpose()?.unwrap_or_default();
                Step::Expect { line: LineMatch { all, any }, timeout }
            } else if let Some(e) = s.expect_each {
                Step::ExpectEach { each: phrases(origin, &format!("{what}.expect_each"), e)?, timeout }
            } else if let Some(o) = s.point {
                Step::Point(PointTarget::Object(known(&format!("{what}.point"), &o)?))
            } else if let Some(v) = s.point_between {
                match v.as_slice() {
                    [a, b] => {
                        let (a, b) = (known(&format!("{what}.point_between"), a)?, known(&format!("{what}.point_between"), b)?);
                        if a == b {
                            return Err(invalid(format!("{what}.point_between: two different objects needed")));
                        }
                        Step::Point(PointTarget::Between(a, b))
                    }
                    _ => return Err(invalid(format!("{what}.point_between: give exactly two objects, got {}", v.len()))),
                }
            } else if let Some(r) = s.rest {
                if !r {
                    return Err(invalid(format!("{what}: `rest = false` does nothing; use rest = true")));
                }
                Step::Rest
            } else if let Some(w) = s.wait_s {
                Step::Wait(secs(origin, &format!("{what}.wait_s"), w, 3600.0)?)
            } else if let Some(q) = s.wait_quiet {
                Step::WaitQuiet { quiet: secs(origin, &format!("{what}.wait_quiet"), q, 600.0)?, timeout }
            } else if let Some(o) = s.receive {
                Step::Receive { object: known(&format!("{what}.receive"), &o)?, timeout }
            } else if let (Some(o), Some(to)) = (s.move_object, s.to) {
                Step::Move { object: known(&format!("{what}.move"), &o)?, to: on_table(origin, &format!("{what}.to"), to)? }
            } else {
                return Err(invalid(format!("{what}: no action")));
            };
            steps.push(step);
        }
        Ok(Scenario { name: raw.name, description: raw.description, person: raw.person, quiet, scene, robot: raw.robot, rules, steps })
    }

    /// The object the last `receive` step expects, for the demo's verdict.
    pub fn final_receive(&self) -> Option<&str> {
        self.steps.iter().rev().find_map(|s| match s {
            Step::Receive { object, .. } => Some(object.as_str()),
            _ => None,
        })
    }

    /// Classes the robot must learn in this scenario (novel classes named in `say` lines).
    pub fn novel_classes_mentioned(&self) -> Vec<&'static str> {
        let said: Vec<Vec<String>> = self.steps.iter().filter_map(|s| if let Step::Say { text } = s { Some(words(text)) } else { None }).collect();
        catalog::novel_classes().into_iter().filter(|c| said.iter().any(|w| contains_phrase(w, c.name))).map(|c| c.name).collect()
    }
}

/// What the robot said, as heard by the person, with the place a script step has read up to.
#[derive(Clone, Debug, Default)]
pub struct RobotLog {
    lines: Vec<String>,
    cursor: usize,
}

impl RobotLog {
    /// Records a robot line.
    pub fn push(&mut self, line: &str) {
        self.lines.push(line.to_owned());
    }

    /// Everything heard so far.
    pub fn lines(&self) -> &[String] {
        &self.lines
    }

    /// Forgets lines before now (the person just spoke).
    pub fn mark(&mut self) {
        self.cursor = self.lines.len();
    }

    /// The first unread line that matches; consumes it and everything before it.
    pub fn take_match(&mut self, m: &LineMatch) -> Option<String> {
        let i = self.lines[self.cursor..].iter().position(|l| m.matches(l))? + self.cursor;
        self.cursor = i + 1;
        Some(self.lines[i].clone())
    }

    /// Phrases of `each` not yet heard in an unread line.
    pub fn missing<'a>(&self, each: &'a [String]) -> Vec<&'a str> {
        let heard: Vec<Vec<String>> = self.lines[self.cursor..].iter().map(|l| words(l)).collect();
        each.iter().filter(|p| !heard.iter().any(|w| contains_phrase(w, p))).map(String::as_str).collect()
    }

    /// When every phrase of `each` was heard, consumes up to the last line needed.
    pub fn take_each(&mut self, each: &[String]) -> bool {
        let heard: Vec<Vec<String>> = self.lines[self.cursor..].iter().map(|l| words(l)).collect();
        let mut last = 0;
        for p in each {
            match heard.iter().position(|w| contains_phrase(w, p)) {
                Some(i) => last = last.max(i),
                None => return false,
            }
        }
        self.cursor += last + 1;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_scenarios_parse() {
        for (name, _) in BUILTIN {
            let s = Scenario::builtin(name).unwrap_or_else(|e| panic!("{name}: {e}"));
            assert_eq!(&s.name, name);
            assert!(!s.steps.is_empty());
            s.scene.build(None).unwrap_or_else(|e| panic!("{name} scene: {e}"));
        }
        let f = Scenario::builtin("fig1").expect("fig1");
        assert_eq!(f.final_receive(), Some("multimeter"));
        assert_eq!(f.novel_classes_mentioned(), ["multimeter"]);
        assert!(f.steps.contains(&Step::Point(PointTarget::Object("multimeter".into()))));
        // Asked to point again, the person points at the multimeter afresh and says it again.
        let again = f.rules.iter().find(|r| r.when.matches("Please point at it again and tell me what it is.")).expect("re-point rule");
        assert_eq!((again.point.as_deref(), &again.reply), (Some("multimeter"), &Reply::Say("this is a multimeter".into())));
        let mut bad = BUILTIN.iter().find(|(n, _)| *n == "fig1").map(|(_, t)| t.to_string()).expect("fig1 text");
        bad = bad.replace("point = \"multimeter\"\nsay = \"this is a multimeter\"\nmax = 2", "point = \"oscilloscope\"\nsay = \"this is a multimeter\"\nmax = 2");
        assert!(Scenario::parse(&bad, "bad.toml").is_err(), "a rule pointing at an object not on the table is refused");
        let a = Scenario::builtin("ambiguous").expect("ambiguous");
        assert!(a.steps.iter().any(|s| matches!(s, Step::Point(PointTarget::Between(..)))));
        assert!(!a.rules.is_empty());
        assert!(matches!(Scenario::builtin("nope"), Err(ScenarioError::UnknownBuiltin(_))));
    }

    #[test]
    fn a_minimal_file_parses_with_defaults() {
        let s = Scenario::parse(
            r#"
name = "mini"
[[step]]
say = "what do you see"
[[step]]
expect = "cup"
timeout_s = 5
[[step]]
point = "cup"
"#,
            "mini.toml",
        )
        .expect("parses");
        assert_eq!(s.scene, SceneSpec::default());
        assert_eq!(s.person, PersonSpec::default());
        assert_eq!(s.steps[0], Step::Say { text: "what do you see".into() });
        assert_eq!(
            s.steps[1],
            Step::Expect { line: LineMatch { all: vec!["cup".into()], any: vec![] }, timeout: Duration::from_secs(5) }
        );
        assert_eq!(s.quiet, Duration::from_millis(800));
    }

    fn err(text: &str) -> String {
        Scenario::parse(text, "bad.toml").expect_err("must be rejected").to_string()
    }

    #[test]
    fn bad_files_get_clear_errors() {
        let e = err("name = \"x\"\n[[step]]\nsay = \n");
        assert!(e.starts_with("scenario bad.toml:") && e.contains("line 3"), "{e}");
        let e = err("name = \"x\"\n[[step]]\nshout = \"hi\"\n");
        assert!(e.contains("unknown field") && e.contains("shout"), "{e}");
        let e = err("name = \"x\"\n[[step]]\nsay = \"hi\"\npoint = \"cup\"\n");
        assert!(e.contains("step 1") && e.contains("exactly one") && e.contains("found 2"), "{e}");
        let e = err("name = \"x\"\n[[step]]\npoint = \"unicorn\"\n");
        assert!(e.contains("step 1.point") && e.contains("not on the table") && e.contains("multimeter"), "{e}");
        let e = err("name = \"x\"\n[[step]]\nwait_s = -1\n");
        assert!(e.contains("wait_s"), "{e}");
        let e = err("name = \"x\"\n[[step]]\nsay = \"hi\"\ntimeout_s = 3\n");
        assert!(e.contains("timeout_s"), "{e}");
        let e = err("name = \"x\"\n[[step]]\nexpect = []\n");
        assert!(e.contains("at least one word"), "{e}");
        let e = err("name = \"x\"\n[[step]]\npoint_between = [\"cup\"]\n");
        assert!(e.contains("exactly two"), "{e}");
        let e = err("name = \"x\"\n");
        assert!(e.contains("no [[step]]"), "{e}");
        let e = err("name = \"x\"\n[scene]\n[[scene.objects]]\nclass = \"unicorn\"\n[[step]]\nrest = true\n");
        assert!(e.contains("[scene]") && e.contains("unicorn"), "{e}");
        let e = err("name = \"x\"\n[person]\nnoise_deg = 90\n[[step]]\nrest = true\n");
        assert!(e.contains("[person]"), "{e}");
        let e = err(
            "name = \"x\"\n[scene]\n[[scene.objects]]\nclass = \"cup\"\n[[scene.objects]]\nclass = \"cup\"\n[[step]]\nreceive = \"cup\"\n",
        );
        assert!(e.contains("2 objects") && e.contains("cup 1"), "{e}");
        let e = err("name = \"x\"\n[[rule]]\nwhen = \"mean\"\n[[step]]\nrest = true\n");
        assert!(e.contains("rule 1") && e.contains("say, confirm, name"), "{e}");
        let e = err("name = \"x\"\n[[rule]]\nwhen = \"mean\"\nsay = \"yes\"\nconfirm = \"cup\"\n[scene]\n[[scene.objects]]\nclass = \"cup\"\n[[step]]\nrest = true\n");
        assert!(e.contains("exactly one of say, confirm, name"), "{e}");
        let e = err("name = \"x\"\n[[rule]]\nwhen = \"mean\"\nconfirm = \"unicorn\"\n[[step]]\nrest = true\n");
        assert!(e.contains("rule 1.confirm") && e.contains("unicorn"), "{e}");
        let e = err("name = \"x\"\n[[rule]]\nwhen = \"what\"\nname = true\ndont_know = [\"unicorn\"]\n[[step]]\nrest = true\n");
        assert!(e.contains("rule 1.dont_know") && e.contains("unicorn"), "{e}");
        let e = err("name = \"x\"\n[[rule]]\nwhen = \"what\"\nsay = \"yes\"\ndont_know = [\"cup\"]\n[[step]]\nrest = true\n");
        assert!(e.contains("dont_know goes with name"), "{e}");
        let e = err("name = \"x\"\n[robot]\nasks = true\n[[step]]\nrest = true\n");
        assert!(e.contains("asks"), "{e}");
    }

    #[test]
    fn phrases_match_whole_words_regardless_of_case_and_punctuation() {
        let m = LineMatch { all: vec!["don't know".into(), "multimeter".into()], any: vec![] };
        assert!(m.matches("I DON\u{2019}T know what a multimeter is."));
        assert!(!m.matches("I know what a multimeter is"));
        let m = LineMatch { all: vec!["cup".into()], any: vec!["see".into(), "mean".into()] };
        assert!(m.matches("Did you mean the cup?"));
        assert!(!m.matches("This is a cup."));
        assert!(!m.matches("Did you mean the cupboard?"));
    }

    #[test]
    fn the_log_consumes_what_it_matched() {
        let mut log = RobotLog::default();
        log.push("hello");
        log.mark();
        let cup = LineMatch { all: vec!["cup".into()], any: vec![] };
        log.push("a cup");
        log.push("a book");
        log.push("another cup");
        assert_eq!(log.take_match(&cup).as_deref(), Some("a cup"));
        assert_eq!(log.take_match(&cup).as_deref(), Some("another cup"));
        assert_eq!(log.take_match(&cup), None, "both cups consumed; the book was skipped");
        let mut log = RobotLog::default();
        log.push("hello cup");
        log.mark();
        log.push("a book");
        let each = vec!["book".to_string(), "cup".to_string()];
        assert_eq!(log.missing(&each), ["cup"], "lines before the mark do not count");
        assert!(!log.take_each(&each));
        log.push("a cup");
        assert!(log.take_each(&each));
        assert_eq!(log.missing(&each).len(), 2);
    }
}
