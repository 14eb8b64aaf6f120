//! Renders one preview frame: `cargo run -p hri-sim --example render_frame -- SEED OUT.png`.
fn main() {
    let mut args = std::env::args().skip(1);
    let seed = args.next().and_then(|s| s.parse().ok()).unwrap_or(0);
    let out = args.next().unwrap_or_else(|| "frame.png".into());
    let cmd = hri_sim::cli::SimCommand::Render { seed, out: out.into(), classes: hri_sim::ClassSet::All, size: 0 };
    if let Err(e) = hri_sim::cli::run(cmd) {
        eprintln!("{e}");
        std::process::exit(1);
    }
}
