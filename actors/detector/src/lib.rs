//! Detector actor: runs the detection model on camera frames, publishes `Detections` with
//! 3D centroids, swaps the classification head on `ModelUpdate`, and tracks the object during a
//! helix collection to crop the views sent to the learner.
