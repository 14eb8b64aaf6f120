//! Checkpoints: weights as `.safetensors` plus a JSON sidecar (same stem, `.json`) with the
//! config, class list, dataset hash, metrics and a fingerprint of the weights file.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tch::{Device, Tensor};

use crate::config::ModelConfig;
use crate::error::ModelError;
use crate::model::DetectorNet;

/// Format tag written into every sidecar.
pub const FORMAT: &str = "hri-models/detector/1";

/// One object class: its COCO category id and name.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ClassEntry {
    pub id: u32,
    pub name: String,
}

/// The JSON sidecar of a checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sidecar {
    pub format: String,
    pub config: ModelConfig,
    /// Classes in head-row order (row i + 1 is `classes[i]`).
    pub classes: Vec<ClassEntry>,
    /// Fingerprint of the training data (empty when not trained on a dataset).
    pub dataset_hash: String,
    /// Training steps run.
    pub steps: usize,
    /// Validation metrics (free-form, written by training and evaluation).
    pub metrics: serde_json::Value,
    /// FNV-1a 64 of the weights file, hex.
    pub weights_fnv1a64: String,
}

/// 64-bit FNV-1a: a cheap fingerprint of files and datasets (not a cryptographic hash).
#[derive(Debug, Clone, Copy)]
pub struct Fnv64(u64);

impl Default for Fnv64 {
    fn default() -> Self {
        Fnv64(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv64 {
    pub fn update(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    pub fn hex(&self) -> String {
        format!("{:016x}", self.0)
    }
}

/// The sidecar path of a weights file: same stem, `.json`.
pub fn sidecar_path(weights: &Path) -> PathBuf {
    weights.with_extension("json")
}

/// Writes `net`'s weights to `path` (must end in `.safetensors`) and the sidecar beside it.
pub fn save(net: &DetectorNet, classes: &[ClassEntry], dataset_hash: &str, steps: usize, metrics: serde_json::Value, path: &Path) -> Result<Sidecar, ModelError> {
    if path.extension().and_then(|e| e.to_str()) != Some("safetensors") {
        return Err(ModelError::checkpoint(path, "weights file must end in .safetensors"));
    }
    if classes.len() != net.recognition().num_classes() {
        return Err(ModelError::checkpoint(path, format!("{} class names for {} head rows", classes.len(), net.recognition().num_classes())));
    }
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| ModelError::io(dir, e))?;
    }
    let named: Vec<(String, Tensor)> = net
        .named_tensors()
        .into_iter()
        .map(|(n, t)| Ok((n, t.f_detach()?.f_to_device(Device::Cpu)?.f_contiguous()?)))
        .collect::<Result<_, ModelError>>()?;
    Tensor::write_safetensors(&named, path).map_err(|e| ModelError::checkpoint(path, e.to_string()))?;
    let bytes = std::fs::read(path).map_err(|e| ModelError::io(path, e))?;
    let mut h = Fnv64::default();
    h.update(&bytes);
    let sidecar = Sidecar {
        format: FORMAT.into(),
        config: net.cfg.clone(),
        classes: classes.to_vec(),
        dataset_hash: dataset_hash.into(),
        steps,
        metrics,
        weights_fnv1a64: h.hex(),
    };
    let sp = sidecar_path(path);
    let text = serde_json::to_string_pretty(&sidecar).map_err(|e| ModelError::json(&sp, e))?;
    std::fs::write(&sp, text).map_err(|e| ModelError::io(&sp, e))?;
    Ok(sidecar)
}

/// Reads and checks a sidecar.
pub fn read_sidecar(weights: &Path) -> Result<Sidecar, ModelError> {
    let sp = sidecar_path(weights);
    let text = std::fs::read_to_string(&sp).map_err(|e| ModelError::io(&sp, e))?;
    let s: Sidecar = serde_json::from_str(&text).map_err(|e| ModelError::json(&sp, e))?;
    if s.format != FORMAT {
        return Err(ModelError::checkpoint(&sp, format!("format {:?}, expected {FORMAT:?}", s.format)));
    }
    s.config.validate().map_err(|e| ModelError::checkpoint(&sp, e.to_string()))?;
    if s.classes.is_empty() {
        return Err(ModelError::checkpoint(&sp, "no classes"));
    }
    Ok(s)
}

/// Loads a checkpoint: checks the fingerprint, every tensor's presence and shape.
pub fn load(path: &Path, device: Device) -> Result<(DetectorNet, Sidecar), ModelError> {
    load_with_descriptor(path, device, None)
}

/// [`load`] with the sidecar's descriptor replaced (a head trained without one gets zero
/// weights on it; one trained with a different descriptor is refused by the shape check).
pub fn load_with_descriptor(path: &Path, device: Device, descriptor: Option<crate::config::DescriptorConfig>) -> Result<(DetectorNet, Sidecar), ModelError> {
    let (mut sidecar, tensors) = read_checked(path)?;
    if let Some(d) = descriptor {
        sidecar.config.descriptor = d;
        sidecar.config.validate().map_err(|e| ModelError::checkpoint(path, e.to_string()))?;
    }
    let mut net = DetectorNet::new(&sidecar.config, sidecar.classes.len(), device)?;
    copy_into(&mut net, tensors.into_iter().collect(), path, &HashMap::new())?;
    Ok((net, sidecar))
}

/// Initialises `net` (whose config may differ from the checkpoint's in its anchor set only)
/// from the checkpoint at `path`. Each new anchor shape takes the objectness and box-delta
/// rows of the nearest old shape (in log width and height), with the deltas rescaled so that
/// it starts out predicting the same boxes. Returns (new shape index, old shape index) for
/// every shape that is not an exact copy.
pub fn init_from(net: &mut DetectorNet, path: &Path) -> Result<Vec<(usize, usize)>, ModelError> {
    let (sidecar, tensors) = read_checked(path)?;
    if sidecar.classes.len() != net.recognition().num_classes() {
        return Err(ModelError::checkpoint(path, format!("{} classes, network has {}", sidecar.classes.len(), net.recognition().num_classes())));
    }
    let mut tensors: HashMap<String, Tensor> = tensors.into_iter().collect();
    let old = crate::anchors::anchor_shapes(&sidecar.config.anchor_sizes, &sidecar.config.anchor_aspects);
    let new = crate::anchors::anchor_shapes(&net.cfg.anchor_sizes, &net.cfg.anchor_aspects);
    let nearest = nearest_shapes(&old, &new);
    let moved: Vec<(usize, usize)> = nearest.iter().copied().enumerate().filter(|&(j, i)| old.len() != new.len() || i != j || old[i] != new[j]).collect();
    if !moved.is_empty() {
        let mut take = |name: &str| tensors.remove(name).ok_or_else(|| ModelError::checkpoint(path, format!("missing tensor {name}")));
        let (ow, ob) = (take("localization.objectness.weight")?, take("localization.objectness.bias")?);
        let (dw, db) = (take("localization.deltas.weight")?, take("localization.deltas.bias")?);
        let idx = Tensor::from_slice(&nearest.iter().map(|&i| i as i64).collect::<Vec<_>>());
        tensors.insert("localization.objectness.weight".into(), ow.f_index_select(0, &idx)?);
        tensors.insert("localization.objectness.bias".into(), ob.f_index_select(0, &idx)?);
        let mut rows = Vec::with_capacity(4 * new.len());
        let (mut scale, mut shift) = (Vec::with_capacity(4 * new.len()), Vec::with_capacity(4 * new.len()));
        for (j, &i) in nearest.iter().enumerate() {
            let (rw, rh) = (old[i].0 / new[j].0, old[i].1 / new[j].1);
            rows.extend((0..4).map(|c| (4 * i + c) as i64));
            scale.extend([rw, rh, 1.0, 1.0]);
            shift.extend([0.0, 0.0, rw.ln(), rh.ln()]);
        }
        let rows = Tensor::from_slice(&rows);
        let scale = Tensor::from_slice(&scale);
        let dw = dw.f_index_select(0, &rows)?;
        let dw = dw.f_mul(&scale.f_view([-1, 1, 1, 1])?.f_to_kind(dw.kind())?)?;
        let db = db.f_index_select(0, &rows)?;
        let db = db.f_mul(&scale.f_to_kind(db.kind())?)?.f_add(&Tensor::from_slice(&shift).f_to_kind(db.kind())?)?;
        tensors.insert("localization.deltas.weight".into(), dw);
        tensors.insert("localization.deltas.bias".into(), db);
    }
    let (old, new) = (&sidecar.config, &net.cfg);
    let added = |o: Option<i64>, n: Option<i64>| o.is_none() && n.is_some();
    if added(old.fine_channels, new.fine_channels) || added(old.finest_channels, new.finest_channels) {
        // Appended samples only: a checkpoint with the stride-4 branch but not the stride-8 one
        // would need its columns moved, not padded.
        if added(old.fine_channels, new.fine_channels) && old.finest_channels.is_some() {
            return Err(ModelError::checkpoint(path, "cannot add the stride-8 branch in front of a stride-4 one".to_string()));
        }
        add_fine_branch(net, &mut tensors)?;
    }
    copy_into(net, tensors, path, &HashMap::new())?;
    Ok(moved)
}

/// Widens a checkpoint without the stride-8 or stride-4 branch to `net`'s: a new branch's
/// conv keeps its fresh initialisation and fc6 and the class head get zero columns for the appended samples,
/// so the widened network starts out computing exactly what the checkpoint did.
fn add_fine_branch(net: &DetectorNet, tensors: &mut HashMap<String, Tensor>) -> Result<(), ModelError> {
    let _guard = tch::no_grad_guard();
    for (name, var) in net.vs.variables() {
        if (name.starts_with("recognition.fine.") || name.starts_with("recognition.finest.")) && !tensors.contains_key(&name) {
            tensors.insert(name, var.f_detach()?.copy());
        }
    }
    let cls_cols = net.recognition().feature_dim() as i64;
    for (name, cols) in [("recognition.fc6.weight", net.cfg.sampled_channels() * net.cfg.grid * net.cfg.grid), ("recognition.cls.weight", cls_cols)] {
        if let Some(src) = tensors.remove(name) {
            let size = src.size();
            let src = if size.len() == 2 && size[1] < cols {
                let pad = Tensor::f_zeros([size[0], cols - size[1]], (src.kind(), src.device()))?;
                Tensor::f_cat(&[src, pad], 1)?
            } else {
                src
            };
            tensors.insert(name.to_string(), src);
        }
    }
    Ok(())
}

/// For each shape of `new`, the index of the closest shape of `old` (L1 in log w, log h).
pub fn nearest_shapes(old: &[(f32, f32)], new: &[(f32, f32)]) -> Vec<usize> {
    let d = |a: (f32, f32), b: (f32, f32)| (a.0 / b.0).ln().abs() + (a.1 / b.1).ln().abs();
    new.iter()
        .map(|&n| (0..old.len()).min_by(|&x, &y| d(old[x], n).total_cmp(&d(old[y], n))).unwrap_or(0))
        .collect()
}

/// Sidecar and tensors of a checkpoint whose weights match the sidecar's fingerprint.
fn read_checked(path: &Path) -> Result<(Sidecar, Vec<(String, Tensor)>), ModelError> {
    let sidecar = read_sidecar(path)?;
    let bytes = std::fs::read(path).map_err(|e| ModelError::io(path, e))?;
    let mut h = Fnv64::default();
    h.update(&bytes);
    if h.hex() != sidecar.weights_fnv1a64 {
        return Err(ModelError::checkpoint(
            path,
            format!("weights fingerprint {} does not match the sidecar's {} (corrupt or replaced file)", h.hex(), sidecar.weights_fnv1a64),
        ));
    }
    let tensors = Tensor::read_safetensors(path).map_err(|e| ModelError::checkpoint(path, format!("not a valid safetensors file: {e}")))?;
    Ok((sidecar, tensors))
}

/// Copies `tensors` (names after `rename`) into the matching variables of `net`; every
/// variable must be present with the right shape. Returns nothing on success.
pub(crate) fn copy_into(net: &mut DetectorNet, tensors: HashMap<String, Tensor>, path: &Path, rename: &HashMap<String, String>) -> Result<(), ModelError> {
    let mut vars = net.vs.variables();
    let (hw, hb) = net.recognition().head_tensors();
    vars.insert("recognition.cls.weight".into(), hw.shallow_clone());
    vars.insert("recognition.cls.bias".into(), hb.shallow_clone());
    let mut tensors: HashMap<String, Tensor> =
        tensors.into_iter().map(|(k, v)| (rename.get(&k).cloned().unwrap_or(k), v)).collect();
    let _guard = tch::no_grad_guard();
    let mut names: Vec<&String> = vars.keys().collect();
    names.sort();
    for name in names {
        let var = &vars[name];
        let mut src = tensors.remove(name).ok_or_else(|| ModelError::checkpoint(path, format!("missing tensor {name}")))?;
        let fc7 = net.cfg.fc_dims[1];
        if name == "recognition.cls.weight" && src.size().len() == 2 && var.size().len() == 2 && src.size()[0] == var.size()[0] && src.size()[1] == fc7 && var.size()[1] > fc7 {
            // A head trained without the descriptor: its rows are zero on it.
            let pad = Tensor::f_zeros([src.size()[0], var.size()[1] - fc7], (src.kind(), src.device()))?;
            src = Tensor::f_cat(&[src, pad], 1)?;
        }
        if src.size() != var.size() {
            return Err(ModelError::checkpoint(path, format!("tensor {name} has shape {:?}, network expects {:?}", src.size(), var.size())));
        }
        let mut dst = var.shallow_clone();
        dst.f_copy_(&src.f_to_kind(var.kind())?.f_to_device(var.device())?)?;
    }
    Ok(())
}

/// Loads torchvision VGG-16 weights (a `vgg16().state_dict()` saved as safetensors) into a
/// VGG-16 network: `features.*` into the trunk and, when present and `with_fc`, `classifier.0`
/// / `classifier.3` into fc6 / fc7. Returns how many tensors were copied.
pub fn load_torchvision_vgg16(net: &mut DetectorNet, path: &Path, with_fc: bool) -> Result<usize, ModelError> {
    if net.cfg.trunk != crate::config::TrunkKind::Vgg16 {
        return Err(ModelError::InvalidConfig("torchvision VGG-16 weights need the vgg16 config".into()));
    }
    let tensors: HashMap<String, Tensor> = Tensor::read_safetensors(path)
        .map_err(|e| ModelError::checkpoint(path, format!("not a valid safetensors file: {e}")))?
        .into_iter()
        .collect();
    let mut pairs: Vec<(String, String)> =
        crate::trunk::Vgg16Trunk::torchvision_names().into_iter().map(|n| (n.clone(), format!("trunk.{n}"))).collect();
    if with_fc {
        for (tv, ours) in [("classifier.0", "recognition.fc6"), ("classifier.3", "recognition.fc7")] {
            for p in ["weight", "bias"] {
                pairs.push((format!("{tv}.{p}"), format!("{ours}.{p}")));
            }
        }
    }
    let vars = net.vs.variables();
    let _guard = tch::no_grad_guard();
    for (src_name, dst_name) in &pairs {
        let src = tensors.get(src_name).ok_or_else(|| ModelError::checkpoint(path, format!("missing tensor {src_name}")))?;
        let dst = vars.get(dst_name).ok_or_else(|| ModelError::checkpoint(path, format!("network has no {dst_name}")))?;
        if src.size() != dst.size() {
            return Err(ModelError::checkpoint(path, format!("{src_name} has shape {:?}, {dst_name} expects {:?}", src.size(), dst.size())));
        }
        dst.shallow_clone().f_copy_(&src.f_to_kind(dst.kind())?.f_to_device(dst.device())?)?;
    }
    Ok(pairs.len())
}
