//! Negative sampling. Eq. (2): P_draw(C_i) = P(pred(X_new) = C_i), estimated as the share of
//! the new positives the current head assigns to class i, floored so every class of the bank
//! can be drawn; and uniform sampling over the bank's classes, to compare.

use rand::seq::SliceRandom;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::config::SamplerKind;

/// P_draw over `classes` (head rows that have bank samples), from the rows the current head
/// predicts for the positives. Predictions outside `classes` are dropped; `floor` is applied
/// before renormalising. Uniform when nothing is left.
pub fn confusion_draw(predicted: &[usize], classes: &[usize], floor: f64) -> Vec<f64> {
    let mut p: Vec<f64> = classes.iter().map(|c| predicted.iter().filter(|r| *r == c).count() as f64).collect();
    let total: f64 = p.iter().sum();
    if total <= 0.0 {
        return uniform_draw(classes.len());
    }
    p.iter_mut().for_each(|v| *v = (*v / total).max(floor));
    let s: f64 = p.iter().sum();
    p.iter_mut().for_each(|v| *v /= s);
    p
}

/// Equal P_draw for each of `n` classes.
pub fn uniform_draw(n: usize) -> Vec<f64> {
    vec![1.0 / n.max(1) as f64; n]
}

/// P_draw by `kind`.
pub fn draw_probabilities(kind: SamplerKind, predicted: &[usize], classes: &[usize], floor: f64) -> Vec<f64> {
    match kind {
        SamplerKind::Confusion => confusion_draw(predicted, classes, floor),
        SamplerKind::Uniform => uniform_draw(classes.len()),
    }
}

/// Draws `n` class indices (into `probs`) independently with probabilities `probs`.
pub fn draw_classes(probs: &[f64], n: usize, rng: &mut ChaCha8Rng) -> Vec<usize> {
    let mut cdf = Vec::with_capacity(probs.len());
    let mut acc = 0.0;
    for p in probs {
        acc += p;
        cdf.push(acc);
    }
    (0..n)
        .map(|_| {
            let u = rng.gen::<f64>() * acc;
            cdf.iter().position(|c| u < *c).unwrap_or(probs.len().saturating_sub(1))
        })
        .collect()
}

/// Picks samples for the drawn classes: `counts[k]` samples of class k out of `sizes[k]`,
/// without replacement until the class is exhausted, then again from a fresh shuffle.
/// Returns (class index, sample index) pairs.
pub fn pick_samples(counts: &[usize], sizes: &[usize], rng: &mut ChaCha8Rng) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for (k, (&c, &size)) in counts.iter().zip(sizes).enumerate() {
        if size == 0 {
            continue;
        }
        let mut idx: Vec<usize> = Vec::new();
        for _ in 0..c {
            if idx.is_empty() {
                idx = (0..size).collect();
                idx.shuffle(rng);
            }
            if let Some(i) = idx.pop() {
                out.push((k, i));
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn draw_frequencies_follow_p_draw_on_a_constructed_confusion() {
        // 100 positives: 60 predicted as row 3, 30 as row 5, 10 as row 1, none as rows 2, 4.
        let mut predicted = vec![3; 60];
        predicted.extend(vec![5; 30]);
        predicted.extend(vec![1; 10]);
        let classes = [1, 2, 3, 4, 5];
        let floor = 0.02;
        let p = confusion_draw(&predicted, &classes, floor);
        let s = 1.0 + 2.0 * floor;
        let want = [0.1 / s, floor / s, 0.6 / s, floor / s, 0.3 / s];
        for (a, b) in p.iter().zip(want) {
            assert!((a - b).abs() < 1e-12, "{p:?}");
        }
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let n = 200_000;
        let draws = draw_classes(&p, n, &mut rng);
        for (k, pk) in p.iter().enumerate() {
            let f = draws.iter().filter(|d| **d == k).count() as f64 / n as f64;
            let sd = (pk * (1.0 - pk) / n as f64).sqrt();
            assert!((f - pk).abs() < 5.0 * sd, "class {k}: frequency {f}, P_draw {pk}");
        }
        // Every class is drawn thanks to the floor.
        assert!((0..5).all(|k| draws.contains(&k)));
    }

    #[test]
    fn uniform_and_degenerate_cases() {
        assert_eq!(uniform_draw(4), vec![0.25; 4]);
        assert_eq!(confusion_draw(&[7, 7], &[1, 2], 0.01), vec![0.5, 0.5], "predictions outside the bank");
        assert_eq!(draw_probabilities(SamplerKind::Uniform, &[1, 1, 1], &[1, 2], 0.0), vec![0.5, 0.5]);
    }

    #[test]
    fn picks_without_replacement_until_exhausted() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let picks = pick_samples(&[3, 5, 2], &[3, 2, 0], &mut rng);
        let mut first: Vec<usize> = picks.iter().filter(|p| p.0 == 0).map(|p| p.1).collect();
        first.sort();
        assert_eq!(first, vec![0, 1, 2]);
        assert_eq!(picks.iter().filter(|p| p.0 == 1).count(), 5);
        assert!(picks.iter().all(|p| p.0 != 2), "empty classes give nothing");
    }
}
