//! The JSGF grammar of the dialogue: the fixed command set of the intents plus a `<label>`
//! rule with the current class labels, regenerated whenever the labels change.

use std::collections::BTreeSet;

use hri_protocol::validate::check_label;
use hri_protocol::Intent;

/// Grammar name in the JSGF header.
pub const GRAMMAR_NAME: &str = "hri";

/// The frame of every sentence: wake words and politeness around one command.
const FRAME: &str = r#"
<spoken> = [<wake>] [<polite>] <command> [<polite>];
<wake> = robot | hey robot | okay robot;
<polite> = please | could you | can you | would you | could you please | can you please | thank you;
<det> = the | a | an | my | this | that;
"#;

/// The command rules, one per intent kind, by name; `<label>` is appended by [`jsgf`]. Every
/// word here is in cmudict.
const RULES: &[(&str, &str)] = &[
    ("bring", "(bring | give | fetch | get | hand) [me] [<det>] <label> [here | to me] | pick up [<det>] <label>"),
    ("see", "what do you see | what can you see | (what is | what's) on the table | tell me what you see"),
    ("this", "(this | that | it) is [called] [<det>] <label> | (that's | it's) [called] [<det>] <label> | this one is [<det>] <label>"),
    (
        "wrong",
        "wrong | (that is | that's | this is) wrong | (that is | that's) not right | no (that is | that's) wrong | (that is | that's) incorrect",
    ),
    ("yes", "yes | yeah | correct | (that is | that's) right | yes please"),
    ("no", "no | nope | no thanks"),
    ("instead", "no [<det>] <label> | no i said [<det>] <label> | i said [<det>] <label> | i meant [<det>] <label>"),
    ("stop", "stop | stop moving | halt | stop it"),
    ("help", "help | help me | what can you do"),
    ("forget", "forget [about] [<det>] <label>"),
    ("undo", "undo | undo that | undo the last lesson | take that back"),
    ("name", "(a | an | the) <label>"),
    ("dontknow", "i don't know | i do not know | no idea | i have no idea | (i'm | i am) not sure"),
];

/// The grammar rule whose sentences parse to `intent`, with the label they carry; `None` for
/// what the grammar cannot say (`NotUnderstood`).
pub fn rule_of(intent: &Intent) -> Option<(&'static str, Option<&str>)> {
    Some(match intent {
        Intent::Bring { label } => ("bring", Some(label.as_str())),
        Intent::WhatDoYouSee => ("see", None),
        Intent::ThisIs { label } => ("this", Some(label.as_str())),
        Intent::Wrong => ("wrong", None),
        Intent::Yes => ("yes", None),
        Intent::No => ("no", None),
        Intent::Instead { label } => ("instead", Some(label.as_str())),
        Intent::Stop => ("stop", None),
        Intent::Help => ("help", None),
        Intent::Forget { label } => ("forget", Some(label.as_str())),
        Intent::Undo => ("undo", None),
        Intent::Name { label } => ("name", Some(label.as_str())),
        Intent::DontKnow => ("dontknow", None),
        Intent::NotUnderstood { .. } => return None,
    })
}

fn label_rule(labels: &[&String]) -> String {
    if labels.is_empty() {
        "<VOID>".to_owned()
    } else {
        labels.iter().map(|l| label_words(l).join(" ")).collect::<Vec<_>>().join(" | ")
    }
}

fn grammar(rules: &[(String, String)], labels: &[&String], extra: &str) -> String {
    let names = rules.iter().map(|(n, _)| format!("<{n}>")).collect::<Vec<_>>().join(" | ");
    let defs: String = rules.iter().map(|(n, b)| format!("<{n}> = {b};\n")).collect();
    format!(
        "#JSGF V1.0;\ngrammar {GRAMMAR_NAME};\npublic <utterance> = <spoken>;\n{FRAME}<command> = {names};\n{defs}<label> = {};\n{extra}",
        label_rule(labels)
    )
}

/// Words of the command rules (not the labels), for checking the dictionary has them.
pub fn command_words() -> BTreeSet<&'static str> {
    std::iter::once(FRAME)
        .chain(RULES.iter().map(|(_, body)| *body))
        .flat_map(|text| text.split(|c: char| c.is_whitespace() || "|()[];=".contains(c)))
        .filter(|w| !w.is_empty() && !w.starts_with('<') && !w.starts_with('/') && *w != "public")
        .collect()
}

/// The words of a label as grammar tokens ("rubik's cube" -> ["rubik's", "cube"]).
pub fn label_words(label: &str) -> Vec<&str> {
    label.split(' ').filter(|w| !w.is_empty()).collect()
}

/// Labels that can stand in the grammar: valid protocol labels, deduplicated, sorted;
/// the others are returned second, with why.
pub fn usable_labels<'a>(labels: impl IntoIterator<Item = &'a str>) -> (Vec<String>, Vec<(String, String)>) {
    let mut ok = BTreeSet::new();
    let mut bad = Vec::new();
    for l in labels {
        match check_label("label", l) {
            Ok(()) if l.chars().any(|c| c.is_ascii_alphabetic()) => {
                ok.insert(l.to_owned());
            }
            Ok(()) => bad.push((l.to_owned(), "no letters to pronounce".to_owned())),
            Err(e) => bad.push((l.to_owned(), e.to_string())),
        }
    }
    (ok.into_iter().collect(), bad)
}

/// Prefix of the garbage words: one per model phone, so the reference grammar of
/// [`garbage_jsgf`] is a free phone loop against which the command path is scored.
pub const GARBAGE_PREFIX: &str = "gbg_";

/// The garbage word for a phone (`AH` -> `gbg_ah`).
pub fn garbage_word(phone: &str) -> String {
    format!("{GARBAGE_PREFIX}{}", phone.to_ascii_lowercase())
}

/// Whether a recognised word is one of the garbage loop's.
pub fn is_garbage(word: &str) -> bool {
    word.starts_with(GARBAGE_PREFIX)
}

/// The JSGF text for `labels` (already checked by [`usable_labels`]). With no labels the
/// `<label>` rule is `<VOID>`, so bring/this-is cannot match but the other commands still do.
pub fn jsgf(labels: &[String]) -> String {
    let rules: Vec<(String, String)> = RULES.iter().map(|(n, b)| ((*n).to_owned(), (*b).to_owned())).collect();
    grammar(&rules, &labels.iter().collect::<Vec<_>>(), "")
}

/// The grammar of every sentence whose intent differs from `heard`: its rule is left out, or
/// keeps only the other labels. Its best path over the same audio is the runner-up whose score
/// gap to the best path says how sure the recognition is; `None` when nothing else remains.
pub fn runner_up_jsgf(labels: &[String], heard: &Intent) -> Option<String> {
    let (rule, label) = rule_of(heard)?;
    let others: Vec<&String> = labels.iter().filter(|l| Some(l.as_str()) != label).collect();
    let mut rules = Vec::new();
    for (name, body) in RULES {
        if *name != rule {
            rules.push(((*name).to_owned(), (*body).to_owned()));
        } else if label.is_some() && !others.is_empty() {
            rules.push(((*name).to_owned(), body.replace("<label>", "<other>")));
        }
    }
    if rules.is_empty() {
        return None;
    }
    let extra = if rules.iter().any(|(_, b)| b.contains("<other>")) { format!("<other> = {};\n", label_rule(&others)) } else { String::new() };
    Some(grammar(&rules, &labels.iter().collect::<Vec<_>>(), &extra))
}

/// The reference grammar: any sequence of garbage words, i.e. free phones.
pub fn garbage_jsgf(garbage: &[String]) -> String {
    format!("#JSGF V1.0;\ngrammar garbage;\npublic <noise> = <g>+;\n<g> = {};\n", garbage.join(" | "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grammar_lists_each_label_once_in_order() {
        let (labels, bad) = usable_labels(["cup", "rubik's cube", "cell phone", "cup", "Bad Label", "__background__"]);
        assert_eq!(labels, ["cell phone", "cup", "rubik's cube"]);
        assert_eq!(bad.len(), 2);
        let g = jsgf(&labels);
        assert!(g.starts_with("#JSGF V1.0;\ngrammar hri;"));
        assert!(g.contains("<label> = cell phone | cup | rubik's cube;"), "{g}");
    }

    #[test]
    fn empty_label_set_gives_void() {
        assert!(jsgf(&[]).contains("<label> = <VOID>;"));
        let g = garbage_jsgf(&[garbage_word("AA"), garbage_word("ZH")]);
        assert!(g.contains("<noise> = <g>+;") && g.contains("<g> = gbg_aa | gbg_zh;"), "{g}");
        assert!(is_garbage("gbg_aa") && !is_garbage("garbage"));
    }

    #[test]
    fn command_words_are_plain_tokens() {
        let w = command_words();
        for must in ["bring", "see", "wrong", "stop", "help", "robot", "please"] {
            assert!(w.contains(must), "{must}");
        }
        assert!(w.iter().all(|t| t.chars().all(|c| c.is_ascii_lowercase() || c == '\'')), "{w:?}");
        // Contractions are words of their own: "it's a cup" is not "get the cup".
        assert!(w.contains("it's") && w.contains("that's"), "{w:?}");
    }

    #[test]
    fn runner_up_grammar_leaves_out_what_was_heard() {
        let labels: Vec<String> = ["cell phone", "cup"].map(String::from).to_vec();
        let ru = runner_up_jsgf(&labels, &Intent::Bring { label: "cup".into() }).expect("a runner-up");
        assert!(ru.contains("<bring> = (bring | give | fetch | get | hand) [me] [<det>] <other>"), "{ru}");
        assert!(ru.contains("<other> = cell phone;") && ru.contains("<label> = cell phone | cup;"), "{ru}");
        assert!(ru.contains("<this> = (this | that | it) is [called] [<det>] <label>"), "other rules keep every label: {ru}");
        let ru = runner_up_jsgf(&labels, &Intent::Yes).expect("a runner-up");
        assert!(!ru.contains("<yes>") && ru.contains("<no>") && !ru.contains("<other>"), "{ru}");
        let one = vec!["cup".to_owned()];
        let ru = runner_up_jsgf(&one, &Intent::Forget { label: "cup".into() }).expect("a runner-up");
        assert!(!ru.contains("<forget>") && ru.contains("<command> = <bring> | <see>"), "{ru}");
        assert_eq!(runner_up_jsgf(&labels, &Intent::NotUnderstood { text: "x".into() }), None);
        let full = jsgf(&labels);
        for (name, _) in RULES {
            assert!(full.contains(&format!("<{name}> = ")), "{name}");
        }
    }
}
