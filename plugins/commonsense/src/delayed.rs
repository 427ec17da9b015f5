//! A Reasoner that answers as another does, a fixed time later: what an LLM's round trip
//! costs a search, measured without an LLM (`commonsense.round_trip_s`). Every question is
//! one round trip, as for the HTTP and gateway backends.

use std::sync::Arc;
use std::time::Duration;

use crate::error::Result;
use crate::reasoner::Reasoner;
use crate::types::{Accounting, Decision, Task};

pub struct DelayedReasoner {
    inner: Arc<dyn Reasoner>,
    delay: Duration,
}

impl DelayedReasoner {
    pub fn new(inner: Arc<dyn Reasoner>, delay: Duration) -> Self {
        Self { inner, delay }
    }
}

impl Reasoner for DelayedReasoner {
    fn name(&self) -> String {
        format!(
            "{} + {:.1} s round trip",
            self.inner.name(),
            self.delay.as_secs_f64()
        )
    }

    fn decide(&self, task: &Task) -> Result<Decision> {
        std::thread::sleep(self.delay);
        self.inner.decide(task)
    }

    fn accounting(&self) -> Accounting {
        self.inner.accounting()
    }

    fn reset_accounting(&self) {
        self.inner.reset_accounting()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    struct Fixed;

    impl Reasoner for Fixed {
        fn name(&self) -> String {
            "fixed".into()
        }
        fn decide(&self, _: &Task) -> Result<Decision> {
            Ok(Decision {
                answer: crate::types::Answer::Classes(vec![crate::types::Classified {
                    name: "sofa".into(),
                    role: crate::types::ObjectRole::Container,
                }]),
                source: crate::types::Source::Embedded,
            })
        }
        fn accounting(&self) -> Accounting {
            Accounting::default()
        }
        fn reset_accounting(&self) {}
    }

    #[test]
    fn the_answer_is_the_inner_one_and_comes_after_the_delay() {
        let d = DelayedReasoner::new(Arc::new(Fixed), Duration::from_millis(30));
        let task = Task::Classify {
            names: vec!["sofa".into()],
        };
        let started = Instant::now();
        let got = d.decide(&task).unwrap();
        assert!(started.elapsed() >= Duration::from_millis(30));
        assert_eq!(got, Fixed.decide(&task).unwrap());
        assert_eq!(d.name(), "fixed + 0.0 s round trip");
    }
}
