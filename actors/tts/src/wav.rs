//! 16-bit mono PCM and its RIFF/WAVE encoding.

use crate::TtsError;

/// Mono 16-bit PCM at one rate.
#[derive(Debug, Clone, PartialEq)]
pub struct Audio {
    pub sample_rate: u32,
    pub samples: Vec<i16>,
}

impl Audio {
    /// Length in seconds.
    pub fn duration_s(&self) -> f64 {
        if self.sample_rate == 0 {
            0.0
        } else {
            self.samples.len() as f64 / f64::from(self.sample_rate)
        }
    }

    /// The canonical 44-byte-header WAV file.
    pub fn to_wav(&self) -> Vec<u8> {
        let data_len = u32::try_from(self.samples.len() * 2).unwrap_or(u32::MAX - 36);
        let mut b = Vec::with_capacity(44 + self.samples.len() * 2);
        b.extend_from_slice(b"RIFF");
        b.extend_from_slice(&(36u32.saturating_add(data_len)).to_le_bytes());
        b.extend_from_slice(b"WAVEfmt ");
        b.extend_from_slice(&16u32.to_le_bytes());
        b.extend_from_slice(&1u16.to_le_bytes());
        b.extend_from_slice(&1u16.to_le_bytes());
        b.extend_from_slice(&self.sample_rate.to_le_bytes());
        b.extend_from_slice(&self.sample_rate.saturating_mul(2).to_le_bytes());
        b.extend_from_slice(&2u16.to_le_bytes());
        b.extend_from_slice(&16u16.to_le_bytes());
        b.extend_from_slice(b"data");
        b.extend_from_slice(&data_len.to_le_bytes());
        for s in &self.samples {
            b.extend_from_slice(&s.to_le_bytes());
        }
        b
    }

    /// Parses a 16-bit PCM WAV (channels mixed to mono). A `data` size running past the end
    /// (`espeak-ng --stdout` streams with a placeholder) is cut to the bytes present; a size of 0
    /// (`text2wave -o -`) means "to the end".
    pub fn from_wav(bytes: &[u8]) -> Result<Self, TtsError> {
        let bad = |m: String| TtsError::Wav(m);
        let u16_at = |i: usize| bytes.get(i..i + 2).map(|s| u16::from_le_bytes([s[0], s[1]]));
        let u32_at = |i: usize| bytes.get(i..i + 4).map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]));
        if bytes.len() < 12 || &bytes[0..4] != b"RIFF" || &bytes[8..12] != b"WAVE" {
            return Err(bad("not a RIFF/WAVE file".into()));
        }
        let mut pos = 12usize;
        let mut fmt: Option<(u16, u16, u32, u16)> = None;
        while pos + 8 <= bytes.len() {
            let id = &bytes[pos..pos + 4];
            let size = u32_at(pos + 4).ok_or_else(|| bad("truncated chunk".into()))? as usize;
            let body = pos + 8;
            if id == b"fmt " {
                let f = (u16_at(body), u16_at(body + 2), u32_at(body + 4), u16_at(body + 14));
                let (Some(tag), Some(ch), Some(rate), Some(bits)) = f else { return Err(bad("fmt chunk too short".into())) };
                fmt = Some((tag, ch, rate, bits));
            } else if id == b"data" {
                let (tag, ch, rate, bits) = fmt.ok_or_else(|| bad("data before fmt".into()))?;
                if (tag != 1 && tag != 0xFFFE) || bits != 16 || ch == 0 || ch > 8 || !(8_000..=96_000).contains(&rate) {
                    return Err(bad(format!("unsupported format: tag {tag}, {ch} channels, {rate} Hz, {bits} bits")));
                }
                // Streaming writers leave the size 0 (`text2wave -o -`) or a placeholder.
                let end = if size == 0 { bytes.len() } else { body.saturating_add(size).min(bytes.len()) };
                let data = &bytes[body.min(end)..end];
                let samples = data
                    .chunks_exact(2 * ch as usize)
                    .map(|f| (f.chunks_exact(2).map(|s| i32::from(i16::from_le_bytes([s[0], s[1]]))).sum::<i32>() / i32::from(ch)) as i16)
                    .collect();
                return Ok(Self { sample_rate: rate, samples });
            }
            pos = body.saturating_add(size).saturating_add(size & 1);
        }
        Err(bad("no data chunk".into()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wav_round_trip_and_bad_input() {
        let a = Audio { sample_rate: 16_000, samples: vec![0, 1, -1, i16::MAX, i16::MIN] };
        let bytes = a.to_wav();
        assert_eq!(bytes.len(), 44 + 10);
        assert_eq!(Audio::from_wav(&bytes).expect("parse"), a);
        for cut in 0..bytes.len() {
            let _ = Audio::from_wav(&bytes[..cut]);
        }
        assert!(Audio::from_wav(b"RIFF....WAVE").is_err());
        let mut wrong_bits = bytes.clone();
        wrong_bits[34] = 24;
        assert!(Audio::from_wav(&wrong_bits).is_err());
    }
}
