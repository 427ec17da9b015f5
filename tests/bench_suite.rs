//! `cmar bench`: every method completes a small suite, failures carry their reason, and
//! two runs with the same seed write byte-identical summaries.

mod common;

use std::path::Path;
use std::process::Command;

fn bench(out: &Path, methods: &str) {
    let done = Command::new(env!("CARGO_BIN_EXE_cmar"))
        .current_dir(common::repo())
        .args([
            "bench",
            "ios",
            "--houses",
            "config/scenes/fixture_house.json",
            "--episodes",
            "2",
            "--methods",
            methods,
            "--jobs",
            "2",
            "--seed",
            "3",
            "--out",
        ])
        .arg(out)
        .output()
        .expect("cmar runs");
    assert!(
        done.status.success(),
        "cmar bench failed:\n{}",
        String::from_utf8_lossy(&done.stderr)
    );
}

#[test]
fn every_method_completes_and_the_summary_is_reproducible() {
    let dir = tempfile_dir("bench");
    let (a, b) = (dir.join("a"), dir.join("b"));
    bench(&a, "all");
    let csv = std::fs::read_to_string(a.join("episodes.csv")).expect("episodes.csv is written");
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    // Ten methods run under the embedded backend (unstructured-llm needs an LLM) × 2.
    assert_eq!(rows.len(), 20, "{csv}");
    for row in &rows {
        let cols: Vec<&str> = row.split(',').collect();
        let success = cols[5];
        let failure = row.rsplit_once(",\"").map(|(_, f)| f.trim_end_matches('"'));
        assert!(
            success == "true" || failure.is_some_and(|f| !f.is_empty()),
            "a failing episode records its reason: {row}"
        );
    }
    let md = std::fs::read_to_string(a.join("summary.md")).expect("summary.md is written");
    assert!(
        md.contains("| unstructured-llm | needs an LLM backend"),
        "{md}"
    );
    bench(&b, "all");
    for f in ["summary.json", "summary.md", "episodes.csv"] {
        assert_eq!(
            std::fs::read(a.join(f)).expect("first run"),
            std::fs::read(b.join(f)).expect("second run"),
            "{f} differs between two runs with the same seed"
        );
    }
}

fn tempfile_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("cmar-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("a temp dir");
    dir
}
