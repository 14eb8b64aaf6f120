//! A plain RGB image (8-bit, row-major HWC) and its conversion to a normalised network input.

use std::io::BufReader;
use std::path::Path;

use tch::{Device, Kind, Tensor};

use crate::error::ModelError;

/// ImageNet channel means and standard deviations, the normalisation torchvision's VGG expects.
pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];

/// An 8-bit RGB image, `data` row-major with 3 bytes per pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

impl RgbImage {
    /// Checks that the buffer holds exactly `width * height * 3` bytes.
    pub fn new(width: u32, height: u32, data: Vec<u8>) -> Result<Self, ModelError> {
        let img = RgbImage { width, height, data };
        img.validate()?;
        Ok(img)
    }

    /// A uniformly coloured image.
    pub fn filled(width: u32, height: u32, rgb: [u8; 3]) -> Self {
        let n = width as usize * height as usize;
        let mut data = Vec::with_capacity(n * 3);
        for _ in 0..n {
            data.extend_from_slice(&rgb);
        }
        RgbImage { width, height, data }
    }

    pub fn validate(&self) -> Result<(), ModelError> {
        if self.width == 0 || self.height == 0 {
            return Err(ModelError::InvalidImage(format!("zero size {}x{}", self.width, self.height)));
        }
        let want = self.width as usize * self.height as usize * 3;
        if self.data.len() != want {
            return Err(ModelError::InvalidImage(format!(
                "{}x{} needs {want} bytes, got {}",
                self.width,
                self.height,
                self.data.len()
            )));
        }
        Ok(())
    }

    /// Sets pixel (x, y) when inside the image.
    pub fn put(&mut self, x: u32, y: u32, rgb: [u8; 3]) {
        if x < self.width && y < self.height {
            let i = (y as usize * self.width as usize + x as usize) * 3;
            self.data[i..i + 3].copy_from_slice(&rgb);
        }
    }

    /// Fills the pixels whose centres fall in `[x1, x2) x [y1, y2)`.
    pub fn fill_rect(&mut self, x1: u32, y1: u32, x2: u32, y2: u32, rgb: [u8; 3]) {
        for y in y1..y2.min(self.height) {
            for x in x1..x2.min(self.width) {
                self.put(x, y, rgb);
            }
        }
    }

    /// Decodes an 8-bit RGB or RGBA PNG (alpha dropped, palettes expanded).
    pub fn read_png(path: &Path) -> Result<Self, ModelError> {
        let file = std::fs::File::open(path).map_err(|e| ModelError::io(path, e))?;
        let bad = |e: String| ModelError::InvalidImage(format!("{}: {e}", path.display()));
        let mut decoder = png::Decoder::new(BufReader::new(file));
        decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
        let mut reader = decoder.read_info().map_err(|e| bad(e.to_string()))?;
        let size = reader.output_buffer_size().ok_or_else(|| bad("image too large".into()))?;
        let mut buf = vec![0u8; size];
        let info = reader.next_frame(&mut buf).map_err(|e| bad(e.to_string()))?;
        buf.truncate(info.buffer_size());
        let channels = match info.color_type {
            png::ColorType::Rgb => 3,
            png::ColorType::Rgba => 4,
            png::ColorType::Grayscale => 1,
            png::ColorType::GrayscaleAlpha => 2,
            png::ColorType::Indexed => return Err(bad("unexpanded palette".into())),
        };
        let (w, h) = (info.width, info.height);
        let mut data = Vec::with_capacity(w as usize * h as usize * 3);
        for px in buf.chunks_exact(channels) {
            match channels {
                1 | 2 => data.extend_from_slice(&[px[0], px[0], px[0]]),
                _ => data.extend_from_slice(&px[..3]),
            }
        }
        RgbImage::new(w, h, data)
    }

    /// A (3, H, W) uint8 tensor on the CPU.
    pub fn to_tensor_u8(&self) -> Result<Tensor, ModelError> {
        self.validate()?;
        Ok(Tensor::from_slice(&self.data)
            .f_view([self.height as i64, self.width as i64, 3])?
            .f_permute([2, 0, 1])?
            .f_contiguous()?)
    }
}

/// Resizes a (3, H, W) uint8 tensor to (3, size, size) uint8 (bilinear, like the paper's
/// reshape of every image to 400x400).
pub fn resize_u8(img: &Tensor, size: i64) -> Result<Tensor, ModelError> {
    let x = img.f_to_kind(Kind::Float)?.f_unsqueeze(0)?;
    let y = x.f_upsample_bilinear2d([size, size], false, None, None)?;
    Ok(y.f_squeeze_dim(0)?.f_round()?.f_clamp(0.0, 255.0)?.f_to_kind(Kind::Uint8)?)
}

/// Network input: (1, 3, size, size) float, scaled to [0, 1] and ImageNet-normalised.
pub fn normalize(img_u8: &Tensor, device: Device) -> Result<Tensor, ModelError> {
    let mean = Tensor::from_slice(&IMAGENET_MEAN).f_view([1, 3, 1, 1])?.f_to_device(device)?;
    let std = Tensor::from_slice(&IMAGENET_STD).f_view([1, 3, 1, 1])?.f_to_device(device)?;
    let x = img_u8.f_to_device(device)?.f_to_kind(Kind::Float)?.f_div_scalar(255.0)?;
    let x = if x.dim() == 3 { x.f_unsqueeze(0)? } else { x };
    Ok(x.f_sub(&mean)?.f_div(&std)?)
}

/// Resized and normalised network input for `image`, plus the factors (sx, sy) that map
/// boxes in network coordinates back to the image's own pixels.
pub fn prepare(image: &RgbImage, size: i64, device: Device) -> Result<(Tensor, f32, f32), ModelError> {
    let t = image.to_tensor_u8()?;
    let t = if image.width as i64 == size && image.height as i64 == size { t } else { resize_u8(&t, size)? };
    let x = normalize(&t, device)?;
    Ok((x, image.width as f32 / size as f32, image.height as f32 / size as f32))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_wrong_buffer_length() {
        assert!(RgbImage::new(2, 2, vec![0; 11]).is_err());
        assert!(RgbImage::new(0, 2, vec![]).is_err());
        assert!(RgbImage::new(2, 2, vec![0; 12]).is_ok());
    }

    #[test]
    fn tensor_layout_is_chw() -> Result<(), ModelError> {
        let mut img = RgbImage::filled(3, 2, [0, 0, 0]);
        img.put(2, 1, [10, 20, 30]);
        let t = img.to_tensor_u8()?;
        assert_eq!(t.size(), vec![3, 2, 3]);
        assert_eq!(t.int64_value(&[0, 1, 2]), 10);
        assert_eq!(t.int64_value(&[2, 1, 2]), 30);
        Ok(())
    }
}
