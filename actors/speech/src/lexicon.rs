//! Pronunciations for words the dictionary lacks: Festival's lexicon and letter-to-sound
//! rules (`lex.lookup`) first, espeak-ng's phoneme output as the fallback, both mapped to the
//! CMU (ARPAbet) phone set of the PocketSphinx en-us model.

use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};

use serde::{Deserialize, Serialize};

use crate::SpeechError;

/// The 39 phones of the en-us acoustic model (CMUdict without stress).
pub const CMU_PHONES: [&str; 39] = [
    "AA", "AE", "AH", "AO", "AW", "AY", "B", "CH", "D", "DH", "EH", "ER", "EY", "F", "G", "HH", "IH", "IY", "JH", "K",
    "L", "M", "N", "NG", "OW", "OY", "P", "R", "S", "SH", "T", "TH", "UH", "UW", "V", "W", "Y", "Z", "ZH",
];

/// Which tool gave a pronunciation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum G2pSource {
    Festival,
    EspeakNg,
}

/// The external letter-to-sound tools.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct G2pConfig {
    /// The `festival` binary (Debian `festival` with `festlex-cmu`).
    pub festival: PathBuf,
    /// The `espeak-ng` binary, used when Festival is missing or gives no phones.
    pub espeak: PathBuf,
    /// espeak-ng voice whose rules are used.
    pub espeak_voice: String,
}

impl Default for G2pConfig {
    fn default() -> Self {
        Self { festival: "festival".into(), espeak: "espeak-ng".into(), espeak_voice: "en-us".into() }
    }
}

/// A word a tool may be asked about: lowercase ASCII letters, digits, `'` and `-`, so it can
/// be quoted in a Scheme string and passed as one argument.
pub fn is_safe_word(word: &str) -> bool {
    !word.is_empty()
        && word.len() <= 48
        && word.chars().all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '\'' || c == '-')
        && word.chars().any(|c| c.is_ascii_alphanumeric())
}

fn check_word(word: &str) -> Result<(), SpeechError> {
    if is_safe_word(word) {
        Ok(())
    } else {
        Err(SpeechError::Pronunciation { word: word.into(), reason: "only a-z, 0-9, ' and - are accepted".into() })
    }
}

/// A Festival phone (radio phone set of `festlex-cmu`) in CMU phones.
pub fn map_festival_phone(p: &str) -> Option<&'static [&'static str]> {
    Some(match p {
        "ax" | "ah" => &["AH"],
        "axr" | "er" => &["ER"],
        "dx" => &["T"],
        "el" => &["AH", "L"],
        "em" => &["AH", "M"],
        "en" => &["AH", "N"],
        "nx" => &["N"],
        "hv" | "hh" => &["HH"],
        "ix" => &["IH"],
        "ux" => &["UW"],
        other => return CMU_PHONES.iter().position(|c| c.eq_ignore_ascii_case(other)).map(|i| &CMU_PHONES[i..=i]),
    })
}

/// Phones of one `(lex.lookup "w" nil)` result such as
/// `("multimeter" nil (((m ah l) 1) ((t ax) 0) ((m iy) 1) ((t er) 0)))`.
pub fn parse_festival_entry(word: &str, entry: &str) -> Result<Vec<String>, SpeechError> {
    let err = |reason: String| SpeechError::Pronunciation { word: word.into(), reason };
    let mut depth = 0usize;
    let mut phones = Vec::new();
    let mut token = String::new();
    let flush = |token: &mut String, depth: usize, phones: &mut Vec<String>| -> Result<(), SpeechError> {
        if depth == 4 && !token.is_empty() {
            if token == "pau" {
                token.clear();
                return Ok(());
            }
            let mapped = map_festival_phone(token).ok_or_else(|| err(format!("Festival phone {token:?} has no CMU equivalent")))?;
            phones.extend(mapped.iter().map(|s| (*s).to_owned()));
        }
        token.clear();
        Ok(())
    };
    let mut in_string = false;
    for c in entry.chars() {
        if in_string {
            in_string = c != '"';
            continue;
        }
        match c {
            '"' => in_string = true,
            '(' => {
                flush(&mut token, depth, &mut phones)?;
                depth += 1;
            }
            ')' => {
                flush(&mut token, depth, &mut phones)?;
                depth = depth.checked_sub(1).ok_or_else(|| err("unbalanced parentheses".into()))?;
            }
            c if c.is_whitespace() => flush(&mut token, depth, &mut phones)?,
            c => token.push(c),
        }
    }
    if phones.is_empty() {
        return Err(err("Festival gave no phones".into()));
    }
    Ok(phones)
}

/// One espeak-ng phoneme mnemonic (`-x`, stress marks removed) in CMU phones; `Some(&[])`
/// for marks that carry no phone.
pub fn map_espeak_phoneme(p: &str) -> Option<&'static [&'static str]> {
    Some(match p {
        "" | "?" | "|" => &[],
        "a" | "aa" | "a#" => &["AE"],
        "A" | "A:" | "0" | "A." => &["AA"],
        "A@" | "A:r" | "Ar" => &["AA", "R"],
        "aI" => &["AY"],
        "aI@" | "aI3" => &["AY", "ER"],
        "aU" => &["AW"],
        "aU@" => &["AW", "ER"],
        "@" | "@-" | "V" | "@2" | "a2" => &["AH"],
        "@L" | "@5" => &["AH", "L"],
        "3" | "3:" | "@r" | "3:r" => &["ER"],
        "E" | "E2" => &["EH"],
        "e@" | "E@" => &["EH", "R"],
        "eI" => &["EY"],
        "i" | "i:" => &["IY"],
        "i@" => &["IY", "AH"],
        "i@3" | "I@" | "i@r" => &["IH", "R"],
        "I" | "I#" | "I2" | "I." => &["IH"],
        "O" | "O:" | "O2" => &["AO"],
        "O@" | "o@" | "O:r" => &["AO", "R"],
        "OI" => &["OY"],
        "oU" | "o" | "oU#" => &["OW"],
        "u:" | "u" => &["UW"],
        "U" => &["UH"],
        "U@" | "U@r" => &["UH", "R"],
        "p" => &["P"],
        "b" => &["B"],
        "t" | "t#" | "t2" => &["T"],
        "d" | "d#" => &["D"],
        "k" | "x" => &["K"],
        "g" => &["G"],
        "f" => &["F"],
        "v" => &["V"],
        "T" => &["TH"],
        "D" => &["DH"],
        "s" => &["S"],
        "z" => &["Z"],
        "S" => &["SH"],
        "Z" => &["ZH"],
        "h" => &["HH"],
        "m" | "m-" => &["M"],
        "n" | "n-" => &["N"],
        "N" => &["NG"],
        "l" | "l-" | "L" => &["L"],
        "r" | "r-" | "R" => &["R"],
        "w" | "W" => &["W"],
        "j" => &["Y"],
        "tS" => &["CH"],
        "dZ" => &["JH"],
        _ => return None,
    })
}

/// Phones of espeak-ng's `-x --sep=_` output for one word (several output words are joined,
/// e.g. "item2" -> "aI_t#_@_m t_'u:").
pub fn parse_espeak(word: &str, output: &str) -> Result<Vec<String>, SpeechError> {
    let mut phones = Vec::new();
    for ph in output.split(|c: char| c == '_' || c.is_whitespace()) {
        let ph: String = ph.chars().filter(|c| !matches!(c, '\'' | ',' | '%' | '=' | ';')).collect();
        let mapped = map_espeak_phoneme(&ph).ok_or_else(|| SpeechError::Pronunciation {
            word: word.into(),
            reason: format!("espeak-ng phoneme {ph:?} has no CMU equivalent"),
        })?;
        phones.extend(mapped.iter().map(|s| (*s).to_owned()));
    }
    if phones.is_empty() {
        return Err(SpeechError::Pronunciation { word: word.into(), reason: "espeak-ng gave no phones".into() });
    }
    Ok(phones)
}

fn run_tool(mut cmd: Command, stdin: Option<&str>, word: &str) -> Result<String, SpeechError> {
    let tool = cmd.get_program().to_string_lossy().into_owned();
    let fail = |reason: String| SpeechError::Pronunciation { word: word.into(), reason: format!("{tool}: {reason}") };
    cmd.stdin(if stdin.is_some() { Stdio::piped() } else { Stdio::null() }).stdout(Stdio::piped()).stderr(Stdio::piped());
    let mut child = cmd.spawn().map_err(|e| fail(e.to_string()))?;
    if let (Some(text), Some(mut pipe)) = (stdin, child.stdin.take()) {
        pipe.write_all(text.as_bytes()).map_err(|e| fail(e.to_string()))?;
    }
    let out = child.wait_with_output().map_err(|e| fail(e.to_string()))?;
    if !out.status.success() {
        return Err(fail(format!("exited with {}: {}", out.status, String::from_utf8_lossy(&out.stderr).trim())));
    }
    Ok(String::from_utf8_lossy(&out.stdout).into_owned())
}

/// Festival's pronunciations of several words in one process (lexicon, then its letter-to-
/// sound rules); one result per word, in order.
pub fn festival_phones(cfg: &G2pConfig, words: &[&str]) -> Vec<Result<Vec<String>, SpeechError>> {
    let mut script = String::new();
    let mut checked = Vec::with_capacity(words.len());
    for w in words {
        checked.push(check_word(w));
        if is_safe_word(w) {
            script.push_str(&format!("(print (lex.lookup \"{w}\" nil))\n"));
        }
    }
    let out = if script.is_empty() {
        Ok(String::new())
    } else {
        let mut cmd = Command::new(&cfg.festival);
        cmd.arg("--pipe");
        run_tool(cmd, Some(&script), words.first().copied().unwrap_or(""))
    };
    let mut lines = match &out {
        Ok(text) => text.lines().filter(|l| l.trim_start().starts_with('(')).collect::<Vec<_>>().into_iter(),
        Err(_) => Vec::new().into_iter(),
    };
    words
        .iter()
        .zip(checked)
        .map(|(w, ok)| {
            ok?;
            if let Err(e) = &out {
                return Err(SpeechError::Pronunciation { word: (*w).into(), reason: e.to_string() });
            }
            let line = lines.next().ok_or_else(|| SpeechError::Pronunciation { word: (*w).into(), reason: "Festival printed nothing".into() })?;
            parse_festival_entry(w, line)
        })
        .collect()
}

/// espeak-ng's pronunciation of one word.
pub fn espeak_phones(cfg: &G2pConfig, word: &str) -> Result<Vec<String>, SpeechError> {
    check_word(word)?;
    let mut cmd = Command::new(&cfg.espeak);
    cmd.args(["-q", "-x", "--sep=_", "-v", &cfg.espeak_voice, "--", word]);
    let out = run_tool(cmd, None, word)?;
    parse_espeak(word, out.trim())
}

/// Pronunciations of `words`: Festival for all of them in one call, espeak-ng for those
/// Festival cannot say.
pub fn pronounce(cfg: &G2pConfig, words: &[&str]) -> Vec<Result<(Vec<String>, G2pSource), SpeechError>> {
    festival_phones(cfg, words)
        .into_iter()
        .zip(words)
        .map(|(fest, w)| match fest {
            Ok(p) => Ok((p, G2pSource::Festival)),
            Err(fest_err) => espeak_phones(cfg, w).map(|p| (p, G2pSource::EspeakNg)).map_err(|esp_err| SpeechError::Pronunciation {
                word: (*w).into(),
                reason: format!("{fest_err}; {esp_err}"),
            }),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn festival_entry_maps_to_cmu() {
        let p = parse_festival_entry("multimeter", r#"("multimeter" nil (((m ah l) 1) ((t ax) 0) ((m iy) 1) ((t er) 0)))"#).expect("parse");
        assert_eq!(p.join(" "), "M AH L T AH M IY T ER");
        assert!(parse_festival_entry("x", r#"("t-shirt" nil nil)"#).is_err());
        assert!(parse_festival_entry("x", "((((").is_err());
        assert!(parse_festival_entry("x", ")))").is_err());
        assert!(parse_festival_entry("x", r#"("q" nil (((qq) 1)))"#).is_err());
    }

    #[test]
    fn espeak_output_maps_to_cmu() {
        assert_eq!(parse_espeak("multimeter", "m_,V_l_t_I_m_'i:_t#_3").expect("parse").join(" "), "M AH L T IH M IY T ER");
        assert_eq!(parse_espeak("item2", "'aI_t#_@_m t_'u:").expect("parse").join(" "), "AY T AH M T UW");
        assert!(parse_espeak("x", "m_QQ").is_err());
        assert!(parse_espeak("x", "").is_err());
    }

    #[test]
    fn every_mapping_lands_in_the_model_phone_set() {
        for p in ["ax", "axr", "dx", "el", "em", "en", "nx", "hv", "ix", "ux", "aa", "zh"] {
            for m in map_festival_phone(p).expect("mapped") {
                assert!(CMU_PHONES.contains(m), "{p} -> {m}");
            }
        }
    }

    #[test]
    fn unsafe_words_are_refused_before_any_tool_runs() {
        for bad in ["", "a\"b", "(exit)", "Cup", "a b", "--", &"x".repeat(49)] {
            assert!(!is_safe_word(bad), "{bad:?}");
        }
        let r = festival_phones(&G2pConfig::default(), &["(system \"true\")"]);
        assert!(matches!(r.first(), Some(Err(SpeechError::Pronunciation { .. }))));
    }

    #[test]
    fn festival_and_espeak_pronounce_words_missing_from_cmudict() {
        let cfg = G2pConfig::default();
        let r = pronounce(&cfg, &["multimeter", "t-shirt"]);
        let (m, src) = r[0].as_ref().expect("multimeter");
        assert_eq!(*src, G2pSource::Festival);
        assert_eq!(m.join(" "), "M AH L T AH M IY T ER");
        let (t, src) = r[1].as_ref().expect("t-shirt");
        assert_eq!(*src, G2pSource::EspeakNg, "festival has no entry for hyphenated words");
        assert!(t.iter().all(|p| CMU_PHONES.contains(&p.as_str())));
        let missing = G2pConfig { festival: "/nonexistent/festival".into(), ..G2pConfig::default() };
        let r = pronounce(&missing, &["multimeter"]);
        assert_eq!(r[0].as_ref().expect("espeak fallback").1, G2pSource::EspeakNg);
    }
}
