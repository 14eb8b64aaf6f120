//! Integration tests of the gesture tracker: one binary, each file a module (one link, and the bus's
//! generics instantiated once instead of once per file).

mod actor;
mod pointing_sim;
