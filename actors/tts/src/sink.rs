//! Where the audio goes: the sound device through ALSA's `aplay`, or, without one, a WAV per
//! sentence in a directory (the simulator's sink) or nowhere; the file and null sinks still
//! take the audio's real duration, so the dialogue is paced as with a speaker.

use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::{Duration, Instant};

use serde::{Deserialize, Serialize};
use tokio::sync::oneshot;

use crate::wav::Audio;
use crate::TtsError;

/// Which sink plays the audio.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SinkConfig {
    /// `aplay` when ALSA lists a sound card, else `File` in `dir` when given, else `Null`.
    Auto { dir: Option<PathBuf> },
    /// ALSA through `aplay`, on `device` (e.g. `plughw:0`) or the default device.
    Aplay { device: Option<String> },
    /// Writes `say-<id>.wav` into `dir` and waits the audio's duration.
    File { dir: PathBuf },
    /// Waits the audio's duration.
    Null,
}

impl Default for SinkConfig {
    fn default() -> Self {
        SinkConfig::Auto { dir: None }
    }
}

/// Whether ALSA sees a sound card (`/proc/asound/cards` lists one).
pub fn sound_card_present() -> bool {
    std::fs::read_to_string("/proc/asound/cards").is_ok_and(|s| !s.trim().is_empty() && !s.contains("no soundcards"))
}

/// A resolved sink.
#[derive(Debug, Clone, PartialEq)]
pub enum Sink {
    Aplay { device: Option<String> },
    File { dir: PathBuf },
    Null,
}

impl Sink {
    /// Resolves `Auto` against this machine.
    pub fn from_config(cfg: &SinkConfig) -> Result<Self, TtsError> {
        Ok(match cfg {
            SinkConfig::Auto { dir } => {
                if sound_card_present() {
                    Sink::Aplay { device: None }
                } else if let Some(d) = dir {
                    Sink::file(d)?
                } else {
                    Sink::Null
                }
            }
            SinkConfig::Aplay { device } => {
                if let Some(d) = device {
                    if d.is_empty() || d.len() > 128 || d.chars().any(|c| c.is_whitespace() || c.is_control()) {
                        return Err(TtsError::Config(format!("ALSA device {d:?}")));
                    }
                }
                Sink::Aplay { device: device.clone() }
            }
            SinkConfig::File { dir } => Sink::file(dir)?,
            SinkConfig::Null => Sink::Null,
        })
    }

    fn file(dir: &Path) -> Result<Self, TtsError> {
        std::fs::create_dir_all(dir).map_err(|source| TtsError::File { path: dir.to_owned(), source })?;
        Ok(Sink::File { dir: dir.to_owned() })
    }

    pub fn name(&self) -> &'static str {
        match self {
            Sink::Aplay { .. } => "aplay",
            Sink::File { .. } => "file",
            Sink::Null => "null",
        }
    }

    /// Plays `audio` for sentence `id`; returns how long it played and whether `cancel`
    /// fired first (then playback stops at once).
    pub async fn play(&self, id: u64, audio: &Audio, cancel: oneshot::Receiver<()>) -> Result<Played, TtsError> {
        let t0 = Instant::now();
        let full = Duration::from_secs_f64(audio.duration_s());
        match self {
            Sink::Aplay { device } => {
                let mut cmd = std::process::Command::new("aplay");
                cmd.arg("-q");
                if let Some(d) = device {
                    cmd.args(["-D", d]);
                }
                cmd.arg("-").stdin(Stdio::piped()).stdout(Stdio::null()).stderr(Stdio::piped());
                let mut child = cmd.spawn().map_err(|e| TtsError::Sink(format!("cannot start aplay: {e}")))?;
                let mut stdin = child.stdin.take().ok_or_else(|| TtsError::Sink("aplay has no stdin".into()))?;
                let wav = audio.to_wav();
                // aplay reads at the playback rate, so the write blocks for about the audio's
                // length; killing aplay ends it with a broken pipe.
                let writer = tokio::task::spawn_blocking(move || {
                    use std::io::Write;
                    let _ = stdin.write_all(&wav);
                });
                let mut cancel = cancel;
                let outcome = loop {
                    tokio::select! {
                        () = tokio::time::sleep(Duration::from_millis(10)) => {
                            match child.try_wait() {
                                Ok(Some(status)) if status.success() => break Ok(Played { secs: audio.duration_s(), interrupted: false }),
                                Ok(Some(status)) => {
                                    let mut err = String::new();
                                    if let Some(mut e) = child.stderr.take() {
                                        use std::io::Read;
                                        let _ = e.read_to_string(&mut err);
                                    }
                                    break Err(TtsError::Sink(format!("aplay exited with {status}: {}", err.trim())));
                                }
                                Ok(None) => {}
                                Err(e) => break Err(TtsError::Sink(format!("aplay: {e}"))),
                            }
                        }
                        _ = &mut cancel => {
                            let _ = child.kill();
                            let _ = child.wait();
                            break Ok(Played { secs: t0.elapsed().as_secs_f64().min(audio.duration_s()), interrupted: true });
                        }
                    }
                };
                let _ = writer.await;
                outcome
            }
            Sink::File { dir } => {
                let path = dir.join(format!("say-{id}.wav"));
                tokio::fs::write(&path, audio.to_wav()).await.map_err(|source| TtsError::File { path, source })?;
                wait(t0, full, audio, cancel).await
            }
            Sink::Null => wait(t0, full, audio, cancel).await,
        }
    }
}

async fn wait(t0: Instant, full: Duration, audio: &Audio, cancel: oneshot::Receiver<()>) -> Result<Played, TtsError> {
    let rest = full.saturating_sub(t0.elapsed());
    tokio::select! {
        () = tokio::time::sleep(rest) => Ok(Played { secs: audio.duration_s(), interrupted: false }),
        _ = cancel => Ok(Played { secs: t0.elapsed().as_secs_f64().min(audio.duration_s()), interrupted: true }),
    }
}

/// How a playback ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Played {
    /// Seconds of audio played.
    pub secs: f64,
    pub interrupted: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn half_second() -> Audio {
        Audio { sample_rate: 16_000, samples: vec![0; 8_000] }
    }

    #[tokio::test]
    async fn null_sink_takes_the_audio_time_and_stops_on_cancel() {
        let (_tx, rx) = oneshot::channel();
        let t0 = Instant::now();
        let p = Sink::Null.play(1, &half_second(), rx).await.expect("play");
        assert!(t0.elapsed() >= Duration::from_millis(490));
        assert!(!p.interrupted && (p.secs - 0.5).abs() < 1e-9);
        let (tx, rx) = oneshot::channel();
        tx.send(()).expect("cancel");
        let p = Sink::Null.play(2, &half_second(), rx).await.expect("play");
        assert!(p.interrupted && p.secs < 0.5);
    }

    #[tokio::test]
    async fn file_sink_writes_a_wav() {
        let dir = tempfile::tempdir().expect("tmp");
        let sink = Sink::from_config(&SinkConfig::File { dir: dir.path().join("out") }).expect("sink");
        let (_tx, rx) = oneshot::channel();
        sink.play(7, &half_second(), rx).await.expect("play");
        let bytes = std::fs::read(dir.path().join("out/say-7.wav")).expect("written");
        assert_eq!(Audio::from_wav(&bytes).expect("wav"), half_second());
    }

    #[test]
    fn auto_picks_a_sink_and_bad_devices_are_refused() {
        let s = Sink::from_config(&SinkConfig::Auto { dir: None }).expect("auto");
        assert_eq!(s.name(), if sound_card_present() { "aplay" } else { "null" });
        assert!(Sink::from_config(&SinkConfig::Aplay { device: Some("hw:0 ; rm".into()) }).is_err());
    }
}
