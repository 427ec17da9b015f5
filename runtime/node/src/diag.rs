//! Diagnostic nodes: a pulse source, a relay and a sink over `diag/*` keys. They check a
//! deployment end to end (`cmar up --graph diag`), drive the transport benchmark and
//! prove that both executors deliver the same message sequence.

use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use cmar_msgs::{Blob, Keys, Msg};

use crate::node::{Ctx, Input, Node, NodeError, NodeSpec, Role};

/// Wall-clock microseconds, written into pulses to measure latency.
pub fn now_micros() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0)
}

/// Payload of a pulse: its counter, the send time, then padding to `size` bytes.
pub fn pulse_payload(counter: u64, size: usize) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(size.max(16));
    bytes.extend_from_slice(&counter.to_le_bytes());
    bytes.extend_from_slice(&now_micros().to_le_bytes());
    bytes.resize(size.max(16), 0xA5);
    bytes
}

/// Reads `(counter, sent_micros)` back from a pulse payload.
pub fn read_pulse(bytes: &[u8]) -> Option<(u64, u64)> {
    let c = u64::from_le_bytes(bytes.get(0..8)?.try_into().ok()?);
    let t = u64::from_le_bytes(bytes.get(8..16)?.try_into().ok()?);
    Some((c, t))
}

/// How a pulse source paces itself.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pace {
    /// Tick as soon as the feedback of the previous tick is in (simulated time).
    Lockstep,
    /// Tick at most once per period (wall-clock time, as on hardware).
    Every(Duration),
}

/// Source: each tick publishes one pulse on `diag/pulse` (bridge role: owns the clock).
/// With `feedback`, it also subscribes to `diag/echo`, closing the loop like a bridge
/// waiting for actuation.
pub struct Pulse {
    keys: Keys,
    size: usize,
    pace: Pace,
    limit: Option<u64>,
    feedback: bool,
    counter: u64,
    last: Option<Instant>,
    pub echoes: Vec<u64>,
}

impl Pulse {
    pub fn new(keys: Keys, size: usize, pace: Pace, limit: Option<u64>, feedback: bool) -> Self {
        Self {
            keys,
            size,
            pace,
            limit,
            feedback,
            counter: 0,
            last: None,
            echoes: Vec::new(),
        }
    }
}

fn diag(keys: &Keys, name: &str) -> String {
    keys.diag(name).expect("diag names are constant and valid")
}

fn blob(input: &Input) -> Result<&[u8], NodeError> {
    match input.msg() {
        Msg::Blob(b) => Ok(&b.bytes),
        other => Err(NodeError::unexpected(&input.key, other)),
    }
}

impl Node for Pulse {
    fn spec(&self) -> NodeSpec {
        let spec = NodeSpec::new("pulse", Role::Bridge).publish(diag(&self.keys, "pulse"));
        if self.feedback {
            spec.subscribe(diag(&self.keys, "echo"))
        } else {
            spec
        }
    }

    fn on_input(&mut self, input: &Input, _: &mut Ctx<'_>) -> Result<(), NodeError> {
        let bytes = blob(input)?;
        let (c, _) = read_pulse(bytes).ok_or_else(|| NodeError::Failed("short echo".into()))?;
        self.echoes.push(c);
        Ok(())
    }

    fn on_tick(&mut self, ctx: &mut Ctx<'_>) -> Result<(), NodeError> {
        self.last = Some(Instant::now());
        let bytes = pulse_payload(self.counter, self.size);
        ctx.publish(
            diag(&self.keys, "pulse"),
            Msg::Blob(Blob {
                bytes: bytes.into(),
            }),
        );
        self.counter += 1;
        if self.limit.is_some_and(|l| self.counter >= l) {
            ctx.request_stop();
        }
        Ok(())
    }

    fn is_idle(&self) -> bool {
        match (self.pace, self.last) {
            (Pace::Every(period), Some(last)) => last.elapsed() < period,
            _ => false,
        }
    }
}

/// Relay: republishes every pulse on `diag/relay`, its counter transformed (× 3 + 1), so
/// that order and content errors show downstream.
pub struct Relay {
    keys: Keys,
}

impl Relay {
    pub fn new(keys: Keys) -> Self {
        Self { keys }
    }
}

impl Node for Relay {
    fn spec(&self) -> NodeSpec {
        NodeSpec::new("relay", Role::Robot)
            .subscribe(diag(&self.keys, "pulse"))
            .publish(diag(&self.keys, "relay"))
    }

    fn on_input(&mut self, input: &Input, ctx: &mut Ctx<'_>) -> Result<(), NodeError> {
        let mut bytes = blob(input)?.to_vec();
        let (c, _) = read_pulse(&bytes).ok_or_else(|| NodeError::Failed("short pulse".into()))?;
        bytes[0..8].copy_from_slice(&(c * 3 + 1).to_le_bytes());
        ctx.publish(
            diag(&self.keys, "relay"),
            Msg::Blob(Blob {
                bytes: bytes.into(),
            }),
        );
        Ok(())
    }

    fn on_tick(&mut self, _: &mut Ctx<'_>) -> Result<(), NodeError> {
        Ok(())
    }
}

/// Sink: records `(tick, counter)` of every relayed pulse and echoes it back.
pub struct Sink {
    keys: Keys,
    pub received: Vec<(u64, u64)>,
    /// One-way latency from the pulse's send time, microseconds.
    pub latencies: Vec<u64>,
}

impl Sink {
    pub fn new(keys: Keys) -> Self {
        Self {
            keys,
            received: Vec::new(),
            latencies: Vec::new(),
        }
    }
}

impl Node for Sink {
    fn spec(&self) -> NodeSpec {
        NodeSpec::new("sink", Role::Robot)
            .subscribe(diag(&self.keys, "relay"))
            .publish(diag(&self.keys, "echo"))
    }

    fn on_input(&mut self, input: &Input, ctx: &mut Ctx<'_>) -> Result<(), NodeError> {
        let bytes = blob(input)?;
        let (c, sent) = read_pulse(bytes).ok_or_else(|| NodeError::Failed("short relay".into()))?;
        self.received.push((input.stamped.tick, c));
        self.latencies.push(now_micros().saturating_sub(sent));
        let mut echo = bytes[..16].to_vec();
        echo[0..8].copy_from_slice(&c.to_le_bytes());
        ctx.publish(
            diag(&self.keys, "echo"),
            Msg::Blob(Blob { bytes: echo.into() }),
        );
        Ok(())
    }

    fn on_tick(&mut self, _: &mut Ctx<'_>) -> Result<(), NodeError> {
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lockstep::{Lockstep, StepOutcome};

    #[test]
    fn lockstep_pipeline_is_ordered_and_closes_the_loop() {
        let keys = Keys::new("r").unwrap();
        let nodes: Vec<Box<dyn Node>> = vec![
            Box::new(Pulse::new(keys.clone(), 32, Pace::Lockstep, Some(5), true)),
            Box::new(Relay::new(keys.clone())),
            Box::new(Sink::new(keys.clone())),
        ];
        let mut bus = Lockstep::new(nodes, &keys.sim_all()).unwrap();
        let tap = bus.tap(&keys.diag("relay").unwrap());
        let mut outcome = StepOutcome::Idle;
        for _ in 0..5 {
            outcome = bus.step();
        }
        assert_eq!(outcome, StepOutcome::Stopped(4));
        let relayed: Vec<(u64, u64)> = bus
            .drain_tap(tap)
            .iter()
            .map(|i| match i.msg() {
                Msg::Blob(b) => (i.stamped.tick, read_pulse(&b.bytes).unwrap().0),
                _ => unreachable!(),
            })
            .collect();
        assert_eq!(relayed, vec![(0, 1), (1, 4), (2, 7), (3, 10), (4, 13)]);
    }
}
