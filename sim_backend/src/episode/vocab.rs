//! Tokens and the vocabulary, as VLN-CE makes them: lower-cased words, with punctuation as
//! tokens of its own; index 0 pads, index 1 stands for any word the vocabulary lacks.

use std::collections::BTreeSet;

/// Index of the padding token.
pub const PAD: u32 = 0;
/// Index of the unknown-word token.
pub const UNK: u32 = 1;
/// The padding word.
pub const PAD_WORD: &str = "<PAD>";
/// The unknown word.
pub const UNK_WORD: &str = "<UNK>";

/// Splits an instruction into tokens: runs of letters and digits, lower-cased, and each
/// punctuation mark alone.
pub fn tokenize(text: &str) -> Vec<String> {
    let mut tokens = Vec::new();
    let mut word = String::new();
    for ch in text.chars() {
        if ch.is_alphanumeric() {
            word.extend(ch.to_lowercase());
            continue;
        }
        if !word.is_empty() {
            tokens.push(std::mem::take(&mut word));
        }
        if !ch.is_whitespace() {
            tokens.push(ch.to_string());
        }
    }
    if !word.is_empty() {
        tokens.push(word);
    }
    tokens
}

/// The words a dataset's instructions are encoded with.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Vocabulary {
    /// Word `i` has index `i`; the first two are [`PAD_WORD`] and [`UNK_WORD`].
    pub words: Vec<String>,
}

/// The most words a vocabulary may hold, and the longest word [characters].
pub const MAX_WORDS: usize = 1_000_000;
pub const MAX_WORD_CHARS: usize = 256;

impl Vocabulary {
    /// A word list as `vocab.json` holds it: the two special words first, then distinct words
    /// in sorted order, as [`Vocabulary::index`] looks them up. Says what is wrong otherwise.
    pub fn from_word_list(words: Vec<String>) -> Result<Self, String> {
        if words.len() > MAX_WORDS {
            return Err(format!("{} words, more than {MAX_WORDS}", words.len()));
        }
        if words.len() < 2 || words[0] != PAD_WORD || words[1] != UNK_WORD {
            return Err(format!(
                "the first two words must be {PAD_WORD} and {UNK_WORD}"
            ));
        }
        if let Some(w) = words.iter().find(|w| w.chars().count() > MAX_WORD_CHARS) {
            return Err(format!("a word of {} characters", w.chars().count()));
        }
        if let Some(pair) = words[2..].windows(2).find(|p| p[0] >= p[1]) {
            return Err(format!(
                "{:?} before {:?}: the words after the special two must be distinct and sorted",
                pair[0], pair[1]
            ));
        }
        Ok(Self { words })
    }

    /// Every token of `texts`, sorted, after the two special words.
    pub fn from_texts<'a>(texts: impl IntoIterator<Item = &'a str>) -> Self {
        let set: BTreeSet<String> = texts.into_iter().flat_map(tokenize).collect();
        let mut words = vec![PAD_WORD.to_owned(), UNK_WORD.to_owned()];
        words.extend(set.into_iter().filter(|w| w != PAD_WORD && w != UNK_WORD));
        Self { words }
    }

    /// The index of a token; [`UNK`] for one the vocabulary lacks.
    pub fn index(&self, token: &str) -> u32 {
        // Sorted after the two special words, so a binary search finds it.
        self.words[2..]
            .binary_search_by(|w| w.as_str().cmp(token))
            .map_or(UNK, |i| (i + 2) as u32)
    }

    /// `text` as indices, padded with [`PAD`] (or cut) to `length`.
    pub fn encode(&self, text: &str, length: usize) -> Vec<u32> {
        let mut ids: Vec<u32> = tokenize(text).iter().map(|t| self.index(t)).collect();
        ids.resize(length, PAD);
        ids
    }

    /// Words in the vocabulary, the special two included.
    pub fn len(&self) -> usize {
        self.words.len()
    }

    /// Whether it holds only the special words.
    pub fn is_empty(&self) -> bool {
        self.words.len() <= 2
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn punctuation_is_its_own_token_and_case_folds() {
        assert_eq!(
            tokenize("Leave the Bedroom, then stop."),
            ["leave", "the", "bedroom", ",", "then", "stop", "."]
        );
    }

    #[test]
    fn unknown_words_map_to_unk_and_padding_fills() {
        let v = Vocabulary::from_texts(["turn left", "stop"]);
        assert_eq!(v.words, ["<PAD>", "<UNK>", "left", "stop", "turn"]);
        assert_eq!(v.encode("Turn right", 4), [4, UNK, PAD, PAD]);
    }

    #[test]
    fn a_word_list_is_taken_only_in_the_order_index_looks_words_up() {
        let words = |w: &[&str]| w.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let v = Vocabulary::from_word_list(words(&["<PAD>", "<UNK>", "left", "stop"])).unwrap();
        assert_eq!(v.encode("stop left", 2), [3, 2]);
        for (bad, why) in [
            (&["<UNK>", "<PAD>", "left"][..], "first two"),
            (&["<PAD>", "<UNK>", "stop", "left"][..], "sorted"),
            (&["<PAD>", "<UNK>", "left", "left"][..], "distinct"),
            (&["<PAD>"][..], "first two"),
        ] {
            let err = Vocabulary::from_word_list(words(bad)).unwrap_err();
            assert!(err.contains(why), "{bad:?}: {err}");
        }
        let long = "a".repeat(MAX_WORD_CHARS + 1);
        let err = Vocabulary::from_word_list(words(&["<PAD>", "<UNK>", &long])).unwrap_err();
        assert!(err.contains("characters"), "{err}");
    }
}
