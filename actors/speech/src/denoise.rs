//! Stationary-noise suppression before recognition: power spectral subtraction on a short-time
//! Fourier transform, the noise spectrum taken from the utterance's quietest frames (the
//! endpointer keeps some silence around the words), so fans, hum and hiss that stay steady
//! over the utterance are taken out without a separate noise recording.

use serde::{Deserialize, Serialize};

/// Settings of the suppression.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DenoiseConfig {
    /// Off: the audio goes to the recogniser as heard.
    pub enabled: bool,
    /// Window length, ms (rounded up to a power of two of samples); half of it is the hop.
    pub window_ms: u32,
    /// Share of the frames, the quietest ones, whose mean power per frequency is the noise.
    pub noise_quantile: f32,
    /// Over-subtraction: this many times the noise power is taken from each bin.
    pub over_subtraction: f32,
    /// Least gain of a bin (the spectral floor), so that no bin is emptied (that would leave
    /// "musical" tones the acoustic model takes for phones).
    pub floor: f32,
    /// Subtract only when the noise is within this many dB of the loudest frame: quieter noise
    /// costs the recogniser little, and in clean audio with little silence the quietest frames
    /// are quiet speech, which must not be taken out.
    pub gate_db: f32,
    /// Leave the audio as it is when no frame stands this many dB above the noise estimate:
    /// steady noise alone has nothing to clean, and cleaning it leaves word-like remnants.
    pub speech_db: f32,
    /// How each bin's gain is chosen from the noise estimate.
    pub method: DenoiseMethod,
    /// With [`DenoiseMethod::Wiener`]: weight of the previous frame's clean speech in the a
    /// priori SNR (the decision-directed estimate; near 1 keeps the gain smooth over time,
    /// which is what avoids musical noise).
    pub smoothing: f32,
}

/// The gain rule of the suppression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DenoiseMethod {
    /// Power spectral subtraction: gain `sqrt(1 - over_subtraction * noise / power)`.
    Subtraction,
    /// Wiener gain `xi / (1 + xi)` with the a priori SNR `xi` estimated decision-directed
    /// (Ephraim and Malah): gains follow the speech smoothly instead of each frame's noise draw.
    Wiener,
}

impl Default for DenoiseConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            window_ms: 32,
            noise_quantile: 0.2,
            over_subtraction: 1.0,
            floor: 0.1,
            gate_db: 25.0,
            speech_db: 6.0,
            method: DenoiseMethod::Wiener,
            smoothing: 0.98,
        }
    }
}

impl std::fmt::Display for DenoiseMethod {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            DenoiseMethod::Subtraction => "subtraction",
            DenoiseMethod::Wiener => "wiener",
        })
    }
}

impl std::str::FromStr for DenoiseMethod {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "subtraction" => Ok(DenoiseMethod::Subtraction),
            "wiener" => Ok(DenoiseMethod::Wiener),
            _ => Err(format!("denoise method {s:?}: write subtraction or wiener")),
        }
    }
}

impl DenoiseConfig {
    pub fn validate(&self) -> Result<(), String> {
        if !(8..=128).contains(&self.window_ms) {
            return Err(format!("denoise.window_ms {} is not in 8..=128", self.window_ms));
        }
        if !(self.noise_quantile > 0.0 && self.noise_quantile <= 1.0) {
            return Err(format!("denoise.noise_quantile {} is not in (0, 1]", self.noise_quantile));
        }
        if !(self.over_subtraction.is_finite() && self.over_subtraction >= 0.0) {
            return Err(format!("denoise.over_subtraction {} is not a number >= 0", self.over_subtraction));
        }
        if !(0.0..=1.0).contains(&self.floor) {
            return Err(format!("denoise.floor {} is not in [0, 1]", self.floor));
        }
        if !(0.0..1.0).contains(&self.smoothing) {
            return Err(format!("denoise.smoothing {} is not in [0, 1)", self.smoothing));
        }
        if !(self.speech_db.is_finite() && self.speech_db >= 0.0) {
            return Err(format!("denoise.speech_db {} is not a number >= 0", self.speech_db));
        }
        if !(self.gate_db.is_finite() && self.gate_db >= 0.0) {
            return Err(format!("denoise.gate_db {} is not a number >= 0", self.gate_db));
        }
        Ok(())
    }
}

/// In-place radix-2 FFT of `re`/`im` (length a power of two); `inverse` without the 1/n scale.
fn fft(re: &mut [f32], im: &mut [f32], inverse: bool) {
    let n = re.len();
    let mut j = 0;
    for i in 1..n {
        let mut bit = n >> 1;
        while j & bit != 0 {
            j ^= bit;
            bit >>= 1;
        }
        j |= bit;
        if i < j {
            re.swap(i, j);
            im.swap(i, j);
        }
    }
    let mut len = 2;
    while len <= n {
        let ang = 2.0 * std::f64::consts::PI / len as f64 * if inverse { 1.0 } else { -1.0 };
        let (wr, wi) = (ang.cos() as f32, ang.sin() as f32);
        for start in (0..n).step_by(len) {
            let (mut cr, mut ci) = (1.0f32, 0.0f32);
            for k in 0..len / 2 {
                let (a, b) = (start + k, start + k + len / 2);
                let (tr, ti) = (re[b] * cr - im[b] * ci, re[b] * ci + im[b] * cr);
                re[b] = re[a] - tr;
                im[b] = im[a] - ti;
                re[a] += tr;
                im[a] += ti;
                (cr, ci) = (cr * wr - ci * wi, cr * wi + ci * wr);
            }
        }
        len <<= 1;
    }
}

/// `samples` (at `rate` Hz) with the stationary noise taken out; as is when disabled or too
/// short for two windows.
pub fn denoise(samples: &[i16], rate: u32, cfg: &DenoiseConfig) -> Vec<i16> {
    let n = ((rate as usize * cfg.window_ms as usize) / 1000).max(16).next_power_of_two();
    let hop = n / 2;
    if !cfg.enabled || samples.len() < 2 * n {
        return samples.to_vec();
    }
    // Periodic Hann: its copies half a window apart sum to one, so a gain of one everywhere
    // gives the input back.
    let window: Vec<f32> = (0..n).map(|i| (0.5 - 0.5 * (2.0 * std::f64::consts::PI * i as f64 / n as f64).cos()) as f32).collect();
    let padded: Vec<f32> = std::iter::repeat_n(0.0, hop).chain(samples.iter().map(|&s| f32::from(s))).chain(std::iter::repeat_n(0.0, n)).collect();
    let frames = (padded.len() - n) / hop + 1;
    let bins = n / 2 + 1;
    let mut spectra: Vec<(Vec<f32>, Vec<f32>)> = Vec::with_capacity(frames);
    for f in 0..frames {
        let mut re: Vec<f32> = padded[f * hop..f * hop + n].iter().zip(&window).map(|(x, w)| x * w).collect();
        let mut im = vec![0.0f32; n];
        fft(&mut re, &mut im, false);
        spectra.push((re, im));
    }
    // Noise power per bin: its mean over the quietest frames (by their whole power, so that the
    // choice does not favour each bin's own low draws and the estimate stays unbiased).
    let power = |re: &[f32], im: &[f32], k: usize| re[k] * re[k] + im[k] * im[k];
    let keep = ((frames as f32 * cfg.noise_quantile).ceil() as usize).clamp(1, frames);
    let mut order: Vec<(f32, usize)> = spectra.iter().enumerate().map(|(f, (re, im))| ((0..bins).map(|k| power(re, im, k)).sum(), f)).collect();
    order.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut noise = vec![0.0f32; bins];
    for &(_, f) in &order[..keep] {
        let (re, im) = &spectra[f];
        for (k, nk) in noise.iter_mut().enumerate() {
            *nk += power(re, im, k) / keep as f32;
        }
    }
    let loudest = order.last().map_or(0.0, |o| o.0);
    let noise_total: f32 = noise.iter().sum();
    let noise_db = if noise_total > 0.0 { 10.0 * (noise_total / loudest).log10() } else { f32::NEG_INFINITY };
    if noise_db <= -cfg.gate_db || noise_db > -cfg.speech_db {
        return samples.to_vec();
    }
    let mut out = vec![0.0f32; padded.len()];
    // Wiener: the previous frame's clean-speech power over the noise, per bin.
    let mut clean_prev = vec![0.0f32; bins];
    for (f, (re, im)) in spectra.iter_mut().enumerate() {
        // Bin k's mirror n - k lies above the bins read, so scaling in place is safe.
        for k in 0..bins {
            let p = power(re, im, k);
            let g = match cfg.method {
                DenoiseMethod::Subtraction if p > 0.0 => (1.0 - cfg.over_subtraction * noise[k] / p).max(cfg.floor * cfg.floor).sqrt(),
                DenoiseMethod::Subtraction => cfg.floor,
                DenoiseMethod::Wiener => {
                    let post = p / (cfg.over_subtraction * noise[k]).max(f32::MIN_POSITIVE);
                    let ml = (post - 1.0).max(0.0);
                    let prior = if f == 0 { ml } else { cfg.smoothing * clean_prev[k] + (1.0 - cfg.smoothing) * ml };
                    let g = (prior / (1.0 + prior)).max(cfg.floor);
                    clean_prev[k] = g * g * post;
                    g
                }
            };
            re[k] *= g;
            im[k] *= g;
            if k > 0 && k < n - k {
                re[n - k] *= g;
                im[n - k] *= g;
            }
        }
        fft(re, im, true);
        for (i, v) in re.iter().enumerate() {
            out[f * hop + i] += v / n as f32;
        }
    }
    out[hop..hop + samples.len()].iter().map(|v| v.round().clamp(-32768.0, 32767.0) as i16).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tone(n: usize, hz: f64, amp: f64, rate: f64) -> Vec<f64> {
        (0..n).map(|i| amp * (2.0 * std::f64::consts::PI * hz * i as f64 / rate).sin()).collect()
    }

    /// Seeded uniform noise in [-1, 1) (xorshift64).
    fn uniform_noise(mut state: u64) -> impl FnMut() -> f64 {
        move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        }
    }

    fn power(x: &[f64]) -> f64 {
        x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64
    }

    #[test]
    fn the_transform_gives_the_input_back_when_nothing_is_taken() {
        let x: Vec<i16> = tone(4000, 440.0, 8000.0, 16000.0).iter().map(|v| *v as i16).collect();
        let cfg = DenoiseConfig { enabled: true, over_subtraction: 0.0, floor: 1.0, ..Default::default() };
        let y = denoise(&x, 16000, &cfg);
        assert_eq!(y.len(), x.len());
        let worst = x.iter().zip(&y).map(|(a, b)| (i32::from(*a) - i32::from(*b)).abs()).max().unwrap_or(0);
        assert!(worst <= 1, "reconstruction off by {worst}");
    }

    #[test]
    fn steady_hum_and_hiss_go_and_a_burst_of_speech_band_stays() {
        // 1.5 s: hum at 100 Hz and seeded white noise throughout, a 700 Hz burst in the middle.
        let rate = 16000.0;
        let n = 24000;
        let mut noise = uniform_noise(0x2545_f491_4f6c_dd1d);
        let hum = tone(n, 100.0, 1500.0, rate);
        let burst: Vec<f64> = tone(n, 700.0, 4000.0, rate).iter().enumerate().map(|(i, v)| if (9000..15000).contains(&i) { *v } else { 0.0 }).collect();
        let bg: Vec<f64> = (0..n).map(|i| hum[i] + 1500.0 * noise()).collect();
        let x: Vec<i16> = (0..n).map(|i| (bg[i] + burst[i]) as i16).collect();
        // The shipped Wiener gain, spectral subtraction as first shipped, and a harder one.
        let wiener = DenoiseConfig { enabled: true, ..Default::default() };
        let gentle = DenoiseConfig { method: DenoiseMethod::Subtraction, floor: 0.3, ..wiener.clone() };
        let hard = DenoiseConfig { over_subtraction: 2.0, floor: 0.1, ..gentle.clone() };
        for (cfg, least_db) in [(wiener, 10.0), (gentle, 5.0), (hard, 10.0)] {
            let y: Vec<f64> = denoise(&x, 16000, &cfg).iter().map(|&v| f64::from(v)).collect();
            let (quiet, loud) = (0..8000, 10000..14000);
            let (before, after) = (power(&bg[quiet.clone()]), power(&y[quiet]));
            let db = 10.0 * (before / after).log10();
            assert!(db >= least_db, "{cfg:?}: noise down {db:.1} dB only");
            let kept = power(&y[loud.clone()]) / power(&burst[loud]);
            assert!((0.7..1.3).contains(&kept), "{cfg:?}: the burst kept {kept:.2} of its power");
        }
    }

    #[test]
    fn off_short_or_silent_audio_passes_unchanged() {
        let x: Vec<i16> = (0..300).map(|i| (i * 7 % 100) as i16).collect();
        let on = DenoiseConfig { enabled: true, ..Default::default() };
        assert_eq!(denoise(&x, 16000, &on), x, "shorter than two windows");
        let long: Vec<i16> = (0..5000).map(|i| (i * 7 % 100) as i16).collect();
        assert_eq!(denoise(&long, 16000, &DenoiseConfig { enabled: false, ..Default::default() }), long, "off");
        assert_eq!(denoise(&vec![0; 5000], 16000, &on), vec![0; 5000]);
        // Noise 40 dB under the words is left alone (the gate), however it is spread.
        let clean: Vec<i16> = (0..8000).map(|i| if (2000..6000).contains(&i) { ((i as f64 * 0.3).sin() * 10000.0) as i16 } else { (i * 37 % 200) as i16 - 100 }).collect();
        assert_eq!(denoise(&clean, 16000, &on), clean, "quiet noise passes the gate unchanged");
        assert_ne!(denoise(&clean, 16000, &DenoiseConfig { gate_db: 60.0, ..on.clone() }), clean, "a wider gate subtracts it");
        assert!(DenoiseConfig { gate_db: -1.0, ..Default::default() }.validate().is_err());
        assert!(DenoiseConfig { noise_quantile: 0.0, ..Default::default() }.validate().is_err());
        assert!(DenoiseConfig { floor: f32::NAN, ..Default::default() }.validate().is_err());
        assert!(DenoiseConfig { smoothing: 1.0, ..Default::default() }.validate().is_err());
        assert!(DenoiseConfig { speech_db: f32::NAN, ..Default::default() }.validate().is_err());
        // Steady noise with nothing standing out of it is passed on as it is.
        let mut noise = uniform_noise(0x9e37_79b9_7f4a_7c15);
        let hiss: Vec<i16> = (0..24_000).map(|_| (3000.0 * noise()) as i16).collect();
        assert_eq!(denoise(&hiss, 16000, &on), hiss, "noise alone");
        assert!(DenoiseConfig::default().validate().is_ok());
        assert_eq!("wiener".parse::<DenoiseMethod>(), Ok(DenoiseMethod::Wiener));
        assert!("spectral".parse::<DenoiseMethod>().is_err());
    }
}
