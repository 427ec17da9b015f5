//! `cmar bench fuzz`: every decoder of the contract (bincode and JSON, per schema) and
//! every file parser a user feeds the runtime (parameters, scenes, episodes, LLM replies)
//! under seeded mutations of valid inputs. Each target runs in a child process of its own,
//! so an abort (which no `catch_unwind` sees) is counted against the target that caused
//! it instead of ending the run; the table reports cases, panics, aborts and the slowest
//! decode.

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use anyhow::{anyhow, bail, Context, Result};
use cmar_msgs::fuzz::{self, FuzzReport};
use cmar_msgs::{Format, Schema};

#[derive(clap::Args, Debug)]
#[command(after_help = "Example: cmar bench fuzz --cases 100000 --out results/bench-fuzz.txt")]
pub struct FuzzArgs {
    /// Cases per target (each schema in each format is a target, and each parser).
    #[arg(long, default_value_t = 100_000)]
    pub cases: u64,
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Only targets whose name contains this text.
    #[arg(long)]
    pub only: Option<String>,
    /// Also write the table to this file.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Run one target in this process and print its report as JSON (used by the parent).
    #[arg(long, hide = true)]
    pub child: Option<String>,
}

/// Every target's name, in the table's order.
fn targets() -> Vec<String> {
    let mut t = Vec::new();
    for schema in Schema::ALL {
        for format in [Format::Bincode, Format::Json] {
            t.push(cmar_msgs::WireEncoding::new(format, schema).to_string());
        }
    }
    for parser in PARSERS {
        t.push(parser.to_string());
    }
    t
}

const PARSERS: [&str; 5] = [
    "params.toml",
    "zenoh.json5",
    "scene.json",
    "episode.json",
    "llm-reply",
];

fn run_target(name: &str, cases: u64, seed: u64) -> Result<FuzzReport> {
    for schema in Schema::ALL {
        for format in [Format::Bincode, Format::Json] {
            if cmar_msgs::WireEncoding::new(format, schema).to_string() == name {
                return Ok(fuzz::run_schema(schema, format, cases, seed));
            }
        }
    }
    let text = |path: &str| -> Result<Vec<u8>> {
        std::fs::read(path).with_context(|| format!("reading the seed input {path}"))
    };
    let utf8 = |b: &[u8]| std::str::from_utf8(b).ok().map(str::to_string);
    Ok(match name {
        "params.toml" => fuzz::run(name, &[text("config/cmar.toml")?], cases, seed, |b| {
            utf8(b).is_some_and(|t| cmar_node::params::Params::from_toml(&t, "fuzz").is_ok())
        }),
        "zenoh.json5" => {
            let seed_text = text("config/zenoh/robot-peer.json5")?;
            fuzz::run(name, &[seed_text], cases, seed, |b| {
                utf8(b).is_some_and(|t| zenoh::Config::from_json5(&t).is_ok())
            })
        }
        "scene.json" => {
            let seed_text = text("config/scenes/fixture_house.json")?;
            fuzz::run(name, &[seed_text], cases, seed, |b| {
                utf8(b).is_some_and(|t| cmar_sim::Scene::from_json_str(&t).is_ok())
            })
        }
        "episode.json" => {
            let params = cmar_node::params::Params::load("config/cmar.toml".as_ref())?;
            let scene = cmar_sim::Scene::load("config/scenes/fixture_house.json".as_ref())?;
            let ep = cmar_sim::Episode::ios(scene, "fork", 2, &params.fetch)?;
            fuzz::run(name, &[ep.to_json().into_bytes()], cases, seed, |b| {
                utf8(b).is_some_and(|t| cmar_sim::Episode::from_json_str(&t).is_ok())
            })
        }
        "llm-reply" => {
            use cmar_commonsense::prompts::parse_reply;
            use cmar_commonsense::Task;
            let task = Task::Classify {
                names: vec!["fridge".into(), "mug".into(), "table".into()],
            };
            let reply = br#"{"containers": ["fridge", "table"], "movables": ["mug"]}"#;
            fuzz::run(name, &[reply.to_vec()], cases, seed, |b| {
                utf8(b).is_some_and(|t| parse_reply(&task, &t).is_ok())
            })
        }
        other => bail!(
            "no fuzz target {other:?}; targets: {}",
            targets().join(", ")
        ),
    })
}

/// One row per target; an abort is a child that died without a report.
struct Row {
    name: String,
    report: Option<FuzzReport>,
    aborted: Option<String>,
    wall_s: f64,
}

fn spawn(name: &str, args: &FuzzArgs) -> Result<Row> {
    let started = Instant::now();
    let out = Command::new(std::env::current_exe()?)
        .args(["bench", "fuzz", "--child", name])
        .args(["--cases", &args.cases.to_string()])
        .args(["--seed", &args.seed.to_string()])
        // The child's panic messages are counted in its report, not printed per case.
        .env("RUST_BACKTRACE", "0")
        .output()
        .with_context(|| format!("starting the fuzz child for {name}"))?;
    let wall_s = started.elapsed().as_secs_f64();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let report = stdout
        .lines()
        .last()
        .and_then(|l| serde_json::from_str::<FuzzReport>(l).ok());
    let aborted = match (&report, out.status.success()) {
        (Some(_), true) => None,
        _ => Some(format!(
            "{}: {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
                .lines()
                .rev()
                .find(|l| !l.trim().is_empty())
                .unwrap_or("")
        )),
    };
    Ok(Row {
        name: name.to_string(),
        report,
        aborted,
        wall_s,
    })
}

pub fn run(args: &FuzzArgs) -> Result<()> {
    if let Some(name) = &args.child {
        // Panics are expected to be counted, not printed once per case.
        std::panic::set_hook(Box::new(|_| {}));
        let report = run_target(name, args.cases, args.seed)?;
        println!("{}", serde_json::to_string(&report)?);
        return Ok(());
    }
    let names: Vec<String> = targets()
        .into_iter()
        .filter(|t| args.only.as_ref().is_none_or(|o| t.contains(o.as_str())))
        .collect();
    if names.is_empty() {
        bail!("no fuzz target matches {:?}", args.only);
    }
    let started = Instant::now();
    let mut rows = Vec::new();
    for name in &names {
        rows.push(spawn(name, args)?);
        eprint!(".");
    }
    eprintln!();
    let table = render(&rows, args, started.elapsed().as_secs_f64());
    print!("{table}");
    if let Some(out) = &args.out {
        std::fs::write(out, &table).with_context(|| format!("writing {}", out.display()))?;
    }
    let failed: Vec<&str> = rows
        .iter()
        .filter(|r| r.aborted.is_some() || r.report.as_ref().is_some_and(|r| r.panics > 0))
        .map(|r| r.name.as_str())
        .collect();
    if !failed.is_empty() {
        return Err(anyhow!("panics or aborts in {}", failed.join(", ")));
    }
    Ok(())
}

fn render(rows: &[Row], args: &FuzzArgs, total_s: f64) -> String {
    let mut s = format!(
        "cmar bench fuzz --cases {} --seed {}: {} targets, {:.0} s\n\n",
        args.cases,
        args.seed,
        rows.len(),
        total_s
    );
    s.push_str(
        "| target | cases | accepted | rejected | panics | aborts | slowest µs (bytes) | worst µs/KiB: once, re-timed | wall s |\n",
    );
    s.push_str("|---|---|---|---|---|---|---|---|---|\n");
    let (mut cases, mut panics, mut aborts) = (0, 0, 0);
    let (mut worst, mut worst_retimed) = (0.0f64, 0.0f64);
    for r in rows {
        match (&r.report, &r.aborted) {
            (Some(f), None) => {
                cases += f.cases;
                panics += f.panics;
                worst = worst.max(f.worst_us_per_kib);
                worst_retimed = worst_retimed.max(f.worst_us_per_kib_retimed);
                s.push_str(&format!(
                    "| {} | {} | {} | {} | {} | 0 | {:.1} ({}) | {:.1}, {:.1} | {:.1} |\n",
                    r.name,
                    f.cases,
                    f.accepted,
                    f.rejected,
                    f.panics,
                    f.slowest_us,
                    f.slowest_len,
                    f.worst_us_per_kib,
                    f.worst_us_per_kib_retimed,
                    r.wall_s
                ));
            }
            (_, why) => {
                aborts += 1;
                s.push_str(&format!(
                    "| {} | - | - | - | - | 1 ({}) | - | - | {:.1} |\n",
                    r.name,
                    why.as_deref().unwrap_or("no report"),
                    r.wall_s
                ));
            }
        }
    }
    s.push_str(&format!(
        "\n{cases} cases, {panics} panics, {aborts} aborts; slowest decode {worst_retimed:.1} µs per KiB \
         re-timed ({worst:.1} as first timed, preemption included; goal: under 1000)\n"
    ));
    s
}
