//! Commonsense for CMAR-search: every place where the paper calls an LLM goes through the
//! [`Reasoner`] trait, with structured questions (a)–(f) and answers ([`types`]):
//! (a) containers vs movables, (b) functional areas (Fig. 3), (c) ranking the candidates of
//! a decision by P(target | candidate) (Fig. 4), (d) relocation, (e) room labels,
//! (f) open-vocabulary instructions.
//!
//! Backends: [`EmbeddedReasoner`] (default, offline, deterministic: Housekeep placements +
//! MiniLM in pure Rust), [`OpenAiReasoner`] (chat completions over HTTP with validation,
//! re-asks, retries, record/replay and the embedded fallback) and [`GatewayReasoner`]
//! (the same through an edge peer over zenoh, with a deadline).

pub mod areas;
pub mod backend;
pub mod bench;
pub mod delayed;
pub mod embed;
pub mod embedded;
pub mod error;
pub mod eval;
pub mod gateway;
pub mod http;
pub mod needs;
pub mod normalize;
pub mod openai;
pub mod placement;
pub mod prior;
pub mod prompts;
pub mod reasoner;
pub mod replay;
pub mod types;
pub mod validate;

pub use backend::{from_params, load_embedded};
pub use delayed::DelayedReasoner;
pub use embed::{model_dir, Embeddings, MiniLm};
pub use embedded::EmbeddedReasoner;
pub use error::{CommonsenseError, Result};
pub use gateway::{gateway_handler, GatewayReasoner, GatewayReply, GatewayRequest};
pub use openai::OpenAiReasoner;
pub use placement::PlacementTable;
pub use prior::{PlaceKnowledge, Prior, PriorReasoner};
pub use reasoner::Reasoner;
pub use replay::{ReplayCache, ReplayMode};
pub use types::*;
