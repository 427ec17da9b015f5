//! The benchmark's files: `summary.md` (the paper's table layout, with 95 % bootstrap
//! intervals), `summary.json`, `episodes.csv` (one row per method × episode) and
//! `timing.json`. Timings stay out of the summaries so those are byte-identical per seed.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use crate::stats::{bootstrap, mean, paired};
use crate::suite::SuiteEpisode;
use cmar_harness::episode::Outcome;

/// Figures the paper reports for IOS (Table III): SR %, SPL %, OI, DT m.
const PAPER_IOS: &[(&str, [f64; 4])] = &[
    ("random", [93.1, 50.2, 5.7, 32.9]),
    ("greedy", [85.7, 50.9, 8.1, 22.3]),
    ("esc", [95.4, 62.7, 4.1, 19.6]),
    ("unstructured-llm", [86.3, 59.4, 3.6, 18.5]),
    ("moma-llm-hydra", [92.0, 61.9, 2.7, 12.9]),
    ("moma-llm", [97.7, 63.6, 3.9, 18.2]),
    ("cmar", [98.9, 79.0, 2.9, 9.8]),
    ("moma-llm-f3dsg", [94.9, 76.1, 2.1, 8.9]),
    ("cmar-no-area-opt", [98.9, 75.1, 3.2, 12.8]),
    ("cmar-random-order", [98.9, 77.8, 3.0, 10.6]),
    ("cmar-greedy-order", [98.3, 74.9, 3.1, 11.5]),
];

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EpisodeRow {
    pub method: String,
    pub level: Option<u8>,
    pub house: String,
    pub seed: u64,
    pub target: String,
    pub success: bool,
    pub spl: f64,
    pub oi: u32,
    pub dt: f64,
    pub steps: u32,
    pub ticks: u64,
    pub reasoner_calls: u32,
    pub tokens: u64,
    pub failure: String,
    #[serde(skip)]
    pub wall_s: f64,
}

impl EpisodeRow {
    pub fn new(method: &str, ep: &SuiteEpisode, o: Outcome) -> Self {
        Self {
            method: method.to_string(),
            level: ep.level,
            house: ep.house.clone(),
            seed: ep.episode.seed,
            target: ep.episode.target.clone(),
            success: o.success,
            spl: o.spl,
            oi: o.oi,
            dt: o.dt,
            steps: o.steps,
            ticks: o.ticks,
            reasoner_calls: o.reasoner_calls,
            tokens: o.tokens,
            failure: o.failure.unwrap_or_default(),
            wall_s: o.wall_s,
        }
    }

    pub fn method_index(&self, methods: &[String]) -> usize {
        methods
            .iter()
            .position(|m| *m == self.method)
            .unwrap_or(usize::MAX)
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct MethodSummary {
    pub sr: f64,
    pub spl: f64,
    pub oi: f64,
    pub dt: f64,
    pub episodes: usize,
    pub sr_ci: [f64; 2],
    pub spl_ci: [f64; 2],
    pub oi_ci: [f64; 2],
    pub dt_ci: [f64; 2],
}

#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub methods: BTreeMap<String, MethodSummary>,
    /// Method order of the table.
    #[serde(skip)]
    pub order: Vec<String>,
    /// Paired differences `reference − method` (SPL, DT) on the same episodes.
    pub paired: BTreeMap<String, BTreeMap<String, [f64; 3]>>,
    pub reference: Option<String>,
}

fn column(rows: &[&EpisodeRow], f: impl Fn(&EpisodeRow) -> f64) -> Vec<f64> {
    rows.iter().map(|r| f(r)).collect()
}

impl Summary {
    pub fn new(methods: &[String], rows: &[EpisodeRow], seed: u64) -> Self {
        let by: BTreeMap<&str, Vec<&EpisodeRow>> = methods
            .iter()
            .map(|m| (m.as_str(), rows.iter().filter(|r| &r.method == m).collect()))
            .collect();
        let mut out = BTreeMap::new();
        for (i, (m, rs)) in by.iter().enumerate() {
            let s = seed.wrapping_add(i as u64 * 4);
            let sr = column(rs, |r| f64::from(u8::from(r.success)));
            let spl = column(rs, |r| r.spl);
            let oi = column(rs, |r| f64::from(r.oi));
            let dt = column(rs, |r| r.dt);
            let ci = |x: &[f64], k| {
                let (lo, hi) = bootstrap(x, s + k);
                [lo, hi]
            };
            out.insert(
                m.to_string(),
                MethodSummary {
                    sr: mean(&sr),
                    spl: mean(&spl),
                    oi: mean(&oi),
                    dt: mean(&dt),
                    episodes: rs.len(),
                    sr_ci: ci(&sr, 0),
                    spl_ci: ci(&spl, 1),
                    oi_ci: ci(&oi, 2),
                    dt_ci: ci(&dt, 3),
                },
            );
        }
        let reference = ["cmar"]
            .iter()
            .find(|r| by.contains_key(*r))
            .map(|r| r.to_string());
        let mut paired_out = BTreeMap::new();
        if let Some(reference) = &reference {
            let base = &by[reference.as_str()];
            for (m, rs) in &by {
                if *m == reference.as_str() {
                    continue;
                }
                let mut d = BTreeMap::new();
                for (name, f) in [
                    ("spl", (|r: &EpisodeRow| r.spl) as fn(&EpisodeRow) -> f64),
                    ("dt", |r: &EpisodeRow| r.dt),
                ] {
                    let (mu, lo, hi) = paired(&column(base, f), &column(rs, f), seed ^ 0xA5);
                    d.insert(name.to_string(), [mu, lo, hi]);
                }
                paired_out.insert(m.to_string(), d);
            }
        }
        Self {
            methods: out,
            order: methods.to_vec(),
            paired: paired_out,
            reference,
        }
    }

    /// The table; `ios` adds the paper's Table III figures beside ours.
    pub fn markdown(&self, ios: bool) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "| Method | SR % | SPL % | OI | DT m | episodes | paper SR / SPL / OI / DT |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|");
        for m in &self.order {
            let Some(x) = self.methods.get(m) else {
                continue;
            };
            let paper = PAPER_IOS
                .iter()
                .filter(|_| ios)
                .find(|(n, _)| n == m)
                .map(|(_, v)| format!("{:.1} / {:.1} / {:.1} / {:.1}", v[0], v[1], v[2], v[3]))
                .unwrap_or_else(|| "–".into());
            let _ = writeln!(
                s,
                "| {m} | {:.1} [{:.1}, {:.1}] | {:.1} [{:.1}, {:.1}] | {:.2} [{:.2}, {:.2}] | {:.1} [{:.1}, {:.1}] | {} | {paper} |",
                100.0 * x.sr, 100.0 * x.sr_ci[0], 100.0 * x.sr_ci[1],
                100.0 * x.spl, 100.0 * x.spl_ci[0], 100.0 * x.spl_ci[1],
                x.oi, x.oi_ci[0], x.oi_ci[1],
                x.dt, x.dt_ci[0], x.dt_ci[1],
                x.episodes,
            );
        }
        match &self.reference {
            Some(r) => {
                let _ = writeln!(
                    s,
                    "\nPaired differences {r} − method, mean [95 % bootstrap]:\n"
                );
                for (m, d) in &self.paired {
                    let _ =
                        writeln!(
                        s,
                        "- {m}: SPL {:+.1} [{:+.1}, {:+.1}] points, DT {:+.1} [{:+.1}, {:+.1}] m",
                        100.0 * d["spl"][0], 100.0 * d["spl"][1], 100.0 * d["spl"][2],
                        d["dt"][0], d["dt"][1], d["dt"][2]
                    );
                }
            }
            None => {
                let _ = writeln!(s, "\nNo `cmar` row in this run: no paired differences.");
            }
        }
        let _ = writeln!(
            s,
            "\nIntervals: 95 % percentile bootstrap, 2000 resamples, seeded."
        );
        s
    }
}

/// A whole run: the summary over every episode and, for NTS / TR, one per memory level.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub task: String,
    /// Which reasoner produced every number.
    pub backend: String,
    pub methods: BTreeMap<String, MethodSummary>,
    pub paired: BTreeMap<String, BTreeMap<String, [f64; 3]>>,
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub levels: BTreeMap<String, Summary>,
    /// Methods left out because they need an LLM backend.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub needs_llm: Vec<String>,
    /// How an LLM backend's answers came about (absent under the embedded backend).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub answers: Option<Answers>,
    #[serde(skip)]
    all: Summary,
}

/// An LLM run's answers, summed over its episodes' reasoners.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Answers {
    /// Questions answered.
    pub decisions: u64,
    /// Requests sent (retries and re-asks included).
    pub calls: u64,
    /// Answers read from the replay cache.
    pub replay_hits: u64,
    /// Answers the embedded fallback gave because the LLM path failed.
    pub fallbacks: u64,
}

impl Answers {
    pub fn add(&mut self, a: &cmar_commonsense::Accounting) {
        self.decisions += a.decisions;
        self.calls += a.calls;
        self.replay_hits += a.replay_hits;
        self.fallbacks += a.fallbacks.len() as u64;
    }

    /// Adds another run's (a shard's) counts.
    pub fn merge(&mut self, a: &Answers) {
        self.decisions += a.decisions;
        self.calls += a.calls;
        self.replay_hits += a.replay_hits;
        self.fallbacks += a.fallbacks;
    }
}

impl Report {
    pub fn new(
        task: &str,
        backend: &str,
        methods: &[String],
        rows: &[EpisodeRow],
        seed: u64,
    ) -> Self {
        let all = Summary::new(methods, rows, seed);
        let mut levels = BTreeMap::new();
        let mut ls: Vec<u8> = rows.iter().filter_map(|r| r.level).collect();
        ls.sort_unstable();
        ls.dedup();
        for l in ls {
            let at: Vec<EpisodeRow> = rows
                .iter()
                .filter(|r| r.level == Some(l))
                .cloned()
                .collect();
            levels.insert(
                format!("L{l}"),
                Summary::new(methods, &at, seed.wrapping_add(u64::from(l))),
            );
        }
        Self {
            task: task.to_string(),
            backend: backend.to_string(),
            methods: all.methods.clone(),
            paired: all.paired.clone(),
            levels,
            needs_llm: Vec::new(),
            answers: None,
            all,
        }
    }

    pub fn markdown(&self) -> String {
        let mut s = format!(
            "# {} — reasoner backend: {}\n\n",
            self.task.to_uppercase(),
            self.backend
        );
        if let Some(a) = &self.answers {
            let _ = writeln!(
                s,
                "{} questions answered, {} requests sent, {} answers replayed; **{} \
                 answered by the embedded fallback** (the numbers are the LLM's only where \
                 that is 0).\n",
                a.decisions, a.calls, a.replay_hits, a.fallbacks
            );
        }
        let skipped: String = self
            .needs_llm
            .iter()
            .map(|m| format!("| {m} | needs an LLM backend | | | | | |\n"))
            .collect();
        if self.levels.is_empty() {
            s += &self.all.markdown(self.task == "ios").replacen(
                "\n\n",
                &format!("\n{skipped}\n"),
                1,
            );
            return s;
        }
        for (l, summary) in &self.levels {
            let _ = writeln!(s, "## Level {}\n", &l[1..]);
            s += &summary.markdown(false);
            s.push('\n');
        }
        let _ = writeln!(s, "## All levels\n");
        s += &self.all.markdown(false);
        s
    }
}

pub fn write_all(dir: &Path, report: &Report, rows: &[EpisodeRow], wall_s: f64) -> Result<()> {
    let write = |name: &str, text: String| {
        let path = dir.join(name);
        std::fs::write(&path, text).with_context(|| format!("writing {}", path.display()))
    };
    write("summary.md", report.markdown())?;
    write("summary.json", serde_json::to_string_pretty(report)? + "\n")?;
    let mut csv = String::from("method,level,house,seed,target,success,spl,oi,dt,steps,ticks,reasoner_calls,tokens,failure\n");
    for r in rows {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{:.6},{},{:.4},{},{},{},{},\"{}\"",
            r.method,
            r.level.map(|l| l.to_string()).unwrap_or_default(),
            r.house,
            r.seed,
            r.target,
            r.success,
            r.spl,
            r.oi,
            r.dt,
            r.steps,
            r.ticks,
            r.reasoner_calls,
            r.tokens,
            r.failure.replace('"', "'")
        );
    }
    write("episodes.csv", csv)?;
    let mut per_method: BTreeMap<&str, (usize, f64)> = BTreeMap::new();
    for r in rows {
        let e = per_method.entry(r.method.as_str()).or_insert((0, 0.0));
        e.0 += 1;
        e.1 += r.wall_s;
    }
    let timing = serde_json::json!({
        "wall_s": wall_s,
        "episodes_per_s": rows.len() as f64 / wall_s.max(1e-9),
        "per_method_episodes_per_s_single_thread": per_method
            .iter()
            .map(|(m, (n, t))| (m.to_string(), *n as f64 / t.max(1e-9)))
            .collect::<BTreeMap<_, _>>(),
    });
    write("timing.json", serde_json::to_string_pretty(&timing)? + "\n")?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::suite::SuiteEpisode;
    use cmar_harness::episode::outcome;
    use cmar_msgs::{GroundTruth, Pose2, TaskState, TaskStatus};

    fn gt(dt: f64, oi: u32, seen: bool, l: f64) -> GroundTruth {
        GroundTruth {
            tick: 100,
            robot: Pose2::default(),
            distance_travelled: dt,
            object_interactions: oi,
            seen: Vec::new(),
            target_seen: seen,
            shortest_path: Some(l),
            collisions: 0,
            opened: Vec::new(),
            finished: true,
        }
    }

    fn status(state: TaskState) -> TaskStatus {
        TaskStatus {
            state,
            steps: 3,
            reasoner_calls: 0,
            tokens: 0,
            fallbacks: 0,
        }
    }

    #[test]
    fn an_llm_runs_fallbacks_are_counted_and_shown() {
        let mut acc = cmar_commonsense::Accounting {
            decisions: 5,
            calls: 7,
            replay_hits: 2,
            fallbacks: vec!["rank: timeout".into(), "label: bad json".into()],
            ..Default::default()
        };
        let mut answers = Answers::default();
        answers.add(&acc);
        acc.fallbacks.clear();
        answers.add(&acc);
        let sum = Answers {
            decisions: 10,
            calls: 14,
            replay_hits: 4,
            fallbacks: 2,
        };
        assert_eq!(answers, sum);
        let mut r = Report::new("ios", "openai", &["greedy".to_string()], &[], 0);
        // The embedded backend's summaries stay as they were: no line, no field.
        assert!(!r.markdown().contains("fallback"));
        assert!(serde_json::to_value(&r).unwrap().get("answers").is_none());
        r.answers = Some(answers);
        assert!(r
            .markdown()
            .contains("**2 answered by the embedded fallback**"));
        assert_eq!(serde_json::to_value(&r).unwrap()["answers"]["fallbacks"], 2);
    }

    #[test]
    fn metrics_of_a_hand_built_log_equal_the_hand_computed_values() {
        let fixture = cmar_sim::fixture_house().expect("the fixture house parses");
        let ep = |seed| SuiteEpisode {
            house: "h".into(),
            label: format!("h #{seed}"),
            level: None,
            episode: cmar_sim::Episode::new(fixture.clone(), Pose2::default(), "mug", seed),
        };
        let done = TaskState::Done { instance: Some(1) };
        // 1: found, path 10 m for a shortest 5 m: SPL 0.5, OI 2.
        // 2: found on the shortest path: SPL 1, OI 0 (a travelled 3 m < l = 4 m counts as l).
        // 3: done() without the bridge having seen it: a failure, SPL 0, OI 4, DT 20.
        // 4: gave up: a failure with its reason, OI 1, DT 7.
        let log = [
            outcome(&status(done.clone()), &gt(10.0, 2, true, 5.0), 0.0),
            outcome(&status(done.clone()), &gt(3.0, 0, true, 4.0), 0.0),
            outcome(&status(done), &gt(20.0, 4, false, 6.0), 0.0),
            outcome(
                &status(TaskState::Failed("step limit".into())),
                &gt(7.0, 1, false, 2.0),
                0.0,
            ),
        ];
        assert!((log[0].spl - 0.5).abs() < 1e-12);
        assert!((log[1].spl - 1.0).abs() < 1e-12);
        assert_eq!(
            log[2].failure.as_deref(),
            Some("done() without having seen the target")
        );
        assert_eq!(log[3].failure.as_deref(), Some("step limit"));
        let rows: Vec<EpisodeRow> = log
            .into_iter()
            .enumerate()
            .map(|(i, o)| EpisodeRow::new("greedy", &ep(i as u64), o))
            .collect();
        let s = Summary::new(&["greedy".to_string()], &rows, 7);
        let m = &s.methods["greedy"];
        assert_eq!(m.episodes, 4);
        assert!((m.sr - 0.5).abs() < 1e-12, "SR {}", m.sr);
        assert!((m.spl - 1.5 / 4.0).abs() < 1e-12, "SPL {}", m.spl);
        assert!((m.oi - 7.0 / 4.0).abs() < 1e-12, "OI {}", m.oi);
        assert!((m.dt - 40.0 / 4.0).abs() < 1e-12, "DT {}", m.dt);
        assert!(m.sr_ci[0] <= m.sr && m.sr <= m.sr_ci[1]);
        // Percent in Markdown, fractions in JSON.
        assert!(s.markdown(false).contains("| greedy | 50.0 ["));
        let json = serde_json::to_value(&s).expect("a summary serialises");
        assert_eq!(json["methods"]["greedy"]["sr"], 0.5);
    }
}
