//! The local microphone: `arecord` (alsa-utils) capturing raw 16-bit mono PCM, read on a
//! thread and handed on in 100 ms blocks. Only with the `alsa` cargo feature.

use serde::{Deserialize, Serialize};

use crate::audio::Pcm;
use crate::SpeechError;

/// A local ALSA capture device.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MicConfig {
    /// ALSA device name, e.g. `default` or `plughw:1`.
    pub device: String,
    pub sample_rate: u32,
}

impl Default for MicConfig {
    fn default() -> Self {
        Self { device: "default".into(), sample_rate: 16_000 }
    }
}


/// A running capture; stops `arecord` when dropped.
#[derive(Debug)]
pub struct Mic {
    #[cfg(feature = "alsa")]
    child: std::process::Child,
}

impl Mic {
    #[cfg(not(feature = "alsa"))]
    pub fn start(_cfg: &MicConfig, _on_block: impl FnMut(Pcm) -> bool + Send + 'static) -> Result<Self, SpeechError> {
        Err(SpeechError::Audio("this build has no microphone support: enable the `alsa` feature".into()))
    }

    #[cfg(feature = "alsa")]
    /// Starts `arecord`; `on_block` gets every 100 ms of audio and returns false to stop reading.
    pub fn start(cfg: &MicConfig, mut on_block: impl FnMut(Pcm) -> bool + Send + 'static) -> Result<Self, SpeechError> {
        use std::io::Read;
        use std::process::{Command, Stdio};

        if cfg.device.is_empty() || cfg.device.chars().any(|c| c.is_whitespace() || c.is_control()) {
            return Err(SpeechError::Audio(format!("ALSA device {:?}", cfg.device)));
        }
        if !(8_000..=48_000).contains(&cfg.sample_rate) {
            return Err(SpeechError::Audio(format!("sample rate {} Hz", cfg.sample_rate)));
        }
        let mut child = Command::new("arecord")
            .args(["-q", "-D", &cfg.device, "-f", "S16_LE", "-c", "1", "-t", "raw", "-r", &cfg.sample_rate.to_string()])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .map_err(|e| SpeechError::Audio(format!("cannot start arecord: {e}")))?;
        let mut out = child.stdout.take().ok_or_else(|| SpeechError::Audio("arecord has no stdout".into()))?;
        let rate = cfg.sample_rate;
        std::thread::spawn(move || {
            let mut buf = vec![0u8; (rate / 10) as usize * 2];
            while out.read_exact(&mut buf).is_ok() {
                let samples = buf.chunks_exact(2).map(|b| i16::from_le_bytes([b[0], b[1]])).collect();
                if !on_block(Pcm { sample_rate: rate, samples }) {
                    break;
                }
            }
        });
        Ok(Self { child })
    }
}

#[cfg(feature = "alsa")]
impl Drop for Mic {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
