//! Approximate-time pairing of the RGB and depth streams: an image is paired with the
//! other stream's image closest in stamp within the slop; older unpaired images are
//! dropped and counted. Queues are short, so a stalled stream never grows memory.

use std::collections::VecDeque;

/// Images kept per stream while waiting for a partner (a third of a second at 15 Hz).
const QUEUE: usize = 5;

#[derive(Debug)]
pub struct Pairer<A, B> {
    slop: f64,
    left: VecDeque<(f64, A)>,
    right: VecDeque<(f64, B)>,
    dropped: u64,
}

impl<A, B> Pairer<A, B> {
    pub fn new(slop: f64) -> Self {
        Self {
            slop,
            left: VecDeque::new(),
            right: VecDeque::new(),
            dropped: 0,
        }
    }

    /// Images dropped without a partner so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Takes a left-stream (RGB) image; returns a pair when one is complete.
    pub fn push_left(&mut self, stamp: f64, a: A) -> Option<(f64, A, B)> {
        match take_match(&mut self.right, stamp, self.slop, &mut self.dropped) {
            Some(b) => {
                self.dropped += drop_older(&mut self.left, stamp);
                Some((stamp, a, b))
            }
            None => {
                enqueue(&mut self.left, stamp, a, &mut self.dropped);
                None
            }
        }
    }

    /// Takes a right-stream (depth) image; returns a pair when one is complete.
    pub fn push_right(&mut self, stamp: f64, b: B) -> Option<(f64, A, B)> {
        match take_match(&mut self.left, stamp, self.slop, &mut self.dropped) {
            Some(a) => {
                self.dropped += drop_older(&mut self.right, stamp);
                Some((stamp, a, b))
            }
            None => {
                enqueue(&mut self.right, stamp, b, &mut self.dropped);
                None
            }
        }
    }
}

/// Removes the queued image closest to `stamp` within `slop` and every older one.
fn take_match<T>(
    q: &mut VecDeque<(f64, T)>,
    stamp: f64,
    slop: f64,
    dropped: &mut u64,
) -> Option<T> {
    let best = q
        .iter()
        .enumerate()
        .filter(|(_, (s, _))| (s - stamp).abs() <= slop)
        .min_by(|(_, (a, _)), (_, (b, _))| (a - stamp).abs().total_cmp(&(b - stamp).abs()))
        .map(|(i, _)| i)?;
    *dropped += best as u64;
    q.drain(..best);
    q.pop_front().map(|(_, t)| t)
}

/// Drops the queued images stamped before `stamp`: they can no longer be paired.
fn drop_older<T>(q: &mut VecDeque<(f64, T)>, stamp: f64) -> u64 {
    let before = q.len();
    q.retain(|(s, _)| *s >= stamp);
    (before - q.len()) as u64
}

fn enqueue<T>(q: &mut VecDeque<(f64, T)>, stamp: f64, t: T, dropped: &mut u64) {
    q.push_back((stamp, t));
    while q.len() > QUEUE {
        q.pop_front();
        *dropped += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pairs_within_the_slop_in_either_order() {
        let mut p = Pairer::new(0.01);
        assert!(p.push_left(1.000, "rgb1").is_none());
        assert_eq!(p.push_right(1.004, "d1"), Some((1.004, "rgb1", "d1")));
        assert!(p.push_right(2.000, "d2").is_none());
        assert_eq!(p.push_left(1.995, "rgb2"), Some((1.995, "rgb2", "d2")));
        assert_eq!(p.dropped(), 0);
    }

    #[test]
    fn takes_the_closest_and_drops_the_older() {
        let mut p = Pairer::new(0.05);
        p.push_left(0.90, "old");
        p.push_left(0.98, "a");
        p.push_left(1.01, "b");
        assert_eq!(p.push_right(1.00, "d"), Some((1.00, "b", "d")));
        assert_eq!(p.dropped(), 2);
    }

    #[test]
    fn outside_the_slop_nothing_pairs_and_queues_stay_short() {
        let mut p = Pairer::new(0.01);
        for i in 0..20 {
            assert!(p.push_left(i as f64, i).is_none());
        }
        assert!(p.push_right(100.0, ()).is_none());
        assert_eq!(p.dropped(), 15);
    }
}
