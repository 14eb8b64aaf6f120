//! Interaction actor: the finite-state machine that runs the dialogue of Fig. 1 of the paper
//! (verbal, ground-truth world representation, correct, collection, learning, fetch).
