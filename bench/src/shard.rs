//! Sharded suites: `--shard K/N` runs every N-th (method, episode) job of the full,
//! deterministic job list, starting at the K-th, and writes its rows at full precision to
//! `shard.json`; `cmar bench merge DIR...` checks that the shards are one suite's, all
//! of them once, and writes the same `summary.md`, `summary.json` and `episodes.csv` as
//! the unsharded run, byte for byte (the rows sort the same way and the summaries are
//! pure functions of them). Only `timing.json` differs: it reports the slowest shard.

use std::path::{Path, PathBuf};
use std::str::FromStr;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use crate::report::{Answers, EpisodeRow};

/// The file a shard writes into its `--out` directory.
pub const SHARD_FILE: &str = "shard.json";
/// The shard file's layout; a merge refuses another.
pub const FORMAT: u32 = 1;

/// Shard `k` of `n` (1 ≤ k ≤ n).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub k: usize,
    pub n: usize,
}

impl FromStr for Shard {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let (k, n) = s
            .split_once('/')
            .ok_or_else(|| format!("{s:?}: a shard is K/N, e.g. 1/4"))?;
        let k: usize = k
            .trim()
            .parse()
            .map_err(|_| format!("{s:?}: K must be a whole number"))?;
        let n: usize = n
            .trim()
            .parse()
            .map_err(|_| format!("{s:?}: N must be a whole number"))?;
        if n == 0 || k == 0 || k > n {
            return Err(format!("{s:?}: K must be 1 to N and N at least 1"));
        }
        Ok(Self { k, n })
    }
}

impl Shard {
    /// Whether job `index` of the full list is this shard's.
    pub fn owns(&self, index: usize) -> bool {
        index % self.n == self.k - 1
    }
}

/// What a suite is, so that shards of different suites are never merged: the task, the
/// houses, counts, levels, methods, seed and a digest of every parameter.
pub fn fingerprint(
    task: &str,
    args: &crate::suites::BenchArgs,
    methods: &[String],
    params: &cmar_node::Params,
) -> Result<String> {
    let params = serde_json::to_string(params).context("serialising the parameters")?;
    Ok(format!(
        "{task} houses={:?} episodes={} levels={:?} methods={methods:?} seed={} params={:016x}",
        args.houses,
        args.episodes,
        args.levels,
        args.seed,
        fnv1a(params.as_bytes())
    ))
}

/// FNV-1a, 64 bits: a stable digest (std's hasher is not stable across releases).
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// One shard's rows and what the merge needs to write the run's files.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ShardFile {
    pub format: u32,
    pub fingerprint: String,
    pub shard: Shard,
    /// Jobs in the whole suite (method × episode).
    pub jobs: usize,
    pub task: String,
    pub backend: String,
    pub methods: Vec<String>,
    pub needs_llm: Vec<String>,
    pub seed: u64,
    pub answers: Option<Answers>,
    pub wall_s: f64,
    pub rows: Vec<EpisodeRow>,
    /// Each row's wall time (kept apart: the summaries never see it).
    pub row_wall_s: Vec<f64>,
}

impl ShardFile {
    /// Writes `dir/shard.json`.
    pub fn write(&self, dir: &Path) -> Result<PathBuf> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let path = dir.join(SHARD_FILE);
        let text = serde_json::to_string(self)? + "\n";
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))?;
        Ok(path)
    }

    fn read(dir: &Path) -> Result<Self> {
        let path = if dir.is_dir() {
            dir.join(SHARD_FILE)
        } else {
            dir.to_path_buf()
        };
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let file: Self = serde_json::from_str(&text)
            .with_context(|| format!("{}: not a shard file", path.display()))?;
        if file.format != FORMAT {
            bail!(
                "{}: shard format {} (this cmar reads {FORMAT})",
                path.display(),
                file.format
            );
        }
        if file.rows.len() != file.row_wall_s.len() {
            bail!(
                "{}: {} rows but {} wall times",
                path.display(),
                file.rows.len(),
                file.row_wall_s.len()
            );
        }
        Ok(file)
    }
}

/// The shards of one suite, checked and joined: every shard once, one suite, every job.
pub fn join(dirs: &[PathBuf]) -> Result<ShardFile> {
    let mut files = Vec::with_capacity(dirs.len());
    for d in dirs {
        files.push((d, ShardFile::read(d)?));
    }
    let Some((first_dir, first)) = files.first() else {
        bail!("no shard to merge");
    };
    let n = first.shard.n;
    let mut seen = vec![None; n];
    for (dir, f) in &files {
        if f.fingerprint != first.fingerprint {
            bail!(
                "{} is another suite's shard than {}:\n  {}\n  {}",
                dir.display(),
                first_dir.display(),
                f.fingerprint,
                first.fingerprint
            );
        }
        if f.shard.n != n || f.jobs != first.jobs {
            bail!(
                "{} is shard {}/{}; {} is of {n}",
                dir.display(),
                f.shard.k,
                f.shard.n,
                first_dir.display()
            );
        }
        if let Some(other) = seen[f.shard.k - 1].replace(*dir) {
            bail!(
                "shard {}/{n} is given twice: {} and {}",
                f.shard.k,
                other.display(),
                dir.display()
            );
        }
    }
    let missing: Vec<String> = (1..=n)
        .filter(|k| seen[k - 1].is_none())
        .map(|k| format!("{k}/{n}"))
        .collect();
    if !missing.is_empty() {
        bail!("shards missing: {}", missing.join(", "));
    }
    let mut all = first.clone();
    all.rows.clear();
    all.row_wall_s.clear();
    all.answers = None;
    all.wall_s = 0.0;
    for (_, f) in files {
        all.rows.extend(f.rows);
        all.row_wall_s.extend(f.row_wall_s);
        all.wall_s = all.wall_s.max(f.wall_s);
        if let Some(a) = f.answers {
            all.answers.get_or_insert_with(Default::default).merge(&a);
        }
    }
    if all.rows.len() != all.jobs {
        bail!(
            "the shards hold {} rows; the suite has {} jobs",
            all.rows.len(),
            all.jobs
        );
    }
    Ok(all)
}

#[derive(clap::Args, Debug)]
pub struct MergeArgs {
    /// The shards' output directories (or their shard.json files).
    #[arg(required = true)]
    pub shards: Vec<PathBuf>,
    /// Where the merged summary.md, summary.json, episodes.csv and timing.json go.
    #[arg(long, default_value = "results/bench")]
    pub out: PathBuf,
}

/// `cmar bench merge`.
pub fn merge(args: &MergeArgs) -> Result<()> {
    let mut all = join(&args.shards)?;
    for (row, wall) in all.rows.iter_mut().zip(&all.row_wall_s) {
        row.wall_s = *wall;
    }
    let report = crate::suites::write_suite(
        &args.out,
        &all.task,
        &all.backend,
        &all.methods,
        all.needs_llm.clone(),
        all.answers.clone(),
        all.rows,
        all.seed,
        all.wall_s,
    )?;
    println!("{}", report.markdown());
    println!(
        "{} shards, {} jobs merged; written to {}",
        all.shard.n,
        all.jobs,
        args.out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_parse_and_split_the_jobs_once_each() {
        assert_eq!("2/3".parse::<Shard>(), Ok(Shard { k: 2, n: 3 }));
        for bad in ["0/3", "4/3", "3", "a/2", "1/0"] {
            assert!(bad.parse::<Shard>().is_err(), "{bad}");
        }
        let n = 3;
        let mut owners = [0; 10];
        for k in 1..=n {
            let s = Shard { k, n };
            for (i, o) in owners.iter_mut().enumerate() {
                *o += s.owns(i) as u32;
            }
        }
        assert!(owners.iter().all(|&o| o == 1));
    }
}
