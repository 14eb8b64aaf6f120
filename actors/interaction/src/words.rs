//! What the person said in the current exchange, for a lesson's provenance: the machine sees
//! intents only, so the actor keeps the words and puts them into the collection request.

/// Most utterances kept for one exchange.
const MAX_KEPT: usize = 6;

/// The person's utterances since the dialogue was last idle.
#[derive(Debug, Default, Clone)]
pub struct ExchangeWords {
    heard: Vec<String>,
    /// The dialogue was idle after the last utterance: the next one starts a new exchange.
    idle_since: bool,
}

impl ExchangeWords {
    /// An utterance of the person, heard in the dialogue's current state.
    pub fn heard(&mut self, text: &str) {
        if self.idle_since {
            self.heard.clear();
            self.idle_since = false;
        }
        let text = text.trim();
        if text.is_empty() {
            return;
        }
        if self.heard.len() == MAX_KEPT {
            self.heard.remove(0);
        }
        self.heard.push(text.to_owned());
    }

    /// After each event: whether the dialogue is idle (an exchange ended, or none began).
    pub fn dialogue_idle(&mut self, idle: bool) {
        self.idle_since |= idle;
    }

    /// The exchange's words, oldest first, fitted to the wire's text rules.
    pub fn text(&self) -> String {
        hri_protocol::lesson_words(self.heard.iter().map(String::as_str))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_exchange_keeps_its_words_until_the_dialogue_is_idle_again() {
        let mut w = ExchangeWords::default();
        w.heard("what do you see");
        w.dialogue_idle(true);
        w.heard("this is a multimeter");
        w.dialogue_idle(false);
        w.heard("yes");
        w.dialogue_idle(false);
        assert_eq!(w.text(), "this is a multimeter / yes");
        // The robot asked from idle: the answer starts a new exchange.
        w.dialogue_idle(true);
        w.dialogue_idle(false);
        w.heard("  a tape measure ");
        assert_eq!(w.text(), "a tape measure");
    }

    #[test]
    fn long_exchanges_keep_the_latest_words_and_fit_the_wire() {
        let mut w = ExchangeWords::default();
        for i in 0..10 {
            w.heard(&format!("no the {i}\r"));
        }
        let t = w.text();
        assert!(t.starts_with("no the 4") && t.ends_with("no the 9"), "{t}");
        assert!(hri_protocol::validate::check_text("words", &t).is_ok());
        w.heard("");
        assert_eq!(w.text(), t, "silence adds nothing");
    }
}
