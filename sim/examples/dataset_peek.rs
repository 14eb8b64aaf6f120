//! Writes previews of a few dataset views (scene or helix) for review:
//! `cargo run -p hri-sim --example dataset_peek -- OUT_PREFIX scene|helix SEED`.
use hri_sim::dataset::{self, DatasetConfig, Views};
use hri_sim::{ClassSet, Renderer};

fn main() {
    let mut args = std::env::args().skip(1);
    let prefix = args.next().unwrap_or_else(|| "peek".into());
    let views = if args.next().as_deref() == Some("helix") { Views::Helix } else { Views::Scene };
    let seed = args.next().and_then(|s| s.parse().ok()).unwrap_or(0);
    let cfg = DatasetConfig { out: ".".into(), images: 8, seed, classes: ClassSet::All, size: 400, views };
    for i in [0usize, 3, 6] {
        match dataset::view(&cfg, i) {
            Ok((w, c)) => {
                let f = Renderer::default().render(&w, &c);
                if let Err(e) = hri_sim::image_io::write_preview(format!("{prefix}{i}.png").as_ref(), &f) {
                    eprintln!("{e}");
                }
            }
            Err(e) => eprintln!("{e}"),
        }
    }
}
