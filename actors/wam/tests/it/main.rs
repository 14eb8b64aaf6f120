//! Integration tests of the WAM actor: one binary, each file a module (one link, and the bus's
//! generics instantiated once instead of once per file).

mod actor;
mod cli;
mod control;
