//! Integration tests of the hri binary (the scenarios and viz tests are binaries of their own): one binary, each file a module (one link, and the bus's
//! generics instantiated once instead of once per file).

#[allow(dead_code)]
#[path = "../common/mod.rs"]
mod common;

mod classes_cli;
mod distributed;
mod fleet;
mod record_cli;
mod setup;
