//! `cmar bench <task> --prior-sweep 0,0.25,...`: the reasoner's quality as the controlled
//! variable. The same suite runs once per oracle share λ of the placement prior (the
//! embedded answers at 0, the world generator's own at 1, the blend between), each into
//! `OUT/lambda-λ/` with its own summary, then `OUT/<task>.png` draws SPL, OI and DT
//! against λ for every method and `OUT/sweep.md` lists the numbers with CMAR's paired
//! differences, so one can read off at which λ CMAR's structure starts to pay.

use std::fmt::Write as _;

use anyhow::{bail, Context, Result};
use cmar_commonsense::Prior;
use cmar_sim::episode::Task;

use crate::figure::{self, Series};
use crate::report::Report;
use crate::suites::{run_one, BenchArgs};

/// The prior of oracle share `l`: the plain names at the ends, so that their summaries
/// read as the single-prior runs do.
fn prior_of(l: f64) -> Result<Prior> {
    Ok(match l {
        0.0 => Prior::Embedded,
        1.0 => Prior::Oracle,
        l if (0.0..=1.0).contains(&l) => Prior::Mix(l),
        l => bail!("--prior-sweep: λ = {l} is outside 0..=1"),
    })
}

pub fn run(task: Task, args: &BenchArgs) -> Result<()> {
    let mut runs: Vec<(f64, Report)> = Vec::new();
    for &l in &args.prior_sweep {
        let mut one = args.clone();
        one.prior_sweep.clear();
        one.prior = Some(prior_of(l)?);
        one.out = args.out.join(format!("lambda-{l}"));
        eprintln!(
            "prior sweep: λ = {l} ({}) into {}",
            prior_of(l)?,
            one.out.display()
        );
        let report = run_one(task, &one)?.context("a sweep runs whole suites, not shards")?;
        runs.push((l, report));
    }
    let task_name = format!("{task:?}").to_lowercase();
    let Some((_, first)) = runs.first() else {
        bail!("--prior-sweep needs at least one λ");
    };
    let methods: Vec<String> = first.methods.keys().cloned().collect();
    let series: Vec<Series> = methods
        .iter()
        .map(|m| Series {
            method: m.clone(),
            points: runs
                .iter()
                .filter_map(|(l, r)| r.methods.get(m).map(|s| (*l, s.clone())))
                .collect(),
        })
        .collect();
    let backend = first.backend.split(" · ").next().unwrap_or("embedded");
    let title = format!(
        "{} - {} episodes per method - reasoner backend {backend}, placement prior swept",
        task_name.to_uppercase(),
        first.methods.values().next().map_or(0, |s| s.episodes)
    );
    let png = args.out.join(format!("{task_name}.png"));
    figure::write(&png, &title, &series)?;
    let md = args.out.join("sweep.md");
    std::fs::write(&md, markdown(&task_name, backend, &runs))
        .with_context(|| format!("writing {}", md.display()))?;
    println!(
        "prior sweep written to {} and {}",
        png.display(),
        md.display()
    );
    Ok(())
}

/// The sweep's numbers: each method at each λ, and CMAR's paired differences.
fn markdown(task: &str, backend: &str, runs: &[(f64, Report)]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# {} prior sweep — reasoner backend: {backend}; prior: λ·oracle + (1 − λ)·embedded\n",
        task.to_uppercase()
    );
    let _ = writeln!(s, "| λ | Method | SR % | SPL % | OI | DT m |");
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for (l, r) in runs {
        for (m, v) in &r.methods {
            let _ = writeln!(
                s,
                "| {l} | {m} | {:.1} | {:.1} [{:.1}, {:.1}] | {:.2} | {:.1} [{:.1}, {:.1}] |",
                100.0 * v.sr,
                100.0 * v.spl,
                100.0 * v.spl_ci[0],
                100.0 * v.spl_ci[1],
                v.oi,
                v.dt,
                v.dt_ci[0],
                v.dt_ci[1]
            );
        }
    }
    let _ = writeln!(
        s,
        "\nPaired differences cmar − method, mean [95 % bootstrap]:\n"
    );
    let _ = writeln!(s, "| λ | method | SPL points | DT m |");
    let _ = writeln!(s, "|---|---|---|---|");
    for (l, r) in runs {
        for (m, d) in &r.paired {
            let (spl, dt) = (d["spl"], d["dt"]);
            let _ = writeln!(
                s,
                "| {l} | {m} | {:+.1} [{:+.1}, {:+.1}] | {:+.1} [{:+.1}, {:+.1}] |",
                100.0 * spl[0],
                100.0 * spl[1],
                100.0 * spl[2],
                dt[0],
                dt[1],
                dt[2]
            );
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ends_of_the_sweep_are_the_plain_priors() {
        assert_eq!(prior_of(0.0).unwrap(), Prior::Embedded);
        assert_eq!(prior_of(1.0).unwrap(), Prior::Oracle);
        assert_eq!(prior_of(0.5).unwrap(), Prior::Mix(0.5));
        assert!(prior_of(1.5).is_err());
    }
}
