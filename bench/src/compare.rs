//! `cmar bench compare BASE NEW`: two runs of one suite (two configurations, or two
//! versions of the code) side by side on the same episodes. Per method: how many rows
//! are identical, and the paired mean difference NEW − BASE of SR, SPL, OI and DT with a
//! 95 % bootstrap interval; then each run's wall time from its `timing.json`.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};

use crate::stats::paired;

#[derive(clap::Args, Debug)]
pub struct CompareArgs {
    /// The reference run's output directory (its episodes.csv is read).
    pub base: PathBuf,
    /// The run compared with it, on the same suite.
    pub new: PathBuf,
    /// Seed of the bootstrap.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// One row of `episodes.csv`: what pairs it and what is compared.
#[derive(Debug, Clone, PartialEq)]
struct Row {
    method: String,
    /// Level, house and seed: with the method, the episode's identity.
    episode: (String, String, u64),
    success: bool,
    spl: f64,
    oi: f64,
    dt: f64,
    /// Everything after the key, as written: equal text is an identical outcome.
    text: String,
}

const HEADER: &str =
    "method,level,house,seed,target,success,spl,oi,dt,steps,ticks,reasoner_calls,tokens,failure";

/// Parses `episodes.csv` as `cmar bench` writes it; `origin` names it in errors.
fn parse(text: &str, origin: &str) -> Result<Vec<Row>> {
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h)) if h == HEADER => {}
        _ => bail!("{origin}: line 1 is not the episodes.csv header `{HEADER}`"),
    }
    lines
        .filter(|(_, l)| !l.is_empty())
        .map(|(i, line)| {
            let at = || format!("{origin}: line {}", i + 1);
            // The last field (the failure) is quoted and may hold commas; the others not.
            let f: Vec<&str> = line.splitn(14, ',').collect();
            if f.len() != 14 {
                bail!("{}: {} fields, expected 14", at(), f.len());
            }
            let num = |k: usize, name: &str| -> Result<f64> {
                f[k].parse()
                    .with_context(|| format!("{}: {name} `{}` is not a number", at(), f[k]))
            };
            let success = match f[5] {
                "true" => true,
                "false" => false,
                other => bail!("{}: success `{other}` is neither true nor false", at()),
            };
            let seed = f[3]
                .parse()
                .with_context(|| format!("{}: seed `{}` is not an integer", at(), f[3]))?;
            Ok(Row {
                method: f[0].to_string(),
                episode: (f[1].to_string(), f[2].to_string(), seed),
                success,
                spl: num(6, "spl")?,
                oi: num(7, "oi")?,
                dt: num(8, "dt")?,
                text: f[4..].join(","),
            })
        })
        .collect()
}

fn read(dir: &Path) -> Result<Vec<Row>> {
    let path = dir.join("episodes.csv");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    parse(&text, &path.display().to_string())
}

/// A run's wall time, when its `timing.json` says.
fn wall_s(dir: &Path) -> Option<f64> {
    let text = std::fs::read_to_string(dir.join("timing.json")).ok()?;
    serde_json::from_str::<serde_json::Value>(&text).ok()?["wall_s"].as_f64()
}

/// Paired samples of one method (or of all): base and new values per metric.
#[derive(Default)]
struct Pairs {
    n: usize,
    identical: usize,
    base: [Vec<f64>; 4],
    new: [Vec<f64>; 4],
}

impl Pairs {
    fn add(&mut self, a: &Row, b: &Row) {
        self.n += 1;
        self.identical += (a.text == b.text) as usize;
        let metrics = |r: &Row| [r.success as u8 as f64, r.spl, r.oi, r.dt];
        for (k, (x, y)) in metrics(a).into_iter().zip(metrics(b)).enumerate() {
            self.base[k].push(x);
            self.new[k].push(y);
        }
    }

    /// `| n | identical | ΔSR | ΔSPL | ΔOI | ΔDT |` cells: SR and SPL in points.
    fn cells(&self, seed: u64) -> String {
        let mut s = format!("{} | {}", self.n, self.identical);
        for (k, scale) in [100.0, 100.0, 1.0, 1.0].into_iter().enumerate() {
            let (d, lo, hi) = paired(&self.new[k], &self.base[k], seed + k as u64);
            let _ = write!(
                s,
                " | {:+.2} [{:+.2}, {:+.2}]",
                d * scale,
                lo * scale,
                hi * scale
            );
        }
        s
    }
}

/// The comparison as Markdown: one row per method in both runs, then all of them.
fn report(base: &[Row], new: &[Row], seed: u64) -> Result<String> {
    let index: BTreeMap<(&str, &(String, String, u64)), &Row> = base
        .iter()
        .map(|r| ((r.method.as_str(), &r.episode), r))
        .collect();
    let mut methods: BTreeMap<&str, Pairs> = BTreeMap::new();
    let mut all = Pairs::default();
    for b in new {
        let Some(a) = index.get(&(b.method.as_str(), &b.episode)) else {
            continue;
        };
        methods.entry(&b.method).or_default().add(a, b);
        all.add(a, b);
    }
    if all.n == 0 {
        bail!("the two runs share no episode (same method, level, house and seed)");
    }
    let mut s = String::from(
        "| method | episodes | identical rows | SR Δ points | SPL Δ points | OI Δ | DT Δ m |\n\
         |---|---|---|---|---|---|---|\n",
    );
    for (m, p) in &methods {
        let _ = writeln!(s, "| {m} | {} |", p.cells(seed));
    }
    let _ = writeln!(s, "| all methods | {} |", all.cells(seed));
    let _ = writeln!(
        s,
        "\nNew − base, mean [95 % paired bootstrap], over the episodes both runs hold \
         ({} of {} base rows, {} new rows).",
        all.n,
        base.len(),
        new.len()
    );
    Ok(s)
}

pub fn run(args: &CompareArgs) -> Result<()> {
    let (base, new) = (read(&args.base)?, read(&args.new)?);
    print!("{}", report(&base, &new, args.seed)?);
    if let (Some(a), Some(b)) = (wall_s(&args.base), wall_s(&args.new)) {
        println!(
            "Wall time: base {a:.0} s, new {b:.0} s ({:.2} of the base's).",
            b / a
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn csv(rows: &[&str]) -> String {
        std::iter::once(HEADER)
            .chain(rows.iter().copied())
            .collect::<Vec<_>>()
            .join("\n")
    }

    #[test]
    fn paired_differences_are_the_hand_computed_ones() {
        let base = parse(
            &csv(&[
                "greedy,,h1,1,box,true,0.500000,2,10.0000,5,100,0,0,\"\"",
                "greedy,,h1,2,mug,false,0.000000,4,30.0000,9,300,0,0,\"step limit, 50\"",
                "cmar,,h1,1,box,true,0.400000,3,12.0000,4,90,4,0,\"\"",
            ]),
            "base",
        )
        .unwrap();
        let new = parse(
            &csv(&[
                "greedy,,h1,1,box,true,0.500000,2,10.0000,5,100,0,0,\"\"",
                "greedy,,h1,2,mug,true,0.300000,6,20.0000,7,200,0,0,\"\"",
                "cmar,,h2,1,box,true,0.900000,1,2.0000,2,20,2,0,\"\"",
            ]),
            "new",
        )
        .unwrap();
        assert_eq!(
            base[1].text,
            "mug,false,0.000000,4,30.0000,9,300,0,0,\"step limit, 50\""
        );
        let md = report(&base, &new, 0).unwrap();
        // Greedy pairs on both episodes: one identical; ΔSR = +50, ΔSPL = +15, ΔOI = +1,
        // ΔDT = −5. CMAR's only new row is another house's, so it has no pair.
        let greedy = md.lines().find(|l| l.starts_with("| greedy |")).unwrap();
        assert!(
            greedy.starts_with("| greedy | 2 | 1 | +50.00 ["),
            "{greedy}"
        );
        assert!(greedy.contains("| +15.00 ["), "{greedy}");
        assert!(greedy.contains("| +1.00 ["), "{greedy}");
        assert!(greedy.contains("| -5.00 ["), "{greedy}");
        assert!(!md.contains("| cmar |"), "{md}");
        assert!(md.contains("(2 of 3 base rows, 3 new rows)"), "{md}");
    }

    #[test]
    fn a_malformed_row_is_named() {
        let bad = csv(&["greedy,,h1,1,box,maybe,0.5,2,10.0,5,100,0,0,\"\""]);
        let e = parse(&bad, "runs/a/episodes.csv").unwrap_err().to_string();
        assert!(e.contains("runs/a/episodes.csv: line 2"), "{e}");
        assert!(e.contains("success `maybe`"), "{e}");
        let short = csv(&["greedy,,h1,1"]);
        let e = parse(&short, "b").unwrap_err().to_string();
        assert!(e.contains("b: line 2: 4 fields"), "{e}");
        assert!(parse("method,seed\n", "c").is_err());
    }
}
