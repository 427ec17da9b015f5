//! `cmar bench`: every method completes a small suite, failures carry their reason, and
//! a run and the merge of its two shards write byte-identical summaries.

mod common;

use std::ffi::OsStr;
use std::path::Path;
use std::process::{Command, Output};

/// Runs `cmar bench ios` on the fixture house with `args` after the common ones, and
/// checks that it succeeded.
fn bench_ios(args: &[&OsStr]) -> Output {
    let done = Command::new(env!("CARGO_BIN_EXE_cmar"))
        .current_dir(common::repo())
        .args([
            "bench",
            "ios",
            "--houses",
            "config/scenes/fixture_house.json",
        ])
        .args(["--episodes", "2", "--jobs", "2"])
        .args(args)
        .output()
        .expect("cmar runs");
    assert!(
        done.status.success(),
        "cmar bench failed:\n{}",
        String::from_utf8_lossy(&done.stderr)
    );
    done
}

fn bench(out: &Path, methods: &str) {
    bench_ios(&[
        "--methods".as_ref(),
        methods.as_ref(),
        "--seed".as_ref(),
        "3".as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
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
    // The same suite again as two shards (one each process), merged: the unsharded
    // run's files byte for byte, so a run is reproducible and shards are exact.
    let (s1, s2) = (dir.join("shard-1"), dir.join("shard-2"));
    for (k, out) in [("1/2", &s1), ("2/2", &s2)] {
        bench_ios(&[
            "--methods".as_ref(),
            "all".as_ref(),
            "--seed".as_ref(),
            "3".as_ref(),
            "--shard".as_ref(),
            k.as_ref(),
            "--out".as_ref(),
            out.as_os_str(),
        ]);
        assert!(
            !out.join("summary.md").exists(),
            "a shard writes no summary"
        );
    }
    let merge = |shards: &[&Path]| {
        Command::new(env!("CARGO_BIN_EXE_cmar"))
            .current_dir(common::repo())
            .args(["bench", "merge"])
            .args(shards)
            .arg("--out")
            .arg(&b)
            .output()
            .expect("cmar runs")
    };
    let done = merge(&[&s2, &s1]);
    assert!(
        done.status.success(),
        "cmar bench merge failed:\n{}",
        String::from_utf8_lossy(&done.stderr)
    );
    for f in ["summary.json", "summary.md", "episodes.csv"] {
        assert_eq!(
            std::fs::read(a.join(f)).expect("the unsharded run"),
            std::fs::read(b.join(f)).expect("the merged shards"),
            "{f} differs between the unsharded run and its merged shards"
        );
    }
    // A missing or doubled shard is refused, naming it.
    let err = |o: Output| String::from_utf8_lossy(&o.stderr).to_string();
    let missing = merge(&[&s1]);
    assert!(!missing.status.success());
    assert!(err(missing).contains("shards missing: 2/2"));
    let twice = merge(&[&s1, &s1]);
    assert!(!twice.status.success());
    assert!(err(twice).contains("shard 1/2 is given twice"));
}

fn tempfile_dir(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("cmar-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("a temp dir");
    dir
}

#[test]
fn a_replayed_run_without_recordings_says_every_answer_was_the_fallbacks() {
    let dir = tempfile_dir("bench-replay");
    // An empty replay cache: the LLM path has nothing to answer with.
    let cache = dir.join("llm-replay");
    std::fs::create_dir_all(&cache).expect("the cache dir");
    let params = dir.join("params.toml");
    std::fs::write(
        &params,
        format!(
            "[commonsense]\nreplay_dir = {:?}\n",
            cache.display().to_string()
        ),
    )
    .expect("params written");
    let out = dir.join("out");
    let done = bench_ios(&[
        "--methods".as_ref(),
        "greedy,moma-llm".as_ref(),
        "--backend".as_ref(),
        "replay".as_ref(),
        "--params".as_ref(),
        params.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    let json: serde_json::Value = serde_json::from_slice(
        &std::fs::read(out.join("summary.json")).expect("summary.json is written"),
    )
    .expect("summary.json parses");
    assert!(
        json["backend"]
            .as_str()
            .unwrap()
            .starts_with("openai (replayed from"),
        "{json}"
    );
    let answers = &json["answers"];
    let decisions = answers["decisions"].as_u64().expect("decisions counted");
    assert!(decisions > 0, "{answers}");
    assert_eq!(answers["fallbacks"].as_u64(), Some(decisions), "{answers}");
    assert_eq!(answers["replay_hits"].as_u64(), Some(0), "{answers}");
    let md = std::fs::read_to_string(out.join("summary.md")).expect("summary.md is written");
    assert!(
        md.contains(&format!(
            "**{decisions} answered by the embedded fallback**"
        )),
        "{md}"
    );
    let stderr = String::from_utf8_lossy(&done.stderr);
    assert!(
        stderr.contains("came from the embedded fallback"),
        "{stderr}"
    );
}
