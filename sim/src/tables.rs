//! Random tables for the teach-and-fetch benchmark (`hri bench tables`): 3-6 base objects and
//! one novel object at seeded random free spots and yaws, and the scenario the simulated
//! person plays on each (point, "this is a X", wait for "I learned X", "bring me the X").

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use serde::Serialize;

use crate::catalog;
use crate::transcript::{Entry, Outcome, Who};
use crate::scenario::{contains_phrase, words, Scenario};
use crate::scene::{footprint, SceneObject, SceneSpec};
use crate::SimError;

/// Fewest and most base objects on a random table.
pub const BASE_OBJECTS: (usize, usize) = (3, 6);

/// One random table: the scene, the novel class to teach, and a free spot near the robot
/// where the person moves the object when the robot asks for it closer.
#[derive(Clone, Debug, PartialEq)]
pub struct RandomTable {
    pub seed: u64,
    pub scene: SceneSpec,
    /// The novel class (also the object's scene name).
    pub novel: String,
    /// Where the novel object stands (x, y), metres.
    pub novel_at: [f64; 2],
    /// A free spot in easy reach for the `move` reply (the roomiest one when none is free), metres.
    pub closer: [f64; 2],
}

/// The seed of table `index` of a benchmark run with `seed`.
pub fn table_seed(seed: u64, index: usize) -> u64 {
    seed.wrapping_mul(1_000_003).wrapping_add(index as u64).wrapping_add(1)
}

/// Draws table `seed`: the classes, their count and the appearance come from the seed; the
/// spots and yaws from the scene's own seeded placement, so `hri demo --seed` rebuilds it.
pub fn random_table(seed: u64) -> Result<RandomTable, SimError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x7AB1_E5EE_D000_0001);
    let mut base = catalog::base_classes();
    base.shuffle(&mut rng);
    let n = rng.gen_range(BASE_OBJECTS.0..=BASE_OBJECTS.1);
    let novel = catalog::novel_classes();
    let novel = novel
        .choose(&mut rng)
        .ok_or_else(|| SimError::InvalidConfig("the catalog has no novel class".into()))?
        .name
        .to_owned();
    let mut objects: Vec<SceneObject> =
        base.iter().take(n).map(|c| SceneObject { class: c.name.into(), name: None, at: None, yaw_deg: None }).collect();
    // The novel object is placed at a random position in the list so it is not always placed last.
    let at = rng.gen_range(0..=objects.len());
    objects.insert(at, SceneObject { class: novel.clone(), name: None, at: None, yaw_deg: None });
    let scene = SceneSpec { seed, robot_base: true, objects };
    let built = scene.build(None)?;
    let idx = built.names.iter().position(|n| *n == novel).ok_or_else(|| SimError::InvalidConfig("novel object not built".into()))?;
    let c = built.world.objects[idx].center();
    let r_novel = footprint(&built.world.objects[idx].model);
    let others: Vec<_> = built.world.objects.iter().enumerate().filter(|(i, _)| *i != idx).map(|(_, o)| o).collect();
    // Clearance of a spot: the smallest gap between the object's footprint and another's.
    let clearance = |x: f64, y: f64| {
        others
            .iter()
            .map(|o| (o.pose.translation.x - x).hypot(o.pose.translation.y - y) - (r_novel + footprint(&o.model)))
            .fold(f64::INFINITY, f64::min)
    };
    // Nearest free spot to the middle of the easy-reach band (r 0.42-0.72 m, bearing +-50 deg);
    // where that band is full the object stays where it is.
    let mut best: Option<(f64, [f64; 2])> = None;
    let mut roomiest: Option<(f64, [f64; 2])> = None;
    for ri in 0..=12 {
        let r = 0.42 + 0.025 * f64::from(ri);
        for bi in -20..=20 {
            let b = f64::from(bi) * 2.5_f64.to_radians();
            let (x, y) = (r * b.cos(), r * b.sin());
            let gap = clearance(x, y);
            if roomiest.is_none_or(|(g0, _)| gap > g0) {
                roomiest = Some((gap, [x, y]));
            }
            if gap < 0.03 {
                continue;
            }
            let cost = (r - 0.55).abs() + 0.3 * b.abs();
            if best.is_none_or(|(c0, _)| cost < c0) {
                best = Some((cost, [x, y]));
            }
        }
    }
    // A crowded band: the spot with the most room (the person pushes things aside a little).
    let closer = best.or(roomiest).map(|(_, p)| p).unwrap_or([c.x, c.y]);
    Ok(RandomTable { seed, scene, novel, novel_at: [c.x, c.y], closer })
}

fn toml_str(s: &str) -> String {
    format!("{s:?}")
}

impl RandomTable {
    /// The teach-and-fetch scenario of this table, as a scenario file (TOML).
    pub fn scenario_toml(&self) -> String {
        let x = &self.novel;
        let q = toml_str(x);
        let this_is = toml_str(&format!("this is a {x}"));
        let bring = toml_str(&format!("bring me the {x}"));
        let mut t = String::new();
        t.push_str(&format!("name = {}\n", toml_str(&format!("table-{}", self.seed))));
        t.push_str(&format!(
            "description = {}\n\n",
            toml_str(&format!("random table {}: teach the {x} by pointing, then fetch it", self.seed))
        ));
        t.push_str("[defaults]\ntimeout_s = 30.0\nquiet_s = 0.8\n\n");
        t.push_str(&format!("[scene]\nseed = {}\nrobot_base = true\n", self.seed));
        for o in &self.scene.objects {
            t.push_str(&format!("[[scene.objects]]\nclass = {}\n", toml_str(&o.class)));
        }
        t.push_str(&format!(
            r#"
# The person answers the robot's questions by looking where the arm points.
[[rule]]
when = ["did you mean"]
confirm = {q}
max = 3
[[rule]]
when = ["or this"]
confirm = {q}
max = 3

# Asked to point again: a fresh gesture and the same words.
[[rule]]
when = ["point", "again"]
point = {q}
say = {this_is}
max = 3

# Asked to move the object closer: move it to a free spot in easy reach, point, say it again.
[[rule]]
when = ["move", "closer"]
move = {q}
to = [{cx:.3}, {cy:.3}]
point = {q}
say = {this_is}
max = 1

# A fetch that failed: ask again.
[[rule]]
when = ["ask me again to bring"]
say = {bring}
max = 2

[[step]]
point = {q}
[[step]]
wait_s = 1.0
[[step]]
say = {this_is}
[[step]]
expect = ["learned", {q}]
timeout_s = 150
[[step]]
rest = true
[[step]]
say = {bring}
[[step]]
receive = {q}
timeout_s = 120
"#,
            cx = self.closer[0],
            cy = self.closer[1],
        ));
        t
    }

    /// The scenario, parsed and checked.
    pub fn scenario(&self) -> Result<Scenario, crate::ScenarioError> {
        Scenario::parse(&self.scenario_toml(), &format!("table {}", self.seed))
    }
}

/// What one teach-and-fetch dialogue cost and how it ended, from its transcript.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct DialogueMetrics {
    /// Seconds from the person's first "this is a X" to the robot's "I learned X".
    pub time_to_learn_s: Option<f64>,
    /// Lines the person said (script steps and replies).
    pub person_turns: usize,
    /// Lines the robot said.
    pub robot_lines: usize,
    /// Robot lines that report a failure (the first one is the likely cause of a failed table).
    pub failures: Vec<String>,
    /// The person moved the object when asked.
    pub moved: bool,
    /// The robot said it could see the object only from part of the way around.
    pub partial_collection: bool,
    /// The robot fetched the object from where it was taught, not by its new label.
    pub fetched_by_memory: bool,
}

/// Words that make a robot line a failure report.
const FAILURE_WORDS: &[&str] =
    &["cannot", "could not", "don't see", "can't see", "stopped", "did not", "took too long", "didn't understand", "lost sight"];

/// Reads the transcript of a teach-and-fetch dialogue about `novel`.
pub fn dialogue_metrics(transcript: &[Entry], novel: &str) -> DialogueMetrics {
    let mut m = DialogueMetrics::default();
    let this_is = format!("this is a {novel}");
    let mut taught_at = None;
    for e in transcript {
        let w = words(&e.text);
        match e.who {
            Who::Person => {
                m.person_turns += 1;
                if taught_at.is_none() && contains_phrase(&w, &this_is) {
                    taught_at = Some(e.t_s);
                }
            }
            Who::Robot => {
                m.robot_lines += 1;
                if m.time_to_learn_s.is_none() && contains_phrase(&w, "learned") && contains_phrase(&w, novel) {
                    m.time_to_learn_s = taught_at.map(|t| e.t_s - t);
                }
                if contains_phrase(&w, "only see") {
                    m.partial_collection = true;
                }
                if contains_phrase(&w, "from where you showed it") {
                    m.fetched_by_memory = true;
                }
                if FAILURE_WORDS.iter().any(|f| contains_phrase(&w, f)) && !contains_phrase(&w, "still") {
                    m.failures.push(e.text.clone());
                }
            }
            Who::Gesture if e.text.starts_with("moves the") => m.moved = true,
            _ => {}
        }
    }
    m
}

/// The cause of a failed table in a few words: the robot's first failure report, else the
/// script step that failed.
pub fn failure_cause(metrics: &DialogueMetrics, outcome: &Outcome) -> Option<String> {
    let Outcome::Failed { what, reason, .. } = outcome else { return None };
    if reason.starts_with("was handed") {
        return Some(format!("wrong object: {reason}"));
    }
    match metrics.failures.first() {
        Some(line) => Some(format!("{line} (then: {what}: {reason})")),
        None => Some(format!("{what}: {reason}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn e(t_s: f64, who: Who, text: &str) -> Entry {
        Entry { t_s, who, text: text.into() }
    }

    #[test]
    fn metrics_read_time_to_learn_turns_and_the_first_failure() {
        let t = vec![
            e(1.0, Who::Gesture, "points at the glue gun (1.2 deg off its centre)"),
            e(2.0, Who::Person, "this is a glue gun"),
            e(3.0, Who::Robot, "I cannot look around the glue gun from here: no arc. Please move it closer to me and tell me what it is."),
            e(4.0, Who::Gesture, "moves the glue gun to (0.55, 0.00)"),
            e(5.0, Who::Person, "this is a glue gun (reply)"),
            e(6.0, Who::Robot, "I can only see the glue gun from one side, so I will learn it from 9 views."),
            e(9.5, Who::Robot, "Still learning the glue gun."),
            e(10.0, Who::Robot, "I learned glue gun."),
            e(11.0, Who::Person, "bring me the glue gun"),
            e(13.0, Who::Robot, "I will bring you the glue gun from where you showed it to me."),
        ];
        let m = dialogue_metrics(&t, "glue gun");
        assert_eq!(m.time_to_learn_s, Some(8.0));
        assert_eq!(m.person_turns, 3);
        assert_eq!(m.robot_lines, 5);
        assert!(m.moved && m.partial_collection && m.fetched_by_memory);
        assert_eq!(m.failures.len(), 1, "{:?}", m.failures);
        let failed = Outcome::Failed { step: 6, what: "receive the glue gun".into(), reason: "nothing handed over within 120 s".into(), elapsed_s: 140.0 };
        let cause = failure_cause(&m, &failed).expect("a cause");
        assert!(cause.starts_with("I cannot look around"), "{cause}");
        assert_eq!(failure_cause(&m, &Outcome::Passed { elapsed_s: 1.0 }), None);
        let wrong = Outcome::Failed { step: 6, what: "receive".into(), reason: "was handed the clock (clock), not the glue gun".into(), elapsed_s: 1.0 };
        assert!(failure_cause(&m, &wrong).expect("cause").starts_with("wrong object"));
    }

    #[test]
    fn random_tables_are_seeded_varied_and_their_scenarios_parse() {
        let a = random_table(table_seed(1, 0)).expect("table");
        assert_eq!(a, random_table(table_seed(1, 0)).expect("table"), "same seed, same table");
        let mut novels = std::collections::BTreeSet::new();
        for i in 0..40 {
            let t = random_table(table_seed(1, i)).expect("table");
            let n_base = t.scene.objects.len() - 1;
            assert!((BASE_OBJECTS.0..=BASE_OBJECTS.1).contains(&n_base), "{n_base}");
            assert_eq!(t.scene.objects.iter().filter(|o| catalog::class_by_name(&o.class).is_some_and(|c| c.novel)).count(), 1);
            novels.insert(t.novel.clone());
            let s = t.scenario().unwrap_or_else(|e| panic!("table {i}: {e}\n{}", t.scenario_toml()));
            assert_eq!(s.final_receive(), Some(t.novel.as_str()));
            let r = t.closer[0].hypot(t.closer[1]);
            assert!((0.41..=0.73).contains(&r), "closer spot at {r} m");
        }
        assert!(novels.len() >= 6, "only {novels:?} in 40 tables");
    }
}
