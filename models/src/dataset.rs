//! COCO-format detection datasets: `DIR/annotations.json` (COCO `images`, `annotations`,
//! `categories`) with image files relative to DIR or to DIR/images (hri-sim's layout).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use hri_coco::{Annotation, Category, CocoDataset, Image};

use crate::boxes::BBox;
use crate::checkpoint::{ClassEntry, Fnv64};
use crate::error::ModelError;
use crate::image::RgbImage;

/// Annotation file names tried in order.
pub const ANNOTATION_FILES: [&str; 2] = ["annotations.json", "instances.json"];

/// One image with its ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    pub image_id: u64,
    pub file: PathBuf,
    pub width: u32,
    pub height: u32,
    /// Boxes in the image's pixels.
    pub boxes: Vec<BBox>,
    /// 0-based index into [`Dataset::classes`] per box.
    pub classes: Vec<usize>,
}

/// A COCO dataset: classes sorted by category id, samples in file order.
#[derive(Debug, Clone)]
pub struct Dataset {
    pub root: PathBuf,
    pub classes: Vec<ClassEntry>,
    pub samples: Vec<Sample>,
    /// FNV-1a 64 of the annotation file.
    pub annotations_hash: String,
}

impl Dataset {
    /// Reads and validates `dir`'s annotation file (hri-coco's checks, plus category ids that
    /// fit a class id and image files inside `dir`); boxes are clipped to the image, crowd
    /// annotations and boxes under a pixel are skipped.
    pub fn open(dir: &Path) -> Result<Self, ModelError> {
        let file = ANNOTATION_FILES
            .iter()
            .map(|f| dir.join(f))
            .find(|p| p.is_file())
            .ok_or_else(|| ModelError::dataset(dir, format!("none of {ANNOTATION_FILES:?} found")))?;
        let bytes = std::fs::read(&file).map_err(|e| ModelError::io(&file, e))?;
        let text = std::str::from_utf8(&bytes).map_err(|e| ModelError::dataset(&file, format!("not UTF-8: {e}")))?;
        let coco = CocoDataset::from_json(text, &file.display().to_string())?;
        let mut h = Fnv64::default();
        h.update(&bytes);
        let mut cats: Vec<&Category> = coco.categories.iter().collect();
        cats.sort_by_key(|c| c.id);
        let classes = cats
            .iter()
            .map(|c| match u32::try_from(c.id) {
                Ok(id) => Ok(ClassEntry { id, name: c.name.clone() }),
                Err(_) => Err(ModelError::dataset(&file, format!("category id {} does not fit a class id", c.id))),
            })
            .collect::<Result<Vec<ClassEntry>, ModelError>>()?;
        if classes.is_empty() {
            return Err(ModelError::dataset(&file, "no categories"));
        }
        let cat_index: HashMap<u64, usize> = classes.iter().enumerate().map(|(i, c)| (u64::from(c.id), i)).collect();
        let mut samples: Vec<Sample> = Vec::with_capacity(coco.images.len());
        let mut img_index: HashMap<u64, usize> = HashMap::new();
        for im in &coco.images {
            if im.file_name.contains("..") || Path::new(&im.file_name).is_absolute() {
                return Err(ModelError::dataset(&file, format!("image {} file name {:?} leaves the dataset", im.id, im.file_name)));
            }
            img_index.insert(im.id, samples.len());
            let direct = dir.join(&im.file_name);
            let in_images = dir.join("images").join(&im.file_name);
            let file = if !direct.is_file() && in_images.is_file() { in_images } else { direct };
            samples.push(Sample { image_id: im.id, file, width: im.width, height: im.height, boxes: vec![], classes: vec![] });
        }
        for a in &coco.annotations {
            if a.iscrowd != 0 {
                continue;
            }
            let si = *img_index.get(&a.image_id).ok_or_else(|| ModelError::dataset(&file, format!("annotation for unknown image {}", a.image_id)))?;
            let ci = *cat_index.get(&a.category_id).ok_or_else(|| ModelError::dataset(&file, format!("unknown category {}", a.category_id)))?;
            let [x, y, w, hh] = a.bbox.map(|v| v as f32);
            let b = BBox::from_xywh(x, y, w, hh);
            crate::boxes::check(&b).map_err(|e| ModelError::dataset(&file, format!("image {}: {e}", a.image_id)))?;
            let s = &mut samples[si];
            let b = b.clip(s.width as f32, s.height as f32);
            if b.width() < 1.0 || b.height() < 1.0 {
                continue;
            }
            s.boxes.push(b);
            s.classes.push(ci);
        }
        Ok(Dataset { root: dir.to_path_buf(), classes, samples, annotations_hash: h.hex() })
    }

    /// The classes that have at least one annotation, in category order.
    pub fn annotated_classes(&self) -> Vec<ClassEntry> {
        let mut seen = vec![false; self.classes.len()];
        for s in &self.samples {
            for &c in &s.classes {
                seen[c] = true;
            }
        }
        self.classes.iter().zip(seen).filter(|(_, s)| *s).map(|(c, _)| c.clone()).collect()
    }

    pub fn len(&self) -> usize {
        self.samples.len()
    }

    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Decodes one sample's image and checks its size against the annotation.
    pub fn load_image(&self, sample: &Sample) -> Result<RgbImage, ModelError> {
        let img = RgbImage::read_png(&sample.file)?;
        if img.width != sample.width || img.height != sample.height {
            return Err(ModelError::dataset(
                &sample.file,
                format!("image is {}x{}, annotation says {}x{}", img.width, img.height, sample.width, sample.height),
            ));
        }
        Ok(img)
    }

    /// Maps this dataset's class indices onto `target` (by name). A class that `target`
    /// lacks is an error when annotated and maps to `usize::MAX` otherwise.
    pub fn class_map(&self, target: &[ClassEntry]) -> Result<Vec<usize>, ModelError> {
        let annotated = self.annotated_classes();
        self.classes
            .iter()
            .map(|c| match target.iter().position(|t| t.name == c.name) {
                Some(i) => Ok(i),
                None if annotated.contains(c) => Err(ModelError::dataset(&self.root, format!("class {:?} unknown to the model", c.name))),
                None => Ok(usize::MAX),
            })
            .collect()
    }
}

/// One image for [`write_annotations`]: id, file name, width, height, (box, class index).
pub type ImageEntry<'a> = (u64, &'a str, u32, u32, Vec<(BBox, usize)>);

/// Writes a COCO dataset (annotations.json only; images are the caller's), for tests and tools.
pub fn write_annotations(dir: &Path, classes: &[ClassEntry], samples: &[ImageEntry]) -> Result<PathBuf, ModelError> {
    let mut coco = CocoDataset { info: None, licenses: vec![], images: vec![], annotations: vec![], categories: vec![] };
    for (id, name, w, h, objs) in samples {
        coco.images.push(Image::new(*id, (*name).to_string(), *w, *h));
        for (b, c) in objs {
            let cat = classes.get(*c).ok_or_else(|| ModelError::dataset(dir, format!("class index {c} out of range")))?;
            let ann_id = coco.annotations.len() as u64 + 1;
            coco.annotations.push(Annotation::new(ann_id, *id, u64::from(cat.id), b.to_xywh().map(f64::from), f64::from(b.area())));
        }
    }
    coco.categories = classes
        .iter()
        .map(|c| Category::new(u64::from(c.id), c.name.clone(), "object".into()))
        .collect();
    let path = dir.join(ANNOTATION_FILES[0]);
    coco.write(&path)?;
    Ok(path)
}

/// Encodes `img` as an 8-bit RGB PNG.
pub fn write_png(path: &Path, img: &RgbImage) -> Result<(), ModelError> {
    let file = std::fs::File::create(path).map_err(|e| ModelError::io(path, e))?;
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), img.width, img.height);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let bad = |e: png::EncodingError| ModelError::InvalidImage(format!("{}: {e}", path.display()));
    let mut w = enc.write_header().map_err(bad)?;
    w.write_image_data(&img.data).map_err(bad)?;
    w.finish().map_err(bad)?;
    Ok(())
}
