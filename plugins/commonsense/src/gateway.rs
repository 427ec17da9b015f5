//! The edge gateway: a service on `cmar/llm/<name>/chat` answering tasks with the OpenAI
//! backend behind it, and the robot-side `GatewayReasoner` that uses it while its
//! liveliness token `cmar/llm/<name>/alive` is present and answers from the embedded
//! backend when the gateway is absent, late (past `gateway_deadline_ms`) or wrong.

use std::sync::{Arc, Mutex};
use std::time::Duration;

use cmar_runtime::service::{ServiceClient, ServiceHandler};
use serde::{Deserialize, Serialize};

use crate::embedded::{lock, EmbeddedReasoner};
use crate::error::Result;
use crate::openai::{fall_back, OpenAiReasoner};
use crate::reasoner::Reasoner;
use crate::types::{Accounting, Answer, Decision, Source, Task};
use crate::validate;

/// Wire form of a gateway request (JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GatewayRequest {
    pub task: Task,
}

/// Wire form of a gateway reply (JSON): an answer or why there is none, and what it cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GatewayReply {
    pub model: String,
    pub answer: Option<Answer>,
    pub error: Option<String>,
    pub prompt_tokens: u64,
    pub completion_tokens: u64,
    pub calls: u64,
}

/// The gateway's request handler: each request is answered by `llm` (no embedded
/// fallback on the gateway: the robot falls back itself and records it).
pub fn gateway_handler(llm: Arc<OpenAiReasoner>) -> ServiceHandler {
    Box::new(move |bytes: &[u8]| {
        let req: GatewayRequest =
            serde_json::from_slice(bytes).map_err(|e| format!("not a gateway request: {e}"))?;
        let before = llm.accounting();
        let result = llm.ask(&req.task);
        let after = llm.accounting();
        let (answer, error) = match result {
            Ok(a) => (Some(a), None),
            Err(e) => (None, Some(e)),
        };
        let reply = GatewayReply {
            model: llm.model().to_string(),
            answer,
            error,
            prompt_tokens: after.prompt_tokens.saturating_sub(before.prompt_tokens),
            completion_tokens: after
                .completion_tokens
                .saturating_sub(before.completion_tokens),
            calls: after.calls.saturating_sub(before.calls),
        };
        serde_json::to_vec(&reply).map_err(|e| e.to_string())
    })
}

pub struct GatewayReasoner {
    client: ServiceClient,
    deadline: Duration,
    fallback: Arc<EmbeddedReasoner>,
    accounting: Mutex<Accounting>,
}

impl GatewayReasoner {
    pub fn new(client: ServiceClient, deadline: Duration, fallback: Arc<EmbeddedReasoner>) -> Self {
        Self {
            client,
            deadline,
            fallback,
            accounting: Mutex::new(Accounting::default()),
        }
    }

    /// Whether the gateway's token is present now.
    pub fn gateway_alive(&self) -> bool {
        self.client.alive()
    }

    pub fn client(&self) -> &ServiceClient {
        &self.client
    }

    fn via_gateway(&self, task: &Task) -> std::result::Result<(Answer, String), String> {
        let request = serde_json::to_vec(&GatewayRequest { task: task.clone() })
            .map_err(|e| e.to_string())?;
        lock(&self.accounting).calls += 1;
        let bytes = self
            .client
            .call(&request, self.deadline)
            .map_err(|e| e.to_string())?;
        let reply: GatewayReply =
            serde_json::from_slice(&bytes).map_err(|e| format!("not a gateway reply: {e}"))?;
        {
            let mut a = lock(&self.accounting);
            a.prompt_tokens += reply.prompt_tokens;
            a.completion_tokens += reply.completion_tokens;
        }
        let answer = match (reply.answer, reply.error) {
            (Some(a), _) => a,
            (None, Some(e)) => return Err(format!("gateway: {e}")),
            (None, None) => return Err("gateway: empty reply".into()),
        };
        // The robot trusts no answer outside its own action space.
        validate::check(task, &answer).map_err(|e| format!("gateway answer invalid: {e}"))?;
        Ok((answer, reply.model))
    }
}

impl Reasoner for GatewayReasoner {
    fn name(&self) -> String {
        format!("gateway:{}", self.client.key())
    }

    fn decide(&self, task: &Task) -> Result<Decision> {
        lock(&self.accounting).decisions += 1;
        if !self.client.alive() {
            let reason = format!("gateway {} absent (no liveliness token)", self.client.key());
            return fall_back(Some(&self.fallback), &self.accounting, task, reason);
        }
        match self.via_gateway(task) {
            Ok((answer, model)) => Ok(Decision {
                answer,
                source: Source::Llm { model },
            }),
            Err(reason) => fall_back(Some(&self.fallback), &self.accounting, task, reason),
        }
    }

    fn accounting(&self) -> Accounting {
        lock(&self.accounting).clone()
    }

    fn reset_accounting(&self) {
        *lock(&self.accounting) = Accounting::default();
    }
}
