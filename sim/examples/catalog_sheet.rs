//! Tiles close-up renders of every class (rows: classes, columns: instances) into one PNG
//! for reviewing appearance: `cargo run -p hri-sim --example catalog_sheet -- OUT.png [N]`.
use hri_sim::{Camera, Intrinsics, Renderer, World, CLASSES};
use nalgebra::Point3;

fn main() {
    let mut args = std::env::args().skip(1);
    let out = args.next().unwrap_or_else(|| "catalog.png".into());
    let per: usize = args.next().and_then(|s| s.parse().ok()).unwrap_or(4);
    let s = 128usize;
    let cols = per * 2;
    let rows = CLASSES.len().div_ceil(2);
    let (w, h) = (cols * s, rows * s);
    let mut img = vec![0u8; w * h * 3];
    let r = Renderer::default();
    for (ci, c) in CLASSES.iter().enumerate() {
        for k in 0..per {
            let world = match World::single(1000 * c.id as u64 + k as u64, c.id, 0.6, 0.0, k as f64 * 1.3) {
                Ok(w) => w,
                Err(e) => {
                    eprintln!("{e}");
                    return;
                }
            };
            let target = world.objects[0].center();
            let eye = Point3::new(0.6 + 0.28, 0.1, 0.22);
            let f = r.render(&world, &Camera::look_at(Intrinsics::square(s as u32), &eye, &target));
            let (row, col) = (ci / 2, (ci % 2) * per + k);
            for y in 0..s {
                let o = ((row * s + y) * w + col * s) * 3;
                img[o..o + s * 3].copy_from_slice(&f.image.rgb[y * s * 3..(y + 1) * s * 3]);
            }
        }
    }
    if let Err(e) = hri_sim::image_io::write_rgb_png(out.as_ref(), w as u32, h as u32, &img) {
        eprintln!("{e}");
    }
}
