//! Checks applied to every decoded message before it reaches actor logic.

use nalgebra::{Isometry3, Point3, Vector3};

/// Why a decoded message was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid {field}: {reason}")]
pub struct ValidationError {
    /// Dotted path of the offending field, e.g. `detections[3].score`.
    pub field: String,
    /// What is wrong with it.
    pub reason: String,
}

impl ValidationError {
    /// Builds an error for `field`.
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self { field: field.into(), reason: reason.into() }
    }

    /// Prefixes the field path, e.g. `score` becomes `detections[3].score`.
    pub fn within(mut self, parent: impl std::fmt::Display) -> Self {
        self.field = format!("{parent}.{}", self.field);
        self
    }
}

/// Semantic checks that the type system cannot express: finite numbers, consistent sizes,
/// sane text.
pub trait Validate {
    /// `Ok` when the value may be handed to actor logic.
    fn validate(&self) -> Result<(), ValidationError>;
}

/// Longest class label accepted, in characters.
pub const MAX_LABEL_LEN: usize = 48;
/// Longest free text (utterances, speech) accepted, in characters.
pub const MAX_TEXT_LEN: usize = 1024;
/// Longest actor or sender name accepted.
pub const MAX_NAME_LEN: usize = 64;

/// A finite number.
pub fn check_finite(field: &str, v: f64) -> Result<(), ValidationError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(ValidationError::new(field, format!("{v} is not finite")))
    }
}

/// A finite number within `[lo, hi]`.
pub fn check_range(field: &str, v: f64, lo: f64, hi: f64) -> Result<(), ValidationError> {
    check_finite(field, v)?;
    if (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(ValidationError::new(field, format!("{v} is outside [{lo}, {hi}]")))
    }
}

/// A point with finite coordinates.
pub fn check_point(field: &str, p: &Point3<f64>) -> Result<(), ValidationError> {
    check_vector(field, &p.coords)
}

/// A vector with finite components.
pub fn check_vector(field: &str, v: &Vector3<f64>) -> Result<(), ValidationError> {
    if v.iter().all(|c| c.is_finite()) {
        Ok(())
    } else {
        Err(ValidationError::new(field, format!("({}, {}, {}) has a non-finite component", v.x, v.y, v.z)))
    }
}

/// A rigid transform with a finite translation and a unit quaternion.
pub fn check_pose(field: &str, pose: &Isometry3<f64>) -> Result<(), ValidationError> {
    check_vector(&format!("{field}.translation"), &pose.translation.vector)?;
    let q = pose.rotation.quaternion();
    if !q.coords.iter().all(|c| c.is_finite()) {
        return Err(ValidationError::new(format!("{field}.rotation"), "non-finite quaternion"));
    }
    let n = q.norm();
    if (n - 1.0).abs() > 1e-3 {
        return Err(ValidationError::new(format!("{field}.rotation"), format!("quaternion norm {n} is not 1")));
    }
    Ok(())
}

/// A class label: 1..=48 characters of lowercase letters, digits, single spaces, `'` and `-`,
/// starting with a letter; e.g. `cell phone`, `rubik's cube`.
pub fn check_label(field: &str, label: &str) -> Result<(), ValidationError> {
    let n = label.chars().count();
    if n == 0 || n > MAX_LABEL_LEN {
        return Err(ValidationError::new(field, format!("label length {n} is not in 1..={MAX_LABEL_LEN}")));
    }
    if !label.starts_with(|c: char| c.is_ascii_lowercase()) {
        return Err(ValidationError::new(field, format!("label {label:?} must start with a lowercase letter")));
    }
    if label.ends_with(' ') || label.contains("  ") {
        return Err(ValidationError::new(field, format!("label {label:?} has stray spaces")));
    }
    if let Some(c) = label.chars().find(|c| !(c.is_ascii_lowercase() || c.is_ascii_digit() || matches!(c, ' ' | '\'' | '-'))) {
        return Err(ValidationError::new(field, format!("label {label:?} contains {c:?}")));
    }
    Ok(())
}

/// An actor or sender name: 1..=64 characters of ASCII letters, digits, `_`, `-`, `.`.
pub fn check_name(field: &str, name: &str) -> Result<(), ValidationError> {
    if name.is_empty() || name.len() > MAX_NAME_LEN {
        return Err(ValidationError::new(field, format!("name length {} is not in 1..={MAX_NAME_LEN}", name.len())));
    }
    if let Some(c) = name.chars().find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '.'))) {
        return Err(ValidationError::new(field, format!("name {name:?} contains {c:?}")));
    }
    Ok(())
}

/// Free text (an utterance, a sentence to say): at most 1024 characters, no control characters.
pub fn check_text(field: &str, text: &str) -> Result<(), ValidationError> {
    let n = text.chars().count();
    if n > MAX_TEXT_LEN {
        return Err(ValidationError::new(field, format!("text length {n} exceeds {MAX_TEXT_LEN}")));
    }
    if text.chars().any(|c| c.is_control() && c != '\n' && c != '\t') {
        return Err(ValidationError::new(field, "text contains control characters"));
    }
    Ok(())
}

/// `text` made to pass [`check_text`]: control characters become spaces, and a text longer
/// than `MAX_TEXT_LEN` characters is cut and ends in "..." (an error reason that must travel,
/// whatever it contains; every actor's reasons go through it).
pub fn fit_text(text: &str) -> String {
    let clean = |c: char| if c.is_control() && c != '\n' && c != '\t' { ' ' } else { c };
    if text.chars().count() <= MAX_TEXT_LEN {
        return text.chars().map(clean).collect();
    }
    text.chars().take(MAX_TEXT_LEN - 3).map(clean).chain("...".chars()).collect()
}

/// Validates every element of a slice, naming the failing index.
pub fn check_each<T: Validate>(field: &str, items: &[T]) -> Result<(), ValidationError> {
    for (i, item) in items.iter().enumerate() {
        item.validate().map_err(|e| e.within(format!("{field}[{i}]")))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels() {
        for ok in ["multimeter", "cell phone", "rubik's cube", "t-shirt", "item2"] {
            assert!(check_label("l", ok).is_ok(), "{ok}");
        }
        for bad in ["", "Cup", " cup", "cup ", "cell  phone", "cup!", "2cup", "a\u{e9}", &"x".repeat(49)] {
            assert!(check_label("l", bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn numbers_and_poses() {
        assert!(check_finite("x", f64::NAN).is_err());
        assert!(check_range("x", 2.0, 0.0, 1.0).is_err());
        assert!(check_point("p", &Point3::new(0.0, f64::INFINITY, 0.0)).is_err());
        assert!(check_pose("p", &Isometry3::identity()).is_ok());
        let mut bad = Isometry3::<f64>::identity();
        bad.rotation = nalgebra::Unit::new_unchecked(nalgebra::Quaternion::new(2.0, 0.0, 0.0, 0.0));
        assert!(check_pose("p", &bad).is_err());
    }

    #[test]
    fn names_and_text() {
        assert!(check_name("s", "wam").is_ok());
        assert!(check_name("s", "sim-person.1").is_ok());
        assert!(check_name("s", "").is_err());
        assert!(check_name("s", "a/b").is_err());
        assert!(check_text("t", "bring me the multimeter").is_ok());
        assert!(check_text("t", "bell\u{7}").is_err());
        assert!(check_text("t", &fit_text("bell\u{7}\r")).is_ok());
        assert!(check_text("t", &fit_text(&"x".repeat(5000))).is_ok());
        assert!(fit_text(&"x".repeat(5000)).ends_with("...") && fit_text("short\r").ends_with("short "));
        assert_eq!(fit_text(&"y".repeat(MAX_TEXT_LEN)), "y".repeat(MAX_TEXT_LEN), "a text that fits is kept whole");
    }
}
