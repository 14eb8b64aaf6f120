//! Audio in: a strict RIFF/WAVE reader (16-bit PCM, any channel count, mixed to mono),
//! resampling to the recogniser's rate, and the energy endpointer that cuts live audio into
//! utterances.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::SpeechError;

/// Mono 16-bit PCM at one rate.
#[derive(Debug, Clone, PartialEq)]
pub struct Pcm {
    pub sample_rate: u32,
    pub samples: Vec<i16>,
}

impl Pcm {
    /// Length in seconds.
    pub fn duration_s(&self) -> f64 {
        if self.sample_rate == 0 {
            0.0
        } else {
            self.samples.len() as f64 / f64::from(self.sample_rate)
        }
    }

    /// A 16-bit mono WAV file of the samples, as [`parse_wav`] reads it.
    pub fn to_wav(&self) -> Vec<u8> {
        let data_len = u32::try_from(self.samples.len() * 2).unwrap_or(u32::MAX - 36);
        let mut b = Vec::with_capacity(44 + self.samples.len() * 2);
        for (chunk, v) in [(&b"RIFF"[..], 36u32.saturating_add(data_len)), (b"WAVEfmt ", 16)] {
            b.extend_from_slice(chunk);
            b.extend_from_slice(&v.to_le_bytes());
        }
        for v in [1u16, 1] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(&self.sample_rate.to_le_bytes());
        b.extend_from_slice(&self.sample_rate.saturating_mul(2).to_le_bytes());
        for v in [2u16, 16] {
            b.extend_from_slice(&v.to_le_bytes());
        }
        b.extend_from_slice(b"data");
        b.extend_from_slice(&data_len.to_le_bytes());
        b.extend(self.samples.iter().flat_map(|s| s.to_le_bytes()));
        b
    }
}

fn u16_at(b: &[u8], i: usize) -> Option<u16> {
    Some(u16::from_le_bytes([*b.get(i)?, *b.get(i + 1)?]))
}

fn u32_at(b: &[u8], i: usize) -> Option<u32> {
    Some(u32::from_le_bytes([*b.get(i)?, *b.get(i + 1)?, *b.get(i + 2)?, *b.get(i + 3)?]))
}

/// Parses a WAV file's bytes. A `data` chunk whose declared size runs past the end (as
/// streaming writers such as `espeak-ng --stdout` leave it) is cut to the bytes present, and
/// a size of 0 (`text2wave -o -`) means "to the end".
pub fn parse_wav(bytes: &[u8]) -> Result<Pcm, SpeechError> {
    let bad = |m: &str| SpeechError::Wav(m.to_owned());
    if bytes.len() < 12 || &bytes[0..4] != b"RIFF" || &bytes[8..12] != b"WAVE" {
        return Err(bad("not a RIFF/WAVE file"));
    }
    let mut pos = 12usize;
    let mut format: Option<(u16, u16, u32, u16)> = None;
    while pos + 8 <= bytes.len() {
        let id = &bytes[pos..pos + 4];
        let size = u32_at(bytes, pos + 4).ok_or_else(|| bad("truncated chunk header"))? as usize;
        let body = pos + 8;
        if id == b"fmt " {
            if size < 16 || body + 16 > bytes.len() {
                return Err(bad("fmt chunk too short"));
            }
            let tag = u16_at(bytes, body).ok_or_else(|| bad("fmt"))?;
            let channels = u16_at(bytes, body + 2).ok_or_else(|| bad("fmt"))?;
            let rate = u32_at(bytes, body + 4).ok_or_else(|| bad("fmt"))?;
            let bits = u16_at(bytes, body + 14).ok_or_else(|| bad("fmt"))?;
            format = Some((tag, channels, rate, bits));
        } else if id == b"data" {
            let (tag, channels, rate, bits) = format.ok_or_else(|| bad("data chunk before fmt chunk"))?;
            // 0xFFFE is WAVE_FORMAT_EXTENSIBLE; its sub-format is PCM for what we accept.
            if tag != 1 && tag != 0xFFFE {
                return Err(SpeechError::Wav(format!("format tag {tag} is not PCM")));
            }
            if bits != 16 {
                return Err(SpeechError::Wav(format!("{bits}-bit samples; only 16-bit PCM is read")));
            }
            if channels == 0 || channels > 8 {
                return Err(SpeechError::Wav(format!("{channels} channels")));
            }
            if !(8_000..=96_000).contains(&rate) {
                return Err(SpeechError::Wav(format!("sample rate {rate} Hz")));
            }
            // Streaming writers leave the size 0 (`text2wave -o -`) or a placeholder.
            let end = if size == 0 { bytes.len() } else { body.saturating_add(size).min(bytes.len()) };
            let data = &bytes[body.min(end)..end];
            let frame = 2 * channels as usize;
            let samples = data
                .chunks_exact(frame)
                .map(|f| {
                    let sum: i32 = f.chunks_exact(2).map(|s| i32::from(i16::from_le_bytes([s[0], s[1]]))).sum();
                    (sum / i32::from(channels)) as i16
                })
                .collect();
            return Ok(Pcm { sample_rate: rate, samples });
        }
        pos = body.saturating_add(size).saturating_add(size & 1);
    }
    Err(bad("no data chunk"))
}

/// Reads a WAV file.
pub fn read_wav(path: &Path) -> Result<Pcm, SpeechError> {
    let bytes = std::fs::read(path).map_err(|source| SpeechError::File { path: path.to_owned(), source })?;
    parse_wav(&bytes)
}

/// Resamples to `rate` by windowed-sinc interpolation (8 taps a side, with the cut-off at
/// the lower Nyquist frequency so downsampling does not alias).
pub fn resample(pcm: &Pcm, rate: u32) -> Pcm {
    if pcm.sample_rate == rate || pcm.samples.is_empty() || pcm.sample_rate == 0 || rate == 0 {
        return Pcm { sample_rate: rate, samples: pcm.samples.clone() };
    }
    let ratio = f64::from(rate) / f64::from(pcm.sample_rate);
    let cutoff = ratio.min(1.0);
    let n_out = ((pcm.samples.len() as f64) * ratio).floor() as usize;
    const HALF: i64 = 8;
    let src = &pcm.samples;
    let samples = (0..n_out)
        .map(|i| {
            let t = i as f64 / ratio;
            let center = t.floor() as i64;
            let (mut acc, mut wsum) = (0.0f64, 0.0f64);
            for k in (center - HALF + 1)..=(center + HALF) {
                if k < 0 || k as usize >= src.len() {
                    continue;
                }
                let x = t - k as f64;
                let sinc = if x.abs() < 1e-9 { 1.0 } else { (std::f64::consts::PI * x * cutoff).sin() / (std::f64::consts::PI * x * cutoff) };
                let w = 0.5 + 0.5 * (std::f64::consts::PI * x / HALF as f64).cos();
                let c = sinc * w;
                acc += c * f64::from(src[k as usize]);
                wsum += c;
            }
            let v = if wsum.abs() > 1e-9 { acc / wsum } else { 0.0 };
            v.round().clamp(-32768.0, 32767.0) as i16
        })
        .collect();
    Pcm { sample_rate: rate, samples }
}

/// Parameters of the energy endpointer, in 10 ms frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VadConfig {
    /// Speech starts when a frame's energy exceeds the noise floor by this many dB ...
    pub start_db: f32,
    /// ... for this many consecutive frames.
    pub start_frames: u32,
    /// Speech ends after this many frames below `start_db - hysteresis_db`.
    pub hangover_frames: u32,
    pub hysteresis_db: f32,
    /// Audio kept before the detected start, so the first phone is not cut.
    pub preroll_frames: u32,
    /// An utterance is cut here even if the person keeps talking.
    pub max_frames: u32,
    /// Utterances shorter than this are dropped as clicks.
    pub min_speech_frames: u32,
    /// Lowest noise floor assumed, dBFS (digital silence would otherwise make any hiss speech).
    pub min_floor_db: f32,
}

impl Default for VadConfig {
    fn default() -> Self {
        Self {
            start_db: 12.0,
            start_frames: 5,
            hangover_frames: 60,
            hysteresis_db: 4.0,
            preroll_frames: 25,
            max_frames: 1000,
            min_speech_frames: 15,
            min_floor_db: -60.0,
        }
    }
}

/// Frame energy in dBFS.
pub(crate) fn frame_db(frame: &[i16]) -> f32 {
    if frame.is_empty() {
        return -120.0;
    }
    let e: f64 = frame.iter().map(|&s| f64::from(s) * f64::from(s)).sum::<f64>() / frame.len() as f64;
    (10.0 * (e / (32768.0f64 * 32768.0)).max(1e-12).log10()) as f32
}

/// Cuts a live stream into utterances by frame energy against a tracked noise floor.
#[derive(Debug, Clone)]
pub struct Endpointer {
    cfg: VadConfig,
    frame_len: usize,
    pending: Vec<i16>,
    floor_db: f32,
    /// Recent frames before speech, for the pre-roll.
    history: std::collections::VecDeque<Vec<i16>>,
    in_speech: bool,
    loud_run: u32,
    quiet_run: u32,
    speech_frames: u32,
    utterance: Vec<i16>,
    frames_in_utt: u32,
}

impl Endpointer {
    pub fn new(cfg: VadConfig, sample_rate: u32) -> Self {
        let frame_len = (sample_rate / 100).max(1) as usize;
        Self {
            floor_db: cfg.min_floor_db,
            cfg,
            frame_len,
            pending: Vec::new(),
            history: std::collections::VecDeque::new(),
            in_speech: false,
            loud_run: 0,
            quiet_run: 0,
            speech_frames: 0,
            utterance: Vec::new(),
            frames_in_utt: 0,
        }
    }

    /// Whether an utterance is open.
    pub fn in_speech(&self) -> bool {
        self.in_speech
    }

    /// Feeds samples; returns the utterances that ended within them.
    pub fn push(&mut self, samples: &[i16]) -> Vec<Vec<i16>> {
        self.pending.extend_from_slice(samples);
        let mut done = Vec::new();
        let n = self.pending.len() / self.frame_len;
        let frames: Vec<Vec<i16>> = self.pending.chunks_exact(self.frame_len).take(n).map(<[i16]>::to_vec).collect();
        self.pending.drain(..n * self.frame_len);
        for f in frames {
            if let Some(u) = self.frame(f) {
                done.push(u);
            }
        }
        done
    }

    /// Closes the open utterance (the source said it ended); `None` if too short or none.
    pub fn flush(&mut self) -> Option<Vec<i16>> {
        let rest = std::mem::take(&mut self.pending);
        if self.in_speech {
            self.utterance.extend_from_slice(&rest);
        }
        self.finish()
    }

    fn finish(&mut self) -> Option<Vec<i16>> {
        let was = self.in_speech;
        let speech = self.speech_frames;
        self.in_speech = false;
        self.loud_run = 0;
        self.quiet_run = 0;
        self.speech_frames = 0;
        self.frames_in_utt = 0;
        self.history.clear();
        let u = std::mem::take(&mut self.utterance);
        (was && speech >= self.cfg.min_speech_frames).then_some(u)
    }

    fn frame(&mut self, f: Vec<i16>) -> Option<Vec<i16>> {
        let db = frame_db(&f);
        let loud = db > self.floor_db + self.cfg.start_db;
        if !self.in_speech {
            // The floor follows quiet frames quickly and loud ones slowly.
            let rate = if db < self.floor_db { 0.3 } else { 0.02 };
            self.floor_db = (self.floor_db + rate * (db - self.floor_db)).max(self.cfg.min_floor_db);
            self.loud_run = if loud { self.loud_run + 1 } else { 0 };
            self.history.push_back(f);
            let keep = (self.cfg.preroll_frames + self.cfg.start_frames) as usize;
            while self.history.len() > keep {
                self.history.pop_front();
            }
            if self.loud_run >= self.cfg.start_frames {
                self.in_speech = true;
                self.speech_frames = self.loud_run;
                self.utterance = self.history.drain(..).flatten().collect();
                self.frames_in_utt = self.utterance.len() as u32 / self.frame_len as u32;
            }
            return None;
        }
        self.utterance.extend_from_slice(&f);
        self.frames_in_utt += 1;
        let still = db > self.floor_db + self.cfg.start_db - self.cfg.hysteresis_db;
        if still {
            self.quiet_run = 0;
            self.speech_frames += 1;
        } else {
            self.quiet_run += 1;
        }
        if self.quiet_run >= self.cfg.hangover_frames || self.frames_in_utt >= self.cfg.max_frames {
            return self.finish();
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn wav(rate: u32, channels: u16, samples: &[i16], declared: Option<u32>) -> Vec<u8> {
        let data_len = (samples.len() * 2) as u32;
        let mut b = Vec::new();
        b.extend_from_slice(b"RIFF");
        b.extend_from_slice(&(36 + data_len).to_le_bytes());
        b.extend_from_slice(b"WAVEfmt ");
        b.extend_from_slice(&16u32.to_le_bytes());
        b.extend_from_slice(&1u16.to_le_bytes());
        b.extend_from_slice(&channels.to_le_bytes());
        b.extend_from_slice(&rate.to_le_bytes());
        b.extend_from_slice(&(rate * 2 * u32::from(channels)).to_le_bytes());
        b.extend_from_slice(&(2 * channels).to_le_bytes());
        b.extend_from_slice(&16u16.to_le_bytes());
        b.extend_from_slice(b"LIST");
        b.extend_from_slice(&3u32.to_le_bytes());
        b.extend_from_slice(b"abc\0");
        b.extend_from_slice(b"data");
        b.extend_from_slice(&declared.unwrap_or(data_len).to_le_bytes());
        for s in samples {
            b.extend_from_slice(&s.to_le_bytes());
        }
        b
    }

    #[test]
    fn reads_mono_stereo_and_streamed_wavs() {
        let p = parse_wav(&wav(16_000, 1, &[1, -2, 3], None)).expect("mono");
        assert_eq!(p, Pcm { sample_rate: 16_000, samples: vec![1, -2, 3] });
        let p = parse_wav(&wav(22_050, 2, &[10, 20, -10, -30], None)).expect("stereo");
        assert_eq!(p.samples, vec![15, -20]);
        let p = parse_wav(&wav(22_050, 1, &[5, 6], Some(0x7fff_f000))).expect("streamed");
        assert_eq!(p.samples, vec![5, 6]);
    }

    #[test]
    fn bad_wavs_are_typed_errors() {
        assert!(parse_wav(b"").is_err());
        assert!(parse_wav(b"RIFF\0\0\0\0WAVE").is_err());
        let mut eight_bit = wav(16_000, 1, &[1], None);
        eight_bit[34] = 8;
        assert!(parse_wav(&eight_bit).is_err());
        let mut zero_ch = wav(16_000, 1, &[1], None);
        zero_ch[22] = 0;
        assert!(parse_wav(&zero_ch).is_err());
        let good = wav(16_000, 1, &[1, 2, 3, 4], None);
        for cut in 0..good.len() {
            let _ = parse_wav(&good[..cut]);
        }
        let mut huge = good.clone();
        huge[16..20].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(parse_wav(&huge).is_err());
    }

    fn tone(rate: u32, hz: f64, secs: f64, amp: f64) -> Vec<i16> {
        (0..(f64::from(rate) * secs) as usize).map(|i| (amp * (2.0 * std::f64::consts::PI * hz * i as f64 / f64::from(rate)).sin()) as i16).collect()
    }

    #[test]
    fn resampling_keeps_a_tone_and_the_length() {
        let src = Pcm { sample_rate: 22_050, samples: tone(22_050, 440.0, 1.0, 10_000.0) };
        let out = resample(&src, 16_000);
        assert_eq!(out.sample_rate, 16_000);
        assert!((out.samples.len() as i64 - 16_000).abs() <= 1);
        let want = tone(16_000, 440.0, 1.0, 10_000.0);
        let err: f64 = out.samples[100..15_000].iter().zip(&want[100..15_000]).map(|(a, b)| (f64::from(*a) - f64::from(*b)).abs()).sum::<f64>() / 14_900.0;
        assert!(err < 200.0, "mean abs error {err}");
        assert_eq!(resample(&Pcm { sample_rate: 16_000, samples: vec![1, 2] }, 16_000).samples, vec![1, 2]);
    }

    #[test]
    fn endpointer_finds_one_utterance_between_silences() {
        let rate = 16_000;
        let mut sig: Vec<i16> = tone(rate, 7.0, 1.0, 30.0);
        let speech_start = sig.len();
        sig.extend(tone(rate, 300.0, 1.0, 8_000.0));
        sig.extend(tone(rate, 7.0, 1.5, 30.0));
        let mut ep = Endpointer::new(VadConfig::default(), rate);
        let mut got = Vec::new();
        for chunk in sig.chunks(333) {
            got.extend(ep.push(chunk));
        }
        assert_eq!(got.len(), 1, "one utterance");
        let u = &got[0];
        let len_s = u.len() as f64 / f64::from(rate);
        assert!(len_s > 1.0 && len_s < 2.0, "{len_s} s: the tone, pre-roll and hangover");
        assert!(u.len() > speech_start / 10);
        assert!(!ep.in_speech());
    }

    #[test]
    fn endpointer_ignores_clicks_and_silence_and_cuts_long_speech() {
        let rate = 16_000;
        let mut ep = Endpointer::new(VadConfig::default(), rate);
        assert!(ep.push(&vec![0; 32_000]).is_empty());
        let mut click = vec![0i16; 1600];
        click.extend(tone(rate, 300.0, 0.06, 8000.0));
        click.extend(vec![0i16; 16_000]);
        assert!(ep.push(&click).is_empty(), "a 60 ms click is not speech");
        let cfg = VadConfig { max_frames: 100, ..VadConfig::default() };
        let mut ep = Endpointer::new(cfg, rate);
        let mut long = vec![0i16; 8000];
        long.extend(tone(rate, 300.0, 3.0, 8000.0));
        let got = ep.push(&long);
        assert!(got.len() >= 2, "cut at max length: {}", got.len());
        let mut ep = Endpointer::new(VadConfig::default(), rate);
        let mut open = vec![0i16; 8000];
        open.extend(tone(rate, 300.0, 0.5, 8000.0));
        assert!(ep.push(&open).is_empty());
        assert!(ep.in_speech());
        assert!(ep.flush().is_some(), "flush closes an open utterance");
    }
}
