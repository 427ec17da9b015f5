//! Question (f) for the embedded backend: what an instruction asks for, and whether an
//! object is that. "I am hungry, find me some food" asks for *food*; an object satisfies
//! it when, among kinds of household things, *food* is the kind it is closest to. Each
//! kind is the centroid of its name and a few everyday examples (few-shot prototypes).
//! Why relative and few-shot: MiniLM's cosines of short names sit in a narrow band
//! (spoon–food 0.47, apple–food 0.35, television–food 0.51), so neither an absolute
//! threshold nor the bare kind names separate food from tableware and screens. Known
//! miss: "apple" is nearest *electronics* (the brand), so it satisfies no food request.

use crate::embed::{cosine, Embeddings};
use crate::error::Result;

/// Kinds of movable household things, each with examples (chosen as general knowledge,
/// mostly not the scenes' own category names).
pub const KINDS: &[(&str, &[&str])] = &[
    (
        "food",
        &[
            "banana", "pear", "cheese", "sandwich", "pasta", "carrot", "cookie",
        ],
    ),
    (
        "drink",
        &["juice", "soda", "coffee", "tea", "water", "beer"],
    ),
    ("dishware", &["saucer", "dish", "platter", "teacup"]),
    (
        "cutlery",
        &["chopsticks", "teaspoon", "steak knife", "fork"],
    ),
    ("cookware", &["frying pan", "saucepan", "kettle", "wok"]),
    ("clothing", &["shirt", "trousers", "dress", "hat"]),
    ("bedding", &["blanket", "duvet", "bed sheet"]),
    (
        "reading material",
        &["novel", "magazine", "comic", "textbook"],
    ),
    ("stationery", &["pencil", "eraser", "stapler", "notebook"]),
    (
        "electronics",
        &["television", "smartphone", "radio", "headphones"],
    ),
    ("toiletry", &["shampoo", "toothpaste", "razor", "deodorant"]),
    ("cleaning supply", &["detergent", "broom", "bleach", "mop"]),
    (
        "decoration",
        &["figurine", "painting", "ornament", "flower vase"],
    ),
    ("toy", &["doll", "puzzle", "toy car", "teddy bear"]),
    ("tool", &["hammer", "screwdriver", "wrench", "drill"]),
    ("sports equipment", &["racket", "dumbbell", "football"]),
    (
        "personal accessory",
        &["wallet", "sunglasses", "wristwatch", "keys"],
    ),
];

/// The kinds' centroids (unit vectors), in `KINDS` order.
pub struct Kinds {
    centroids: Vec<Vec<f32>>,
}

impl Kinds {
    pub fn build(emb: &Embeddings) -> Result<Self> {
        let all: Vec<&str> = KINDS
            .iter()
            .flat_map(|(name, examples)| std::iter::once(*name).chain(examples.iter().copied()))
            .collect();
        emb.prefetch(&all)?;
        let mut centroids = Vec::with_capacity(KINDS.len());
        for (name, examples) in KINDS {
            let mut sum = emb.get(name)?.to_vec();
            for e in *examples {
                for (s, x) in sum.iter_mut().zip(emb.get(e)?.iter()) {
                    *s += x;
                }
            }
            let norm = sum
                .iter()
                .map(|x| x * x)
                .sum::<f32>()
                .sqrt()
                .max(f32::EPSILON);
            centroids.push(sum.into_iter().map(|x| x / norm).collect());
        }
        Ok(Self { centroids })
    }

    /// The kind `text` is closest to, with its cosine.
    pub fn nearest(&self, emb: &Embeddings, text: &str) -> Result<(usize, f64)> {
        let v = emb.get(text)?;
        Ok(self
            .centroids
            .iter()
            .map(|c| cosine(c, &v))
            .enumerate()
            .fold(
                (0, f64::MIN),
                |best, (i, c)| if c > best.1 { (i, c) } else { best },
            ))
    }
}

/// Words that frame a request rather than name it.
const FILLER: &[&str] = &[
    "some",
    "a",
    "an",
    "the",
    "something",
    "anything",
    "to",
    "me",
    "please",
    "my",
    "of",
];

/// Abbreviations MiniLM reads poorly ("tv" sits nearer *food* than *electronics*).
const ABBREVIATIONS: &[(&str, &str)] = &[("tv", "television"), ("pc", "computer")];

/// `phrase` with abbreviated words spelled out, for the kind comparison.
pub fn spelled_out(phrase: &str) -> String {
    phrase
        .split(' ')
        .map(|w| {
            ABBREVIATIONS
                .iter()
                .find(|(short, _)| *short == w)
                .map_or(w, |(_, long)| long)
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// The requested thing: the words after the last "find me" / "bring me" / "I want" ...,
/// without filler ("I am thirsty, find me a drink" -> "drink"); the whole instruction
/// when no such phrase occurs.
pub fn requested(instruction: &str) -> String {
    let lower = instruction.to_lowercase();
    let cues = [
        "find me",
        "bring me",
        "get me",
        "fetch me",
        "give me",
        "i want",
        "i need",
        "looking for",
        "find",
    ];
    let tail = cues
        .iter()
        .filter_map(|c| lower.rfind(c).map(|i| i + c.len()))
        .max()
        .map_or(lower.as_str(), |i| &lower[i..]);
    let words: Vec<&str> = tail
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty() && !FILLER.contains(w))
        .collect();
    if words.is_empty() {
        instruction.trim().to_string()
    } else {
        words.join(" ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_are_read_from_the_papers_instructions() {
        assert_eq!(requested("I am hungry, find me some food"), "food");
        assert_eq!(requested("I am thirsty, find me a drink."), "drink");
        assert_eq!(requested("I want to read something"), "read");
        assert_eq!(
            requested("Bring me the remote control, please"),
            "remote control"
        );
        assert_eq!(requested("toothbrush"), "toothbrush");
        assert_eq!(spelled_out("tv stand"), "television stand");
    }
}
