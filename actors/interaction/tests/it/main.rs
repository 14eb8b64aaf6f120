//! Integration tests of the interaction actor: one binary, each file a module (one link, and the bus's
//! generics instantiated once instead of once per file).

mod actor;
mod fsm;
