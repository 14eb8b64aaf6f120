//! Integration tests of hri-bus: one binary, each file a module (one link, and the bus's
//! generics instantiated once instead of once per file).

#[allow(dead_code)]
#[path = "../common/mod.rs"]
mod common;

mod bad_input;
mod every_message;
mod liveliness;
mod supervision;
