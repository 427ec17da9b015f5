//! The OpenAI-compatible backend: prompts (a)–(f) as chat completions, answers parsed and
//! checked against the task's schema and action space, an invalid answer re-asked with
//! the error as feedback (at most `llm_reask` times), then the embedded backend answers
//! and the fallback is recorded. Every call goes through the record/replay cache.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use cmar_node::params::CommonsenseParams;

use crate::embedded::{lock, EmbeddedReasoner};
use crate::error::{CommonsenseError, Result};
use crate::http::{ChatClient, ChatMessage, ChatRequest};
use crate::prompts::{parse_reply, user_prompt, SYSTEM};
use crate::reasoner::Reasoner;
use crate::replay::{ReplayCache, ReplayMode};
use crate::types::{Accounting, Answer, Decision, Source, Task};
use crate::validate;

pub struct OpenAiReasoner {
    client: ChatClient,
    cache: ReplayCache,
    model: String,
    temperature: f64,
    max_tokens: u32,
    reask: u32,
    fallback: Option<Arc<EmbeddedReasoner>>,
    accounting: Mutex<Accounting>,
}

impl OpenAiReasoner {
    /// From `[commonsense]`; the API key is read from the variable `llm_api_key_env`
    /// names (absent: no key, as for a local server). `fallback` answers when the LLM
    /// path fails; without one such a decision is an error.
    pub fn new(cfg: &CommonsenseParams, fallback: Option<Arc<EmbeddedReasoner>>) -> Result<Self> {
        if cfg.llm_base_url.starts_with("https://") && !cfg!(feature = "tls") {
            return Err(CommonsenseError::Config(format!(
                "commonsense.llm_base_url: {} is https, but cmar-commonsense was built without \
                 its `tls` feature (plain http only)",
                cfg.llm_base_url
            )));
        }
        let api_key = std::env::var(&cfg.llm_api_key_env)
            .ok()
            .filter(|k| !k.is_empty());
        let client = ChatClient::new(
            &cfg.llm_base_url,
            api_key,
            Duration::from_secs_f64(cfg.llm_timeout_s),
            cfg.llm_retries,
            Duration::from_millis(cfg.llm_backoff_ms),
        )
        .map_err(|e| CommonsenseError::Config(e.to_string()))?;
        Ok(Self {
            client,
            cache: ReplayCache::new(&cfg.replay_dir, ReplayMode::parse(&cfg.replay)?),
            model: cfg.llm_model.clone(),
            temperature: cfg.llm_temperature,
            max_tokens: cfg.llm_max_tokens,
            reask: cfg.llm_reask,
            fallback,
            accounting: Mutex::new(Accounting::default()),
        })
    }

    pub fn model(&self) -> &str {
        &self.model
    }

    /// The LLM path only: a checked answer, or why there is none.
    pub fn ask(&self, task: &Task) -> std::result::Result<Answer, String> {
        let mut messages = vec![
            ChatMessage::new("system", SYSTEM),
            ChatMessage::new("user", user_prompt(task)),
        ];
        for round in 0..=self.reask {
            let req = ChatRequest {
                model: self.model.clone(),
                messages: messages.clone(),
                temperature: self.temperature,
                max_tokens: self.max_tokens,
            };
            let reply = match self.cache.lookup(&req).map_err(|e| e.to_string())? {
                Some(r) => {
                    lock(&self.accounting).replay_hits += 1;
                    r
                }
                None if !self.cache.mode().calls() => {
                    return Err(format!(
                        "replay: no recording for this request in {}",
                        self.cache.dir().display()
                    ))
                }
                None => {
                    let result = self.client.chat(&req);
                    let attempts = match &result {
                        Ok((_, n)) => *n,
                        Err(e) => e.attempts(),
                    };
                    {
                        let mut a = lock(&self.accounting);
                        a.calls += u64::from(attempts);
                        a.retries += u64::from(attempts.saturating_sub(1));
                    }
                    let (reply, _) = result.map_err(|e| format!("{}: {e}", self.client.url()))?;
                    self.cache.store(&req, &reply).map_err(|e| e.to_string())?;
                    reply
                }
            };
            {
                let mut a = lock(&self.accounting);
                a.prompt_tokens += reply.prompt_tokens;
                a.completion_tokens += reply.completion_tokens;
            }
            let checked = parse_reply(task, &reply.content)
                .and_then(|a| validate::check(task, &a).map(|()| a));
            match checked {
                Ok(answer) => return Ok(answer),
                Err(e) if round < self.reask => {
                    lock(&self.accounting).reasks += 1;
                    tracing::debug!(task = task.kind(), "re-asking: {e}");
                    messages.push(ChatMessage::new("assistant", reply.content));
                    messages.push(ChatMessage::new(
                        "user",
                        format!(
                            "Your answer is invalid: {e}. Answer again with the JSON object only."
                        ),
                    ));
                }
                Err(e) => {
                    return Err(format!(
                        "invalid answer after {} re-ask(s): {e}",
                        self.reask
                    ))
                }
            }
        }
        Err("no answer".into())
    }
}

/// Answers `task` with `fallback`, recording why in `accounting`.
pub(crate) fn fall_back(
    fallback: Option<&EmbeddedReasoner>,
    accounting: &Mutex<Accounting>,
    task: &Task,
    reason: String,
) -> Result<Decision> {
    tracing::warn!(
        task = task.kind(),
        "commonsense falls back to embedded: {reason}"
    );
    let Some(fb) = fallback else {
        return Err(CommonsenseError::Config(format!(
            "{} failed and no fallback is configured: {reason}",
            task.kind()
        )));
    };
    let answer = fb.answer(task)?;
    lock(accounting)
        .fallbacks
        .push(format!("{}: {reason}", task.kind()));
    Ok(Decision {
        answer,
        source: Source::Fallback { reason },
    })
}

impl Reasoner for OpenAiReasoner {
    fn name(&self) -> String {
        format!("openai:{}", self.model)
    }

    fn decide(&self, task: &Task) -> Result<Decision> {
        lock(&self.accounting).decisions += 1;
        match self.ask(task) {
            Ok(answer) => Ok(Decision {
                answer,
                source: Source::Llm {
                    model: self.model.clone(),
                },
            }),
            Err(reason) => fall_back(self.fallback.as_deref(), &self.accounting, task, reason),
        }
    }

    fn accounting(&self) -> Accounting {
        lock(&self.accounting).clone()
    }

    fn reset_accounting(&self) {
        *lock(&self.accounting) = Accounting::default();
    }
}
