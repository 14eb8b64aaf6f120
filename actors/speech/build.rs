//! Links the system PocketSphinx 5prealpha and SphinxBase (Debian `libpocketsphinx-dev`,
//! `libsphinxbase-dev`); pkg-config names the library directories when it is present.

use std::process::Command;

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    let from_pkg_config = Command::new("pkg-config").args(["--libs-only-L", "pocketsphinx"]).output();
    if let Ok(out) = from_pkg_config {
        if out.status.success() {
            for dir in String::from_utf8_lossy(&out.stdout).split_whitespace() {
                if let Some(d) = dir.strip_prefix("-L") {
                    println!("cargo:rustc-link-search=native={d}");
                }
            }
        }
    }
    println!("cargo:rustc-link-lib=dylib=pocketsphinx");
    println!("cargo:rustc-link-lib=dylib=sphinxbase");
}
