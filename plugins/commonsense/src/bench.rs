//! The figures of `cmar bench commonsense`: MiniLM latency per phrase (goal p50 < 10 ms),
//! the cost of a cached lookup, and top-1/top-3 receptacle accuracy on the Housekeep
//! objects held out of the table, embedded backend vs embeddings alone.

use std::fmt;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use cmar_node::params::CommonsenseParams;
use serde::Serialize;

use crate::embed::{model_dir, Embeddings, BATCH};
use crate::embedded::EmbeddedReasoner;
use crate::error::Result;
use crate::eval::{placement_accuracy, PlacementScore};
use crate::normalize::phrase;
use crate::placement::PlacementTable;

#[derive(Debug, Clone, Serialize)]
pub struct Latency {
    pub n: usize,
    pub p50_ms: f64,
    pub p90_ms: f64,
    pub max_ms: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct Score {
    pub objects: usize,
    pub top1: f64,
    pub top3: f64,
}

impl From<PlacementScore> for Score {
    fn from(s: PlacementScore) -> Self {
        Self {
            objects: s.objects,
            top1: s.top1,
            top3: s.top3,
        }
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    pub model_dir: PathBuf,
    pub model_load_ms: f64,
    pub embed: Latency,
    /// Per phrase, embedding `BATCH` phrases per forward pass (time of a batch / its size).
    pub embed_batched: Latency,
    pub cached_lookup_ns: f64,
    pub slots: usize,
    pub min_share: f64,
    pub heldout_embedded: Score,
    pub heldout_embeddings_only: Score,
    pub in_table_embedded: Score,
    pub in_table_embeddings_only: Score,
    pub heldout_eval_s: f64,
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Measures everything; `phrases` distinct phrases are timed, `lookups` cached lookups.
pub fn run(
    cfg: &CommonsenseParams,
    phrases: usize,
    lookups: usize,
    min_share: f64,
) -> Result<BenchReport> {
    let dir = model_dir(&cfg.model_dir);
    let t = Instant::now();
    let emb = Arc::new(Embeddings::load(&dir)?);
    let model_load_ms = t.elapsed().as_secs_f64() * 1e3;

    let train = PlacementTable::train()?;
    let heldout = PlacementTable::heldout()?;
    let mut texts: Vec<String> = train
        .objects()
        .iter()
        .chain(heldout.objects())
        .chain(train.receptacles())
        .map(|s| phrase(s))
        .collect();
    texts.sort();
    texts.dedup();
    texts.truncate(phrases.max(1));
    // The first forward pass allocates: not counted.
    emb.embed_uncached("warm up")?;
    let mut ms = Vec::with_capacity(texts.len());
    for p in &texts {
        let t = Instant::now();
        emb.embed_uncached(p)?;
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    ms.sort_by(f64::total_cmp);
    let mut batched = Vec::new();
    for chunk in texts.chunks(BATCH) {
        let refs: Vec<&str> = chunk.iter().map(String::as_str).collect();
        let t = Instant::now();
        emb.embed_batch_uncached(&refs)?;
        let per = t.elapsed().as_secs_f64() * 1e3 / refs.len() as f64;
        batched.extend(std::iter::repeat_n(per, refs.len()));
    }
    batched.sort_by(f64::total_cmp);
    for p in &texts {
        emb.get(p)?;
    }
    let t = Instant::now();
    let mut checksum = 0.0f32;
    for i in 0..lookups {
        checksum += emb.get(&texts[i % texts.len()])?[0];
    }
    let cached_lookup_ns = t.elapsed().as_secs_f64() * 1e9 / lookups.max(1) as f64;
    std::hint::black_box(checksum);

    let embedded = EmbeddedReasoner::new(emb.clone(), cfg.clone())?;
    let only = EmbeddedReasoner::embeddings_only(emb, cfg.clone())?;
    let t = Instant::now();
    let heldout_embedded = placement_accuracy(&embedded, &heldout, min_share)?.into();
    let heldout_eval_s = t.elapsed().as_secs_f64();
    Ok(BenchReport {
        model_dir: dir,
        model_load_ms,
        embed: Latency {
            n: ms.len(),
            p50_ms: percentile(&ms, 0.5),
            p90_ms: percentile(&ms, 0.9),
            max_ms: percentile(&ms, 1.0),
        },
        embed_batched: Latency {
            n: batched.len(),
            p50_ms: percentile(&batched, 0.5),
            p90_ms: percentile(&batched, 0.9),
            max_ms: percentile(&batched, 1.0),
        },
        cached_lookup_ns,
        slots: train.slots().len(),
        min_share,
        heldout_embedded,
        heldout_embeddings_only: placement_accuracy(&only, &heldout, min_share)?.into(),
        in_table_embedded: placement_accuracy(&embedded, &train, min_share)?.into(),
        in_table_embeddings_only: placement_accuracy(&only, &train, min_share)?.into(),
        heldout_eval_s,
    })
}

impl fmt::Display for BenchReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "cmar bench commonsense  (MiniLM from {})",
            self.model_dir.display()
        )?;
        writeln!(
            f,
            "  model load + sha256 check     {:8.1} ms",
            self.model_load_ms
        )?;
        let e = &self.embed;
        writeln!(
            f,
            "  embedding per phrase (n={})  p50 {:.2} ms  p90 {:.2} ms  max {:.2} ms  (goal p50 < 10 ms: {})",
            e.n,
            e.p50_ms,
            e.p90_ms,
            e.max_ms,
            if e.p50_ms < 10.0 { "met" } else { "MISSED" }
        )?;
        let e = &self.embed_batched;
        writeln!(
            f,
            "  same, {BATCH} per forward pass  p50 {:.2} ms  p90 {:.2} ms  max {:.2} ms  (goal p50 < 10 ms: {})",
            e.p50_ms,
            e.p90_ms,
            e.max_ms,
            if e.p50_ms < 10.0 { "met" } else { "MISSED" }
        )?;
        writeln!(
            f,
            "  cached lookup                 {:8.0} ns",
            self.cached_lookup_ns
        )?;
        writeln!(
            f,
            "  receptacle ranking over {} room|receptacle slots; correct = at least {:.0}% of annotators",
            self.slots,
            self.min_share * 100.0
        )?;
        for (name, s) in [
            (
                "held out: embedded (table kNN + MiniLM)",
                &self.heldout_embedded,
            ),
            ("held out: embeddings alone", &self.heldout_embeddings_only),
            ("in table: embedded (reference)", &self.in_table_embedded),
            ("in table: embeddings alone", &self.in_table_embeddings_only),
        ] {
            writeln!(
                f,
                "    {name:<40} objects {:3}  top-1 {:5.1}%  top-3 {:5.1}%",
                s.objects,
                s.top1 * 100.0,
                s.top3 * 100.0
            )?;
        }
        write!(
            f,
            "  held-out evaluation (cold table embeddings) {:.2} s",
            self.heldout_eval_s
        )
    }
}
