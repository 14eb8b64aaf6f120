//! Text to [`Intent`], the same for typed and recognised text: lower-cased, punctuation and
//! contractions normalised, wake words, politeness and articles stripped, then matched
//! against the command patterns; anything else is `NotUnderstood` with the text.

use hri_protocol::validate::{check_label, MAX_TEXT_LEN};
use hri_protocol::Intent;

const WAKE: &[&[&str]] = &[&["hey", "robot"], &["okay", "robot"], &["ok", "robot"], &["robot"]];
const POLITE_LEAD: &[&[&str]] = &[
    &["could", "you", "please"],
    &["can", "you", "please"],
    &["would", "you", "please"],
    &["will", "you", "please"],
    &["could", "you"],
    &["can", "you"],
    &["would", "you"],
    &["will", "you"],
    &["please"],
    &["kindly"],
    &["now"],
    &["so"],
    &["and"],
];
const POLITE_TAIL: &[&[&str]] = &[&["thank", "you"], &["thanks"], &["please"], &["now"], &["for", "me"], &["robot"]];
const DETERMINERS: &[&str] = &["the", "a", "an", "my", "this", "that", "some", "one"];
const BRING_VERBS: &[&str] = &["bring", "give", "fetch", "get", "hand", "pass"];
const BRING_TAIL: &[&[&str]] = &[&["over", "here"], &["to", "me"], &["here"], &["over"]];

/// Lower-cases, turns punctuation other than `'` and `-` inside words into spaces, expands
/// the contractions the patterns need, and splits into tokens.
pub fn normalise(text: &str) -> Vec<String> {
    let lowered: String = text
        .chars()
        .map(|c| {
            let c = c.to_ascii_lowercase();
            if c.is_ascii_alphanumeric() || c == '\'' || c == '-' {
                c
            } else if c == '\u{2019}' {
                '\''
            } else {
                ' '
            }
        })
        .collect();
    let mut out = Vec::new();
    for tok in lowered.split_whitespace() {
        let tok = tok.trim_matches(|c| c == '\'' || c == '-');
        if tok.is_empty() {
            continue;
        }
        let expanded: &[&str] = match tok {
            "that's" => &["that", "is"],
            "it's" => &["it", "is"],
            "what's" => &["what", "is"],
            "this's" => &["this", "is"],
            "isn't" => &["is", "not"],
            "that'll" => &["that", "will"],
            "don't" => &["do", "not"],
            "i'm" => &["i", "am"],
            "what're" => &["what", "are"],
            "gimme" => &["give", "me"],
            _ => {
                out.push(tok.to_owned());
                continue;
            }
        };
        out.extend(expanded.iter().map(|s| (*s).to_owned()));
    }
    out
}

fn strip_prefix<'a>(toks: &'a [String], phrases: &[&[&str]]) -> Option<&'a [String]> {
    phrases.iter().find(|p| toks.len() >= p.len() && toks.iter().zip(p.iter()).all(|(a, b)| a == b)).map(|p| &toks[p.len()..])
}

fn strip_suffix<'a>(toks: &'a [String], phrases: &[&[&str]]) -> Option<&'a [String]> {
    phrases
        .iter()
        .find(|p| toks.len() >= p.len() && toks[toks.len() - p.len()..].iter().zip(p.iter()).all(|(a, b)| a == b))
        .map(|p| &toks[..toks.len() - p.len()])
}

/// Removes wake words and politeness from both ends until none is left.
fn core(mut toks: &[String]) -> &[String] {
    loop {
        let before = toks.len();
        if let Some(rest) = strip_prefix(toks, WAKE).or_else(|| strip_prefix(toks, POLITE_LEAD)) {
            toks = rest;
        }
        if let Some(rest) = strip_suffix(toks, POLITE_TAIL) {
            toks = rest;
        }
        if toks.len() == before {
            return toks;
        }
    }
}

fn is(toks: &[String], words: &[&str]) -> bool {
    toks.len() == words.len() && toks.iter().zip(words).all(|(a, b)| a == b)
}

fn starts(toks: &[String], words: &[&str]) -> bool {
    toks.len() >= words.len() && toks.iter().zip(words).all(|(a, b)| a == b)
}

/// A label from the tokens after a verb: determiners dropped, valid per the protocol.
fn label_of(toks: &[String]) -> Option<String> {
    let mut toks = toks;
    while let Some((first, rest)) = toks.split_first() {
        if DETERMINERS.contains(&first.as_str()) && !rest.is_empty() {
            toks = rest;
        } else {
            break;
        }
    }
    // A determiner alone ("bring me the", "forget the") names nothing.
    if toks.len() == 1 && DETERMINERS.contains(&toks[0].as_str()) {
        return None;
    }
    let label = toks.join(" ");
    check_label("label", &label).ok().map(|()| label)
}

fn parse_core(t: &[String]) -> Option<Intent> {
    let words = |w: &[&str]| is(t, w);
    if t.is_empty() {
        return None;
    }
    // Stop wins over everything, wherever the sentence starts.
    if matches!(t[0].as_str(), "stop" | "halt" | "freeze") || words(&["wait"]) || words(&["cancel"]) {
        return Some(Intent::Stop);
    }
    if words(&["help"]) || words(&["help", "me"]) || words(&["what", "can", "you", "do"]) || words(&["how", "does", "this", "work"]) {
        return Some(Intent::Help);
    }
    // Before the "no ..." corrections: "no idea" is no object's name.
    let dont_know = [
        &["i", "do", "not", "know"][..],
        &["do", "not", "know"],
        &["i", "do", "not", "know", "what", "it", "is"],
        &["no", "idea"],
        &["i", "have", "no", "idea"],
        &["i", "am", "not", "sure"],
        &["not", "sure"],
        &["dunno"],
    ];
    if dont_know.iter().any(|d| words(d)) {
        return Some(Intent::DontKnow);
    }
    if starts(t, &["forget"]) {
        let rest = strip_prefix(&t[1..], &[&["about"]]).unwrap_or(&t[1..]);
        return label_of(rest).map(|label| Intent::Forget { label });
    }
    if words(&["undo"]) || words(&["undo", "that"]) || words(&["undo", "it"]) || words(&["undo", "the", "last", "lesson"]) || words(&["take", "that", "back"]) {
        return Some(Intent::Undo);
    }
    let see = [
        &["what", "do", "you", "see"][..],
        &["what", "can", "you", "see"],
        &["what", "is", "on", "the", "table"],
        &["what", "is", "there"],
        &["what", "are", "you", "seeing"],
        &["tell", "me", "what", "you", "see"],
        &["what", "objects", "do", "you", "see"],
        &["what", "do", "you", "see", "on", "the", "table"],
    ];
    if see.iter().any(|s| words(s)) {
        return Some(Intent::WhatDoYouSee);
    }
    let wrong_words = ["wrong", "incorrect"];
    if t.iter().any(|w| wrong_words.contains(&w.as_str()))
        || t.windows(2).any(|w| is(w, &["not", "right"]) || is(w, &["not", "correct"]))
        || starts(t, &["that", "is", "not"])
        || starts(t, &["this", "is", "not"])
        || starts(t, &["it", "is", "not"])
    {
        return Some(Intent::Wrong);
    }
    let yes = [
        &["yes"][..],
        &["yeah"],
        &["yep"],
        &["correct"],
        &["right"],
        &["sure"],
        &["okay"],
        &["ok"],
        &["that", "is", "right"],
        &["that", "is", "correct"],
        &["yes", "that", "is", "right"],
        &["yes", "that", "is", "correct"],
        &["yes", "please"],
        &["exactly"],
    ];
    if yes.iter().any(|y| words(y)) {
        return Some(Intent::Yes);
    }
    if words(&["no"]) || words(&["nope"]) || words(&["no", "thanks"]) || words(&["no", "thank", "you"]) {
        return Some(Intent::No);
    }
    // "no, this is a multimeter": the correction after the "no" counts; "no, the scissors"
    // names the object meant instead.
    if t[0] == "no" && t.len() > 1 {
        let rest = core(&t[1..]);
        let rest = strip_prefix(rest, &[&["i", "said"], &["i", "meant"]]).unwrap_or(rest);
        return match parse_core(rest) {
            Some(Intent::Name { label }) => Some(Intent::Instead { label }),
            Some(i) => Some(i),
            None => instead(rest),
        };
    }
    if let Some(rest) = strip_prefix(t, &[&["i", "said"], &["i", "meant"]]) {
        return instead(rest);
    }
    for lead in [&["this", "is", "called"][..], &["this", "is"], &["that", "is"], &["it", "is"], &["this", "one", "is"], &["that", "one", "is"], &["here", "is"], &["this", "object", "is"], &["call", "it"], &["it", "is", "called"]] {
        if starts(t, lead) {
            return label_of(&t[lead.len()..]).map(|label| Intent::ThisIs { label });
        }
    }
    let bring_rest = if BRING_VERBS.contains(&t[0].as_str()) {
        let rest = &t[1..];
        Some(strip_prefix(rest, &[&["me"], &["us"]]).unwrap_or(rest))
    } else if starts(t, &["pick", "up"]) || starts(t, &["i", "need"]) || starts(t, &["i", "want"]) {
        Some(&t[2..])
    } else {
        None
    };
    if let Some(rest) = bring_rest {
        let rest = strip_suffix(rest, BRING_TAIL).unwrap_or(rest);
        return label_of(rest).map(|label| Intent::Bring { label });
    }
    name(t)
}

/// "a multimeter", "the rubik's cube": an article and a name of at most two words (a longer
/// phrase after an article is a sentence, not a name).
fn name(t: &[String]) -> Option<Intent> {
    let (first, rest) = t.split_first()?;
    if !matches!(first.as_str(), "a" | "an" | "the") || !(1..=2).contains(&rest.len()) {
        return None;
    }
    label_of(rest).map(|label| Intent::Name { label })
}

/// "the scissors" after "no" or "I said": a label with a determiner, or of at most two words.
fn instead(rest: &[String]) -> Option<Intent> {
    let named = rest.first().is_some_and(|w| DETERMINERS.contains(&w.as_str())) || (1..=2).contains(&rest.len());
    if !named {
        return None;
    }
    label_of(rest).map(|label| Intent::Instead { label })
}

/// The intent of `text`; `NotUnderstood` keeps the text (trimmed to the protocol's limit).
pub fn parse(text: &str) -> Intent {
    let toks = normalise(text);
    parse_core(core(&toks)).unwrap_or_else(|| Intent::NotUnderstood { text: clean_text(text) })
}

/// `text` without control characters and within the protocol's length limit.
pub fn clean_text(text: &str) -> String {
    text.chars().map(|c| if c.is_control() { ' ' } else { c }).take(MAX_TEXT_LEN).collect::<String>().trim().to_owned()
}

#[cfg(test)]
mod tests {
    use super::*;
    use hri_protocol::Validate;

    fn bring(l: &str) -> Intent {
        Intent::Bring { label: l.into() }
    }
    fn this(l: &str) -> Intent {
        Intent::ThisIs { label: l.into() }
    }

    #[test]
    fn commands_with_articles_and_politeness() {
        let cases = [
            ("bring me the multimeter", bring("multimeter")),
            ("Could you bring me the cell phone, please?", bring("cell phone")),
            ("robot, bring me the cup", bring("cup")),
            ("hey robot can you please give me a rubik's cube", bring("rubik's cube")),
            ("Fetch the screwdriver to me thanks", bring("screwdriver")),
            ("pick up the t-shirt", bring("t-shirt")),
            ("What do you see?", Intent::WhatDoYouSee),
            ("robot what can you see", Intent::WhatDoYouSee),
            ("This is a multimeter.", this("multimeter")),
            ("that's a rubik's cube", this("rubik's cube")),
            ("It\u{2019}s an apple", this("apple")),
            ("this is called a cell phone", this("cell phone")),
            ("no, this is a multimeter", this("multimeter")),
            ("that is wrong", Intent::Wrong),
            ("No that's not right", Intent::Wrong),
            ("this is not a cup", Intent::Wrong),
            ("wrong", Intent::Wrong),
            ("yes", Intent::Yes),
            ("Yes, that's right", Intent::Yes),
            ("no", Intent::No),
            ("no thank you", Intent::No),
            ("STOP!", Intent::Stop),
            ("please stop moving", Intent::Stop),
            ("help", Intent::Help),
            ("what can you do", Intent::Help),
            ("forget the multimeter", Intent::Forget { label: "multimeter".into() }),
            ("robot, please forget about the rubik's cube", Intent::Forget { label: "rubik's cube".into() }),
            ("undo", Intent::Undo),
            ("undo that, please", Intent::Undo),
            ("take that back", Intent::Undo),
            ("no, the scissors", Intent::Instead { label: "scissors".into() }),
            ("No, I said the cell phone", Intent::Instead { label: "cell phone".into() }),
            ("I meant the cup", Intent::Instead { label: "cup".into() }),
            ("no scissors", Intent::Instead { label: "scissors".into() }),
            ("a multimeter", Intent::Name { label: "multimeter".into() }),
            ("The rubik's cube.", Intent::Name { label: "rubik's cube".into() }),
            ("an apple, robot", Intent::Name { label: "apple".into() }),
            ("I don't know", Intent::DontKnow),
            ("no idea", Intent::DontKnow),
            ("I'm not sure", Intent::DontKnow),
        ];
        for (text, want) in cases {
            assert_eq!(parse(text), want, "{text:?}");
        }
    }

    #[test]
    fn everything_else_is_not_understood_with_its_text() {
        for text in ["", "   ", "the weather is nice", "bring me", "this is", "forget", "forget the", "bring me the", "this is a", "bring me the 99", "blorp fnargle", "$$$ !!!", "no the", "i said", "no I am not sure about it", "the weather is nice today", "a", "the the"] {
            let got = parse(text);
            assert!(matches!(&got, Intent::NotUnderstood { .. }), "{text:?} -> {got:?}");
            assert!(got.validate().is_ok(), "{text:?}");
        }
        assert_eq!(parse("blorp"), Intent::NotUnderstood { text: "blorp".into() });
    }

    #[test]
    fn hostile_text_never_panics_and_stays_valid() {
        let long = "bring me the ".to_owned() + &"x".repeat(5000);
        for text in [long.as_str(), "\u{0}\u{7}bring", "'''", "- - -", "🤖 bring me the cup", "no no no no"] {
            assert!(parse(text).validate().is_ok(), "{text:?}");
        }
        assert!(matches!(parse(&long), Intent::NotUnderstood { .. }));
        assert_eq!(parse("🤖 bring me the cup"), bring("cup"));
    }

    #[test]
    fn normalise_keeps_label_apostrophes_and_expands_contractions() {
        assert_eq!(normalise("That's Rubik's cube."), ["that", "is", "rubik's", "cube"]);
        assert_eq!(normalise("'quoted' t-shirt"), ["quoted", "t-shirt"]);
    }
}
