//! The learner's evaluation in the simulator, apart from the learner so that the GPU host's
//! learner does not link the simulator: the paper's incremental experiment ([`experiment`],
//! `hri eval incremental`), its box plots ([`plot`]) and the command's options ([`cli`]).

pub mod cli;
pub mod error;
pub mod experiment;
pub mod plot;

pub use error::EvalError;
