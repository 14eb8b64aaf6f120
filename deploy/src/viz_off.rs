//! `hri` built without the `viz` feature: `--rrd` and `--spawn` say how to get it. `Viz` has
//! no values, so the demo's logging calls compile away.

use std::path::Path;

use hri_protocol::{ArmState, CameraFrame, Detections, LearnerStatus, Skeleton};

const WITHOUT: &str = "this hri was built without Rerun: cargo build -p hri --features viz (see README: Rerun viewer)";

/// No recording can exist in this build.
pub enum Viz {}

impl Viz {
    pub fn save(_: &Path) -> anyhow::Result<Self> {
        anyhow::bail!("--rrd: {WITHOUT}")
    }
    pub fn spawn() -> anyhow::Result<Self> {
        anyhow::bail!("--spawn: {WITHOUT}")
    }
    pub fn frame(&self, _: f64, _: &CameraFrame) {
        match *self {}
    }
    pub fn detections(&self, _: f64, _: &Detections) {
        match *self {}
    }
    pub fn arm(&self, _: f64, _: &ArmState) {
        match *self {}
    }
    pub fn skeleton(&self, _: f64, _: &Skeleton) {
        match *self {}
    }
    pub fn line(&self, _: f64, _: &str, _: &str) {
        match *self {}
    }
    pub fn learner(&self, _: f64, _: &LearnerStatus) {
        match *self {}
    }
    pub fn errors(&self) -> u64 {
        match *self {}
    }
    pub fn finish(&self) {
        match *self {}
    }
}
