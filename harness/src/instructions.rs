//! The ground-truth table of open-vocabulary instructions (`config/instructions.toml`):
//! which categories satisfy an instruction, for the simulator's success rule.

use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::Deserialize;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Table {
    instruction: Vec<Entry>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Entry {
    text: String,
    accept: Vec<String>,
}

/// Lower-case words only, so "I am hungry, find me some food." matches the table's text.
fn words(text: &str) -> String {
    text.split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(str::to_lowercase)
        .collect::<Vec<_>>()
        .join(" ")
}

/// The categories that satisfy `instruction`: `explicit` when given, else the table's.
pub fn accepted(instruction: &str, explicit: &[String], table: &Path) -> Result<Vec<String>> {
    if !explicit.is_empty() {
        return Ok(explicit.to_vec());
    }
    let text = std::fs::read_to_string(table)
        .with_context(|| format!("reading the instruction table {}", table.display()))?;
    let parsed: Table =
        toml::from_str(&text).with_context(|| format!("parsing {}", table.display()))?;
    let key = words(instruction);
    match parsed
        .instruction
        .into_iter()
        .find(|e| words(&e.text) == key)
    {
        Some(e) if !e.accept.is_empty() => Ok(e.accept),
        Some(_) => bail!("{}: `{instruction}` accepts no category", table.display()),
        None => bail!(
            "`{instruction}` is not in {}: pass the categories that satisfy it with --accept",
            table.display()
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn table() -> std::path::PathBuf {
        // The repository root, one above this crate.
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../config/instructions.toml")
    }

    #[test]
    fn the_committed_table_answers_the_papers_instructions() {
        let food = accepted("i am hungry, find me some food.", &[], &table()).unwrap();
        assert!(food.contains(&"apple".to_string()));
        let drink = accepted("I am thirsty, find me a drink", &[], &table()).unwrap();
        assert!(drink.contains(&"milk".to_string()));
        let own = accepted("bring me a pen", &["pen".into()], &table()).unwrap();
        assert_eq!(own, ["pen"]);
        let err = accepted("bring me a pen", &[], &table()).unwrap_err();
        assert!(err.to_string().contains("--accept"), "{err}");
    }
}
