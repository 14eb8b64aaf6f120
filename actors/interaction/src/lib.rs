//! Interaction actor: the finite-state machine that runs the dialogue of Fig. 1 of the paper
//! (verbal, ground-truth world representation, correct, collection, learning, fetch).
//!
//! [`fsm`] is the machine without the bus; [`actor`] turns bus messages into its events and
//! its actions into bus messages; [`transcript`] formats the dialogue from published messages.

pub mod actor;
pub mod cli;
pub mod config;
mod error;
pub mod fsm;
pub mod transcript;
pub mod words;

pub use actor::{child_spec, InteractionActor, InteractionArgs, InteractionMsg, ACTOR_NAME};
pub use config::{HelixParams, InteractionConfig, Sentences, TableArea, Timeouts};
pub use error::InteractionError;
pub use fsm::{Action, Dialogue, Event, State};
