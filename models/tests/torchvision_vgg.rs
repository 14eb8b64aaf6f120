//! `Vgg16Trunk` equals torchvision's `vgg16().features[:30]` on the same random weights and
//! input: the export script runs here with the project venv's Python (torch + torchvision).
//! Set HRI_SKIP_TORCHVISION=1 to skip where that Python stack is not installed.

use std::path::PathBuf;
use std::process::Command;

use hri_models::checkpoint::load_torchvision_vgg16;
use hri_models::config::ModelConfig;
use hri_models::{DetectorNet, ModelError};
use tch::{Device, Tensor};

fn python() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python")
}

#[test]
fn vgg16_trunk_matches_torchvision_features_30() -> Result<(), ModelError> {
    if std::env::var("HRI_SKIP_TORCHVISION").is_ok_and(|v| v == "1") {
        eprintln!("skipped: HRI_SKIP_TORCHVISION=1");
        return Ok(());
    }
    let dir = tempfile::tempdir().map_err(|e| ModelError::Io { path: "tmp".into(), source: e })?;
    let weights = dir.path().join("vgg16_features.safetensors");
    let reference = dir.path().join("reference.safetensors");
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scripts/export_torchvision.py");
    let out = Command::new(python())
        .arg(&script)
        .args(["--random-seed", "0", "--features-only", "--size", "64", "--out"])
        .arg(&weights)
        .arg("--reference")
        .arg(&reference)
        .output()
        .map_err(|e| ModelError::Io { path: python(), source: e })?;
    assert!(
        out.status.success(),
        "export script failed (is torch + torchvision installed in .venv? see models/scripts/export_torchvision.py):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );

    // Through the detector's loader (torchvision names -> trunk.features.*), small fc layers.
    let cfg = ModelConfig { fc_dims: [8, 8], ..ModelConfig::vgg16() };
    let mut net = DetectorNet::new(&cfg, 1, Device::Cpu)?;
    assert_eq!(load_torchvision_vgg16(&mut net, &weights, false)?, 26);
    let r: std::collections::HashMap<String, Tensor> = Tensor::read_safetensors(&reference)?.into_iter().collect();
    let (x, want) = (&r["input"], &r["output"]);
    assert_eq!(want.size(), vec![1, 512, 4, 4]);

    let got = tch::no_grad(|| net.trunk_features(x))?;
    let diff = f64::try_from((&got - want).abs().max())?;
    assert!(diff < 1e-4, "max abs difference {diff}");
    // A changed weight must break the match (the comparison can fail).
    tch::no_grad(|| {
        let mut w = net.vs.variables()["trunk.features.28.bias"].shallow_clone();
        let _ = w.fill_(1.0);
    });
    let off = tch::no_grad(|| net.trunk_features(x))?;
    assert!(f64::try_from((&off - want).abs().max())? > 1e-2);
    Ok(())
}
