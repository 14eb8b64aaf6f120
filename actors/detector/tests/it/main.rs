//! Integration tests of the detector actor: one binary, each file a module (one link, and the bus's
//! generics instantiated once instead of once per file).

#[allow(dead_code)]
#[path = "../common/mod.rs"]
mod common;

mod collect;
mod detect;
mod swap;
mod unknown;
