//! Building the configured backend from `[commonsense]`.

use std::sync::Arc;
use std::time::Duration;

use cmar_node::params::CommonsenseParams;
use cmar_runtime::service::ServiceClient;

use crate::embed::{model_dir, Embeddings};
use crate::embedded::EmbeddedReasoner;
use crate::error::{CommonsenseError, Result};
use crate::gateway::GatewayReasoner;
use crate::openai::OpenAiReasoner;
use crate::reasoner::Reasoner;

/// The embedded backend with MiniLM from `commonsense.model_dir` (or the default cache).
pub fn load_embedded(cfg: &CommonsenseParams) -> Result<Arc<EmbeddedReasoner>> {
    let emb = Arc::new(Embeddings::load(&model_dir(&cfg.model_dir))?);
    Ok(Arc::new(EmbeddedReasoner::new(emb, cfg.clone())?))
}

/// The backend `commonsense.backend` names, each with the embedded fallback.
/// `gateway` needs the client of `cmar/llm/<gateway_name>/chat`.
pub fn from_params(
    cfg: &CommonsenseParams,
    gateway: Option<ServiceClient>,
) -> Result<Arc<dyn Reasoner>> {
    let embedded = load_embedded(cfg)?;
    Ok(match cfg.backend.as_str() {
        "embedded" => embedded,
        "openai" => Arc::new(OpenAiReasoner::new(cfg, Some(embedded))?),
        "gateway" => {
            let client = gateway.ok_or_else(|| {
                CommonsenseError::Config(
                    "commonsense.backend = gateway needs a gateway client".into(),
                )
            })?;
            Arc::new(GatewayReasoner::new(
                client,
                Duration::from_millis(cfg.gateway_deadline_ms),
                embedded,
            ))
        }
        other => {
            return Err(CommonsenseError::Config(format!(
                "commonsense.backend: unknown backend `{other}`"
            )))
        }
    })
}
