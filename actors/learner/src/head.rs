//! The incremental head: append a column theta_{n+1} (a row of `HeadWeights`) initialised
//! N(0, 0.01), and train that one row one-vs-all with SGD on frozen fc7 features. Every other
//! row is copied bit for bit.
//!
//! The one-vs-all loss is the logistic loss of p(new | x) = sigmoid(z_new - logsumexp(z_rest)),
//! the new class's probability under the softmax the detector applies over all rows, so the
//! trained row is calibrated against the frozen ones (gradients reach the trained row only).

use hri_models::HeadWeights;
use rand::seq::SliceRandom;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::config::SgdConfig;
use crate::error::LearnerError;
use crate::fsio::Features;

/// Standard deviation of a new row's initial weights (the paper's N(0, 0.01)).
pub const INIT_STD: f32 = 0.01;

/// Dot product in eight independent lanes, so that it vectorises (a single running sum is
/// kept in order by the compiler and does not); the same order every call, so deterministic.
pub fn dot(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut lanes = [0.0f32; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f32 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            lanes[k] += x[k] * y[k];
        }
    }
    lanes.iter().sum::<f32>() + tail
}

/// Logits of every row for feature vector `x`.
pub fn logits(head: &HeadWeights, x: &[f32]) -> Vec<f32> {
    (0..head.rows)
        .map(|r| {
            let w = &head.weight[r * head.cols..(r + 1) * head.cols];
            dot(w, x) + head.bias[r]
        })
        .collect()
}

/// The object class (row >= 1) with the highest logit: the top-1 recognition of a box.
pub fn predict(head: &HeadWeights, x: &[f32]) -> usize {
    let l = logits(head, x);
    let mut best = 1;
    for r in 2..head.rows {
        if l[r] > l[best] {
            best = r;
        }
    }
    best
}

/// A copy of `head` with a new row appended, weights N(0, INIT_STD), bias 0.
pub fn append_row(head: &HeadWeights, rng: &mut ChaCha8Rng) -> Result<HeadWeights, LearnerError> {
    let mut out = head.clone();
    let w: Vec<f32> = (0..head.cols).map(|_| normal(rng) * INIT_STD).collect();
    out.append_class(&w, 0.0)?;
    Ok(out)
}

fn normal(rng: &mut ChaCha8Rng) -> f32 {
    let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
    let u2: f64 = rng.gen();
    ((-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()) as f32
}

fn log_sum_exp_except(l: &[f32], skip: usize) -> f32 {
    let m = l.iter().enumerate().filter(|(i, _)| *i != skip).map(|(_, v)| *v).fold(f32::NEG_INFINITY, f32::max);
    let s: f32 = l.iter().enumerate().filter(|(i, _)| *i != skip).map(|(_, v)| (v - m).exp()).sum();
    m + s.ln()
}

/// How far row `row` is ahead of the best other row for `x` (> 0: `row` wins the argmax).
pub fn margin(head: &HeadWeights, row: usize, x: &[f32]) -> f32 {
    let l = logits(head, x);
    let best_other = l.iter().enumerate().filter(|(i, _)| *i != row).map(|(_, v)| *v).fold(f32::NEG_INFINITY, f32::max);
    l.get(row).copied().unwrap_or(f32::NEG_INFINITY) - best_other
}

/// [`margin`] of row `row` on every row of `f`, in order (in parallel: banks are thousands).
pub fn margins(head: &HeadWeights, row: usize, f: &Features) -> Vec<f32> {
    (0..f.rows()).into_par_iter().map(|i| margin(head, row, f.row(i))).collect()
}

/// Share of the rows of `f` on which row `row` wins.
pub fn win_rate(head: &HeadWeights, row: usize, f: &Features) -> f64 {
    share_won(&margins(head, row, f))
}

/// Share of `margins` above zero (0 when there are none).
fn share_won(margins: &[f32]) -> f64 {
    if margins.is_empty() {
        return 0.0;
    }
    margins.iter().filter(|&&m| m > 0.0).count() as f64 / margins.len() as f64
}

/// The rows of `pools` on which row `row` wins or comes within `within` of winning: the hard
/// negatives a column is trained against again (bootstrapping), so that what it was never
/// drawn against cannot take it over.
pub fn hard_negatives(head: &HeadWeights, row: usize, pools: &[&Features], within: f32) -> Features {
    let mut out = Features::new(head.cols);
    for p in pools {
        for (i, m) in margins(head, row, p).into_iter().enumerate() {
            if m > -within {
                out.push(p.row(i));
            }
        }
    }
    out
}

/// Result of [`calibrate_bias`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// Subtracted from the row's bias.
    pub shift: f32,
    /// Share of the held-out negatives the row won before and after the shift.
    pub fpr_before: f64,
    pub fpr_after: f64,
}

/// Lowers row `row`'s bias until it wins on at most `max_fpr` of `negatives` (samples of
/// other classes and background held out from training), so a new column cannot take over
/// objects it was never shown; the bias is never raised.
pub fn calibrate_bias(head: &mut HeadWeights, row: usize, negatives: &Features, max_fpr: f64) -> Calibration {
    let mut m: Vec<f32> = margins(head, row, negatives);
    let fpr_before = share_won(&m);
    m.retain(|v| v.is_finite());
    if m.is_empty() || row >= head.rows {
        return Calibration { shift: 0.0, fpr_before, fpr_after: fpr_before };
    }
    m.sort_by(|a, b| b.total_cmp(a));
    let allowed = (max_fpr.clamp(0.0, 1.0) * m.len() as f64).floor() as usize;
    let shift = match m.get(allowed) {
        Some(&t) if t > -1e-4 => t + 1e-4 + 1e-4 * t.abs(),
        _ => 0.0,
    };
    head.bias[row] -= shift;
    Calibration { shift, fpr_before, fpr_after: win_rate(head, row, negatives) }
}

/// Shifts row `row`'s bias so that it loses on every one of `scene_negatives` (the other
/// objects in the fixed camera's view where it was taught) by at least `gap`, and, within that
/// and within `max_fpr` of `held_out` for any raise, wins on at least half of `positives` (the
/// pointed object as that camera sees it) by `gap`, or at least wins there; a raise that cannot
/// make it win is not made. A bias at the boundary would show the
/// nearest neighbour at a score of 0.5; the gap keeps it under a detection threshold.
pub fn place_bias(head: &mut HeadWeights, row: usize, positives: &Features, scene_negatives: &Features, held_out: &Features, max_fpr: f64, gap: f32) -> Placement {
    const EPS: f32 = 1e-4;
    let none = Placement { positive: None, negative: None, shift: 0.0, bank_room: f32::INFINITY, won: false };
    if row >= head.rows {
        return none;
    }
    let mut ms: Vec<f32> = margins(head, row, positives);
    ms.retain(|v| v.is_finite());
    ms.sort_by(|a, b| b.total_cmp(a));
    let positive = ms.get(ms.len().div_ceil(2).saturating_sub(1)).copied();
    let negative = margins(head, row, scene_negatives).into_iter().filter(|v| v.is_finite()).reduce(f32::max);
    let mut bank: Vec<f32> = margins(head, row, held_out);
    bank.retain(|v| v.is_finite());
    bank.sort_by(|a, b| b.total_cmp(a));
    let allowed = (max_fpr.clamp(0.0, 1.0) * bank.len() as f64).floor() as usize;
    let bank_room = bank.get(allowed).map_or(f32::INFINITY, |&t| -t - EPS);
    let want = positive.map_or(0.0, |m| (gap - m).max(0.0));
    let keep_off = negative.map_or(f32::INFINITY, |m| -gap - m);
    let hi = if want > 0.0 { keep_off.min(bank_room.max(0.0)) } else { keep_off };
    // A raise that cannot make the object win is not made (it would only add false positives).
    let shift = if want <= hi || positive.is_some_and(|m| m + hi > 0.0) { want.min(hi) } else { keep_off.min(0.0) };
    head.bias[row] += shift;
    Placement { positive, negative, shift, bank_room, won: positive.is_some_and(|m| m + shift > 0.0) }
}

/// What [`place_bias`] found and did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Placement {
    /// Margin on the middle positive and on the highest scene negative, before the shift.
    pub positive: Option<f32>,
    pub negative: Option<f32>,
    /// Added to the bias (negative: lowered).
    pub shift: f32,
    /// Largest raise the held-out bank allowed.
    pub bank_room: f32,
    /// The middle positive is won after the shift.
    pub won: bool,
}

/// Outcome of training one row.
#[derive(Debug, Clone, PartialEq)]
pub struct RowReport {
    /// Balanced one-vs-all loss before and after training.
    pub initial_loss: f32,
    pub final_loss: f32,
    pub steps: usize,
    /// Hard negatives found after the first round (0: no second round).
    pub hard_negatives: usize,
    /// The bias calibration applied after training (zero shift when none was).
    pub calibration: Option<Calibration>,
    /// With a scene: whether the class wins on the object as the fixed camera saw it, losing
    /// on the scene's other objects.
    pub scene_won: Option<bool>,
}

fn softplus(x: f32) -> f32 {
    if x > 20.0 {
        x
    } else {
        x.exp().ln_1p()
    }
}

/// Trains row `row` of `head` one-vs-all: `pos` are the class's samples, `neg` the negatives.
/// Returns the new head (only row `row` differs) and a report; `progress(fraction, loss)` is
/// called after every epoch.
pub fn train_row(
    head: &HeadWeights,
    row: usize,
    pos: &Features,
    neg: &Features,
    sgd: &SgdConfig,
    rng: &mut ChaCha8Rng,
    progress: &mut dyn FnMut(f32, f32),
) -> Result<(HeadWeights, RowReport), LearnerError> {
    if row == 0 || row >= head.rows {
        return Err(LearnerError::Config(format!("row {row} is not an object row of a {}-row head", head.rows)));
    }
    let d = head.cols;
    if pos.dim != d || neg.dim != d {
        return Err(LearnerError::Config(format!("features of {} / {} values for a head of {d} columns", pos.dim, neg.dim)));
    }
    let (np, nn) = (pos.rows(), neg.rows());
    if np == 0 || nn == 0 {
        return Err(LearnerError::rejected(format!("need positives and negatives, have {np} and {nn}")));
    }
    // Samples: (features, label, weight, logsumexp of the frozen rows).
    let mut xs: Vec<(&[f32], f32, f32, f32)> = Vec::with_capacity(np + nn);
    for (f, y, n) in [(pos, 1.0, np), (neg, 0.0, nn)] {
        for i in 0..f.rows() {
            let x = f.row(i);
            let lse = log_sum_exp_except(&logits(head, x), row);
            xs.push((x, y, 0.5 / n as f32, lse));
        }
    }
    let mean_sq: f32 = xs.iter().map(|(x, ..)| x.iter().map(|v| v * v).sum::<f32>()).sum::<f32>() / xs.len() as f32;
    let lr_w = sgd.lr / mean_sq.max(1e-6);
    let lr_b = sgd.lr;
    let mut w: Vec<f32> = head.weight[row * d..(row + 1) * d].to_vec();
    let mut b = head.bias[row];
    let (mut vw, mut vb) = (vec![0.0f32; d], 0.0f32);
    let loss_of = |w: &[f32], b: f32| -> f32 {
        xs.iter()
            .map(|(x, y, wt, lse)| {
                let m = dot(w, x) + b - lse;
                wt * if *y > 0.5 { softplus(-m) } else { softplus(m) }
            })
            .sum()
    };
    let initial_loss = loss_of(&w, b);
    let mut order: Vec<usize> = (0..xs.len()).collect();
    let n = xs.len() as f32;
    let mut steps = 0;

    let mut gw = vec![0.0f32; d];
    for epoch in 0..sgd.epochs {
        order.shuffle(rng);
        // The loss over the epoch's own forward passes (no extra pass over the samples).
        let mut epoch_loss = 0.0f32;
        for batch in order.chunks(sgd.batch) {
            gw.iter_mut().for_each(|g| *g = 0.0);
            let mut gb = 0.0f32;
            let scale = n / batch.len() as f32;
            for &i in batch {
                let (x, y, wt, lse) = xs[i];
                let m = dot(&w, x) + b - lse;
                epoch_loss += wt * if y > 0.5 { softplus(-m) } else { softplus(m) };
                let g = (1.0 / (1.0 + (-m).exp()) - y) * wt * scale;
                for (gk, xk) in gw.iter_mut().zip(x) {
                    *gk += g * xk;
                }
                gb += g;
            }
            for k in 0..d {
                vw[k] = sgd.momentum * vw[k] + gw[k] + sgd.weight_decay * w[k];
                w[k] -= lr_w * vw[k];
            }
            vb = sgd.momentum * vb + gb;
            b -= lr_b * vb;
            steps += 1;
        }
        if !epoch_loss.is_finite() {
            return Err(LearnerError::Diverged(format!("loss {epoch_loss} at epoch {epoch}")));
        }
        progress((epoch + 1) as f32 / sgd.epochs as f32, epoch_loss);
    }
    let loss = loss_of(&w, b);
    if !loss.is_finite() {
        return Err(LearnerError::Diverged(format!("loss {loss} after training")));
    }
    let mut out = head.clone();
    out.weight[row * d..(row + 1) * d].copy_from_slice(&w);
    out.bias[row] = b;
    Ok((out, RowReport { initial_loss, final_loss: loss, steps, hard_negatives: 0, calibration: None, scene_won: None }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn head(rows: usize, cols: usize, rng: &mut ChaCha8Rng) -> HeadWeights {
        HeadWeights {
            rows,
            cols,
            weight: (0..rows * cols).map(|_| normal(rng)).collect(),
            bias: (0..rows).map(|_| normal(rng) * 0.1).collect(),
        }
    }

    fn cluster(center: &[f32], n: usize, rng: &mut ChaCha8Rng) -> Features {
        let mut f = Features::new(center.len());
        for _ in 0..n {
            let row: Vec<f32> = center.iter().map(|c| c + 0.3 * normal(rng)).collect();
            f.push(&row);
        }
        f
    }

    #[test]
    fn dot_equals_the_plain_sum_for_every_tail_length() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for n in [0, 1, 7, 8, 9, 17, 100] {
            let a: Vec<f32> = (0..n).map(|_| normal(&mut rng)).collect();
            let b: Vec<f32> = (0..n).map(|_| normal(&mut rng)).collect();
            let plain: f64 = a.iter().zip(&b).map(|(x, y)| (*x as f64) * (*y as f64)).sum();
            assert!((dot(&a, &b) as f64 - plain).abs() < 1e-4, "n {n}");
        }
    }

    #[test]
    fn appended_row_is_trained_and_every_other_weight_is_bit_identical() -> Result<(), LearnerError> {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let base = head(4, 8, &mut rng);
        let grown = append_row(&base, &mut rng)?;
        assert_eq!(grown.rows, 5);
        assert_eq!(&grown.weight[..base.weight.len()], &base.weight[..]);
        let new_center: Vec<f32> = (0..8).map(|i| if i == 2 { 3.0 } else { 0.0 }).collect();
        let pos = cluster(&new_center, 30, &mut rng);
        let neg = cluster(&[0.0; 8], 90, &mut rng);
        let (trained, rep) = train_row(&grown, 4, &pos, &neg, &SgdConfig::default(), &mut rng, &mut |_, _| {})?;
        assert!(rep.final_loss < rep.initial_loss * 0.5, "{rep:?}");
        for r in 0..4 {
            let (a, b) = (trained.row(r), grown.row(r));
            assert!(a.zip_bits_eq(b), "row {r} changed");
            assert_eq!(trained.bias[r].to_bits(), grown.bias[r].to_bits());
        }
        assert_ne!(trained.row(4), grown.row(4));
        let hits = (0..pos.rows()).filter(|&i| predict(&trained, pos.row(i)) == 4).count();
        assert!(hits >= 27, "{hits}/30 positives recognised");
        Ok(())
    }

    trait BitsEq {
        fn zip_bits_eq(&self, other: Option<&[f32]>) -> bool;
    }
    impl BitsEq for Option<&[f32]> {
        fn zip_bits_eq(&self, other: Option<&[f32]>) -> bool {
            match (self, other) {
                (Some(a), Some(b)) => a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()),
                _ => false,
            }
        }
    }

    #[test]
    fn hard_negatives_are_the_pool_rows_won_or_nearly_won_and_training_on_them_drops_the_wins() -> Result<(), LearnerError> {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut h = append_row(&head(3, 4, &mut rng), &mut rng)?;
        h.weight[3 * 4..4 * 4].copy_from_slice(&[4.0, 0.0, 0.0, 0.0]);
        let (a, b) = (cluster(&[2.0, 0.0, 0.0, 0.0], 40, &mut rng), cluster(&[-2.0, 0.0, 0.0, 0.0], 40, &mut rng));
        let hard = hard_negatives(&h, 3, &[&a, &b], 0.0);
        let won: Vec<&[f32]> = [&a, &b].iter().flat_map(|p| (0..p.rows()).map(|i| p.row(i))).filter(|x| margin(&h, 3, x) > 0.0).collect();
        assert!(!won.is_empty() && hard.rows() == won.len(), "{} hard of {} won", hard.rows(), won.len());
        assert!((0..hard.rows()).all(|i| won.contains(&hard.row(i))));
        let mut lost: Vec<f32> = [&a, &b].iter().flat_map(|p| margins(&h, 3, p)).filter(|m| *m <= 0.0).collect();
        lost.sort_by(|x, y| y.total_cmp(x));
        let within = -lost[lost.len() / 2] + 1e-3;
        let near = hard_negatives(&h, 3, &[&a, &b], within);
        assert_eq!(near.rows(), won.len() + lost.len() / 2 + 1, "a margin adds the nearly won rows, no others");
        // Trained once against a few of `a`, again with every hard one: fewer wins on `a`.
        let pos = cluster(&[0.0, 2.0, 0.0, 0.0], 30, &mut rng);
        let mut few = Features::new(4);
        for i in 0..3 {
            few.push(a.row(i));
        }
        few.extend(&cluster(&[0.0, -2.0, 0.0, 0.0], 30, &mut rng));
        let cfg = SgdConfig::default();
        let (once, _) = train_row(&h, 3, &pos, &few, &cfg, &mut rng, &mut |_, _| {})?;
        let mut more = few.clone();
        more.extend(&hard_negatives(&once, 3, &[&a], 0.0));
        let (twice, _) = train_row(&once, 3, &pos, &more, &cfg, &mut rng, &mut |_, _| {})?;
        assert!(win_rate(&twice, 3, &a) < win_rate(&once, 3, &a), "{} -> {}", win_rate(&once, 3, &a), win_rate(&twice, 3, &a));
        assert!(win_rate(&twice, 3, &pos) > 0.9);
        Ok(())
    }

    #[test]
    fn bad_rows_and_empty_sets_are_errors() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let h = head(3, 4, &mut rng);
        let f = cluster(&[0.0; 4], 3, &mut rng);
        let cfg = SgdConfig::default();
        assert!(train_row(&h, 0, &f, &f, &cfg, &mut rng, &mut |_, _| {}).is_err());
        assert!(train_row(&h, 3, &f, &f, &cfg, &mut rng, &mut |_, _| {}).is_err());
        assert!(train_row(&h, 1, &f, &Features::new(4), &cfg, &mut rng, &mut |_, _| {}).is_err());
        assert!(train_row(&h, 1, &f, &Features::new(5), &cfg, &mut rng, &mut |_, _| {}).is_err());
    }

    #[test]
    fn calibration_caps_the_wins_on_held_out_negatives_and_never_raises_the_bias() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut h = head(4, 6, &mut rng);
        h.bias[3] = 50.0;
        let neg = cluster(&[0.5; 6], 200, &mut rng);
        assert!(win_rate(&h, 3, &neg) > 0.9);
        let c = calibrate_bias(&mut h, 3, &neg, 0.05);
        assert!(c.shift > 0.0 && c.fpr_before > 0.9 && c.fpr_after <= 0.05, "{c:?}");
        assert!((win_rate(&h, 3, &neg) - c.fpr_after).abs() < 1e-12);
        let before = h.bias[3];
        let again = calibrate_bias(&mut h, 3, &neg, 0.5);
        assert_eq!((again.shift, h.bias[3]), (0.0, before));
    }

    #[test]
    fn the_pointed_object_is_won_by_the_gap_only_within_the_scene_and_bank_limits() {
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        let base = head(3, 4, &mut rng);
        let mut h = append_row(&base, &mut rng).expect("row");
        let pos = [1.0, 0.0, 0.0, 0.0];
        let mut positives = Features::new(4);
        positives.push(&[0.2, 0.0, 0.0, 0.0]);
        positives.push(&pos);
        h.weight[3 * 4..4 * 4].copy_from_slice(&[6.0, 0.0, 0.0, 0.0]);
        h.bias[3] = -50.0;
        assert!(margin(&h, 3, &pos) < 0.0);
        let far = cluster(&[0.0, 0.0, 3.0, 0.0], 50, &mut rng);
        let none = Features::new(4);
        let gap = 1.0;
        // Room enough: raised until the better of two positives wins by the gap, no further.
        let mut a = h.clone();
        let p = place_bias(&mut a, 3, &positives, &none, &far, 0.0, gap);
        assert!(p.shift > 0.0 && p.won && (margin(&a, 3, &pos) - gap).abs() < 1e-3 && win_rate(&a, 3, &far) == 0.0, "{p:?}");
        assert!(margin(&a, 3, &[0.2, 0.0, 0.0, 0.0]) < 0.0, "raised to win on one of two positives only");
        let again = place_bias(&mut a, 3, &positives, &none, &far, 0.0, gap);
        assert_eq!(again.shift, 0.0, "a won object is left as it is");
        // A scene negative just like the object: no raise (it could not win the object); one
        // that wins is lowered to lose by the gap.
        let mut twin = Features::new(4);
        twin.push(&pos);
        let mut b = h.clone();
        let p = place_bias(&mut b, 3, &positives, &twin, &far, 1.0, gap);
        assert!(p.shift == 0.0 && !p.won && b.bias[3] == h.bias[3], "{p:?}");
        let mut won = a.clone();
        let p = place_bias(&mut won, 3, &none, &twin, &far, 0.0, gap);
        assert!(p.shift < 0.0 && (margin(&won, 3, &pos) + gap).abs() < 1e-3, "{p:?}");
        // A scene negative between the two: the object wins only as far as the gap below it allows.
        let mut near = Features::new(4);
        near.push(&[0.3, 0.0, 0.0, 0.0]);
        let mut c = h.clone();
        let p = place_bias(&mut c, 3, &positives, &near, &far, 0.0, gap);
        assert!(margin(&c, 3, near.row(0)) <= -gap + 1e-3 && p.won, "{p:?}");
        // Bank samples like the object: a raise only up to max_fpr of them.
        let mut bank = far.clone();
        for _ in 0..10 {
            bank.push(&pos);
        }
        let mut d = h.clone();
        assert!(!place_bias(&mut d, 3, &positives, &none, &bank, 0.05, gap).won, "10 of 60 is over 5%");
        let mut e = h.clone();
        assert!(place_bias(&mut e, 3, &positives, &none, &bank, 0.2, gap).won, "10 of 60 is under 20%");
    }
}
