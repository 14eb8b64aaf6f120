//! Learner actor: turns a `TeachRequest` into a new (or refined) one-vs-all column of the
//! classification layer, persists it, and publishes a `ModelUpdate`.
