//! Integration tests of the speech actor: one binary, each file a module (one link, and the bus's
//! generics instantiated once instead of once per file).

#[allow(dead_code)]
#[path = "../common/mod.rs"]
mod common;

mod actor;
mod adapt;
mod recognition;
