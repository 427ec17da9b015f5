//! `cmar replay FILE --into NODE`: one node re-run on the inputs a recording holds, under
//! the lockstep schedule, with each of its outputs checked against the recorded one byte
//! for byte. A node is deterministic given its inputs in (tick, key, seq) order, and the
//! zenoh executor delivers exactly what the lockstep executor does, so a field log turns
//! into a test: the node reproduces its recorded outputs, or the first that differs is
//! named with its key and tick.
//!
//! Delivery follows the lockstep executor: a message stamped tick k from a node ranked
//! before this one arrives at tick k, one from a node ranked after it at tick k + 1, and
//! the node runs every tick from 0 to the last recorded one. Queries are not in a
//! recording, so a node that asks one fails the replay with the key it asked.

use std::collections::{BTreeMap, VecDeque};

use anyhow::{anyhow, bail, Result};
use cmar_msgs::{Msg, Stamped};
use cmar_node::{Ctx, Graph, Input, Node, QueryError, QueryPort};

/// One recorded sample, decoded.
pub struct Recorded {
    pub key: String,
    pub payload: Vec<u8>,
    pub stamped: Stamped,
}

/// What a re-run reproduced: per output key, the number of outputs that matched.
#[derive(Debug, Default, PartialEq, Eq)]
pub struct Reproduced {
    pub outputs: BTreeMap<String, u64>,
    pub inputs: u64,
    pub ticks: u64,
    /// Inputs the node refused with an error (the executor logs those and goes on).
    pub refused: u64,
}

impl Reproduced {
    pub fn line(&self, node: &str) -> String {
        let total: u64 = self.outputs.values().sum();
        let per_key = self
            .outputs
            .iter()
            .map(|(k, n)| format!("{k} {n}"))
            .collect::<Vec<_>>()
            .join(", ");
        format!(
            "{node}: {total} of {total} recorded outputs reproduced byte for byte ({per_key}) \
             from {} inputs over {} ticks{}",
            self.inputs,
            self.ticks,
            if self.refused > 0 {
                format!("; {} inputs refused, as when recorded", self.refused)
            } else {
                String::new()
            }
        )
    }
}

struct NoQueries;

impl QueryPort for NoQueries {
    fn query(&mut self, key: &str, _: Option<Msg>, _: u64) -> Result<Msg, QueryError> {
        Err(QueryError::Failed {
            key: key.to_string(),
            reason: "a recording holds no query replies".into(),
        })
    }
    fn required_tick(&self, _: &str, tick: u64) -> u64 {
        tick
    }
}

/// The payload bytes `stamped` goes on the wire as (the zenoh executor's encoding).
fn wire_bytes(stamped: &Stamped) -> Result<Vec<u8>> {
    let (_, segments) = cmar_msgs::encode_segments(stamped).map_err(|e| anyhow!("{e}"))?;
    Ok(segments.concat())
}

/// Re-runs `node`, the node of `graph` named by its spec, on `recording`.
pub fn resimulate(
    mut node: Box<dyn Node>,
    graph: &Graph,
    recording: Vec<Recorded>,
) -> Result<Reproduced> {
    let name = node.spec().name;
    let me = graph
        .index_of(&name)
        .ok_or_else(|| anyhow!("{name} is not a node of the robot graph"))?;
    let publisher_of =
        |key: &str| (0..graph.len()).find(|&i| graph.spec(i).publishes.iter().any(|p| p == key));
    let last_tick = recording
        .iter()
        .map(|r| r.stamped.tick)
        .max()
        .ok_or_else(|| anyhow!("the recording holds no messages"))?;
    let mut inboxes: BTreeMap<u64, Vec<Input>> = BTreeMap::new();
    let mut expected: BTreeMap<String, VecDeque<Recorded>> = BTreeMap::new();
    let mut report = Reproduced::default();
    for r in recording {
        if r.stamped.source == name && graph.spec(me).publishes.contains(&r.key) {
            expected.entry(r.key.clone()).or_default().push_back(r);
        } else if graph.subscribes(me, &r.key) && r.stamped.source != name {
            let delivered = match publisher_of(&r.key) {
                Some(p) if p > me => r.stamped.tick + 1,
                _ => r.stamped.tick,
            };
            report.inputs += 1;
            inboxes.entry(delivered).or_default().push(Input {
                key: r.key,
                stamped: r.stamped,
            });
        }
    }
    for queue in expected.values_mut() {
        queue.make_contiguous().sort_by_key(|r| r.stamped.seq);
    }
    for tick in 0..=last_tick {
        let mut inbox = inboxes.remove(&tick).unwrap_or_default();
        inbox.sort_by(Input::delivery_order);
        let mut port = NoQueries;
        let mut ctx = Ctx::new(tick, &mut port);
        for input in &inbox {
            if node.on_input(input, &mut ctx).is_err() {
                report.refused += 1;
            }
        }
        node.on_tick(&mut ctx)
            .map_err(|e| anyhow!("{name} failed at tick {tick}: {e}"))?;
        for (key, msg) in ctx.take_outputs() {
            let Some(want) = expected.get_mut(&key).and_then(|q| q.pop_front()) else {
                bail!("{name} published on {key} at tick {tick}, and the recording has no more outputs there");
            };
            if want.stamped.tick != tick {
                bail!(
                    "{name}'s output #{} on {key} came at tick {tick}, recorded at tick {}",
                    report.outputs.get(&key).copied().unwrap_or(0) + 1,
                    want.stamped.tick
                );
            }
            let got = wire_bytes(&Stamped {
                tick,
                seq: want.stamped.seq,
                source: want.stamped.source.clone(),
                msg,
            })?;
            if got != want.payload {
                let at = got
                    .iter()
                    .zip(&want.payload)
                    .position(|(a, b)| a != b)
                    .unwrap_or(got.len().min(want.payload.len()));
                bail!(
                    "{name}'s output #{} on {key} at tick {tick} differs from the recording: \
                     {} bytes against {}, first difference at byte {at}",
                    report.outputs.get(&key).copied().unwrap_or(0) + 1,
                    got.len(),
                    want.payload.len()
                );
            }
            *report.outputs.entry(key).or_insert(0) += 1;
        }
        report.ticks += 1;
    }
    for (key, left) in &expected {
        if !left.is_empty() {
            bail!(
                "the recording has {} more outputs of {name} on {key} than the re-run produced",
                left.len()
            );
        }
    }
    if report.outputs.is_empty() {
        bail!("the recording holds no outputs of {name} to check");
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use cmar_msgs::Keys;
    use cmar_node::diag::{Pace, Pulse, Relay, Sink};
    use cmar_node::Lockstep;

    fn nodes(keys: &Keys) -> Vec<Box<dyn Node>> {
        vec![
            Box::new(Pulse::new(keys.clone(), 64, Pace::Lockstep, Some(20), true)),
            Box::new(Relay::new(keys.clone())),
            Box::new(Sink::new(keys.clone())),
        ]
    }

    /// Every message of a 20-pulse run, as a recorder would have kept it.
    fn recording(keys: &Keys) -> (Graph, Vec<Recorded>) {
        let mut bus = Lockstep::new(nodes(keys), &keys.sim_all()).expect("graph");
        let tap = bus.tap(&format!("{}/**", keys.root()));
        for _ in 0..25 {
            bus.step();
        }
        let graph = bus.graph().clone();
        let recorded = bus
            .drain_tap(tap)
            .into_iter()
            .map(|i| Recorded {
                payload: wire_bytes(&i.stamped).expect("encode"),
                key: i.key,
                stamped: i.stamped,
            })
            .collect();
        (graph, recorded)
    }

    #[test]
    fn a_node_reproduces_its_recorded_outputs_and_a_changed_one_is_named() {
        let keys = Keys::new("t").expect("keys");
        let (graph, recorded) = recording(&keys);
        let relay = Box::new(Relay::new(keys.clone()));
        let report = resimulate(relay, &graph, recorded).expect("reproduced");
        // The relay republishes every pulse it gets.
        assert!(report.inputs >= 20, "{report:?}");
        assert_eq!(report.outputs.values().sum::<u64>(), report.inputs);

        let (graph, mut recorded) = recording(&keys);
        let relayed = recorded
            .iter_mut()
            .filter(|r| r.key.ends_with("diag/relay"))
            .nth(7)
            .expect("an eighth relayed pulse");
        let last = relayed.payload.len() - 1;
        relayed.payload[last] ^= 1;
        let err = resimulate(Box::new(Relay::new(keys.clone())), &graph, recorded)
            .expect_err("a changed output is found");
        let text = err.to_string();
        assert!(text.contains("output #8 on cmar/t/diag/relay"), "{text}");
        assert!(text.contains("differs from the recording"), "{text}");
    }

    #[test]
    fn a_recording_without_the_nodes_outputs_checks_nothing_and_says_so() {
        let keys = Keys::new("t").expect("keys");
        let (graph, recorded) = recording(&keys);
        let inputs_only = recorded
            .into_iter()
            .filter(|r| !r.key.ends_with("diag/relay"))
            .collect();
        let err = resimulate(Box::new(Relay::new(keys.clone())), &graph, inputs_only)
            .expect_err("nothing to check");
        assert!(
            err.to_string()
                .contains("the recording has no more outputs there"),
            "{err}"
        );
    }
}
