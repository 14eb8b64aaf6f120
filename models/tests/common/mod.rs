//! Shared fixtures: a tiny configuration and synthetic images with coloured squares.
#![allow(dead_code)]

use hri_models::boxes::BBox;
use hri_models::checkpoint::ClassEntry;
use hri_models::config::ModelConfig;
use hri_models::image::RgbImage;
use hri_models::train::PreparedSample;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A compact network small enough to train for a few steps in a test.
pub fn tiny_config() -> ModelConfig {
    ModelConfig::tiny()
}

pub fn two_classes() -> Vec<ClassEntry> {
    vec![ClassEntry { id: 1, name: "red_block".into() }, ClassEntry { id: 2, name: "blue_block".into() }]
}

pub const COLORS: [[u8; 3]; 2] = [[220, 30, 30], [30, 30, 220]];

/// A 64x64 grey image with one or two coloured squares; returns boxes and 0-based classes.
pub fn square_image(rng: &mut ChaCha8Rng) -> (RgbImage, Vec<BBox>, Vec<usize>) {
    let mut img = RgbImage::filled(64, 64, [128, 128, 128]);
    let n = rng.gen_range(1..=2);
    let mut boxes = Vec::new();
    let mut classes = Vec::new();
    for k in 0..n {
        let s = rng.gen_range(14..24u32);
        let x = if k == 0 { rng.gen_range(0..(32 - s / 2)) } else { rng.gen_range(32..(64 - s)) };
        let y = rng.gen_range(0..(64 - s));
        let c = rng.gen_range(0..2usize);
        img.fill_rect(x, y, x + s, y + s, COLORS[c]);
        boxes.push(BBox::new(x as f32, y as f32, (x + s) as f32, (y + s) as f32));
        classes.push(c);
    }
    (img, boxes, classes)
}

pub fn prepared_squares(n: usize, seed: u64) -> Vec<PreparedSample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|i| {
            let (img, boxes, classes) = square_image(&mut rng);
            PreparedSample {
                image_id: i as u64 + 1,
                image: img.to_tensor_u8().expect("fixture image"),
                sx: 1.0,
                sy: 1.0,
                boxes,
                classes,
            }
        })
        .collect()
}
