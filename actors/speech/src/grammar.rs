//! The JSGF grammar of the dialogue: the fixed command set of the intents plus a `<label>`
//! rule with the current class labels, regenerated whenever the labels change.

use std::collections::BTreeSet;

use hri_protocol::validate::check_label;

/// Grammar name in the JSGF header.
pub const GRAMMAR_NAME: &str = "hri";

/// The command rules; `<label>` is appended by [`jsgf`]. Every word here is in cmudict.
const COMMANDS: &str = r#"
<spoken> = [<wake>] [<polite>] <command> [<polite>];
<wake> = robot | hey robot | okay robot;
<polite> = please | could you | can you | would you | could you please | can you please | thank you;
<command> = <bring> | <see> | <this> | <wrong> | <yes> | <no> | <stop> | <help> | <forget> | <undo>;
<bring> = (bring | give | fetch | get | hand) [me] [<det>] <label> [here | to me]
        | pick up [<det>] <label>;
<see> = what do you see | what can you see | what is on the table | tell me what you see;
<this> = (this | that | it) is [called] [<det>] <label> | this one is [<det>] <label>;
<wrong> = wrong | that is wrong | this is wrong | that is not right | no that is wrong | that is incorrect;
<yes> = yes | yeah | correct | that is right | yes please;
<no> = no | nope | no thanks;
<stop> = stop | stop moving | halt | stop it;
<help> = help | help me | what can you do;
<forget> = forget [about] [<det>] <label>;
<undo> = undo | undo that | undo the last lesson | take that back;
<det> = the | a | an | my | this | that;
"#;

/// Words of the command rules (not the labels), for checking the dictionary has them.
pub fn command_words() -> BTreeSet<&'static str> {
    COMMANDS
        .split(|c: char| c.is_whitespace() || "|()[];=".contains(c))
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
    let label_rule = if labels.is_empty() {
        "<VOID>".to_owned()
    } else {
        labels.iter().map(|l| label_words(l).join(" ")).collect::<Vec<_>>().join(" | ")
    };
    format!("#JSGF V1.0;\ngrammar {GRAMMAR_NAME};\npublic <utterance> = <spoken>;\n{COMMANDS}<label> = {label_rule};\n")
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
    }
}
