//! GestureTracker actor: builds the pointing ray from the head through the hand and picks
//! the detection whose 3D centroid lies closest to it.
