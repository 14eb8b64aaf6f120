//! Libtorch-free vision for the detector: robust 3D centroids of image boxes from depth,
//! intrinsics and camera pose ([`centroid`]), and the collection tracker that keeps the taught
//! object cropped in the eye-in-hand stream during a helix ([`track`]), and the depth blobs
//! standing out of the table that the detector proposes and reports when it has no box for
//! them ([`blobs`]), and the crops every teaching path cuts ([`crop`]).
//!
//! Conventions (those of `hri-protocol`): world z up with the table top at z = 0; camera frame
//! +z along the optical axis, +x right, +y down; a camera pose maps camera to world. Pixel
//! `(u, v)` covers `[u, u + 1) x [v, v + 1)` and has its centre at `(u + 0.5, v + 0.5)`, as the
//! simulator renders and as COCO boxes count.

pub mod blobs;
pub mod centroid;
pub mod crop;
pub mod fft;
pub mod image;
pub mod mosse;
pub mod segment;
pub mod track;

pub use blobs::{table_blobs, Blob, BlobConfig, Disc};
pub use centroid::{centroid, centroid_raw, Centroid, CentroidConfig, CentroidError};
pub use crop::{context_crop, crop, ContextCrop, CONTEXT_CROP_VERSION};
pub use image::GreyImage;
pub use track::{CollectionTracker, LostReason, Target3, TrackError, TrackState, TrackStep, TrackerConfig};
