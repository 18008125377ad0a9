//! The smoother's parameters: their meaning, units, defaults and the
//! substitutions [`smooth`](super::smooth) makes for bad values.

/// Parameters of [`smooth`](super::smooth) (serde form with defaults for
/// missing fields).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct SmoothParams {
    /// The smallest turning radius the vehicle can fly, metres. `None`
    /// (the default) means no constraint. With `Some(r)`, a turn whose clear
    /// curve is tighter than `r` is reported in
    /// [`SmoothedPath::min_radius_violations`](super::SmoothedPath::min_radius_violations); it is never silently kept as
    /// if it met `r`. Sane range: 0 to a few hundred metres. `Some(0.0)` is
    /// met by every turn; negative or NaN values are treated as `None`.
    pub min_turn_radius_m: Option<f64>,
    /// Target distance between consecutive points of the output polyline
    /// along curves (and along straight parts with `sample_lines`), metres.
    /// Default 1.0; sane range 0.1 to 10. Every curve gets at least two
    /// chords. Zero, negative or non-finite values are replaced by the
    /// default. A spacing that would sample the whole path into more than
    /// [`MAX_POLYLINE_CHORDS`](super::MAX_POLYLINE_CHORDS) chords is
    /// coarsened to fit.
    pub sample_spacing_m: f64,
    /// Also sample straight pieces every `sample_spacing_m`. Off by default:
    /// a straight piece is one segment of the polyline, which is exact, and
    /// intermediate points on it only cost every consumer (the wire, the
    /// clearance and verification passes, a vehicle's waypoint list).
    pub sample_lines: bool,
}

impl Default for SmoothParams {
    fn default() -> Self {
        SmoothParams {
            min_turn_radius_m: None,
            sample_spacing_m: DEFAULT_SAMPLE_SPACING_M,
            sample_lines: false,
        }
    }
}

/// The default [`SmoothParams::sample_spacing_m`], metres.
pub const DEFAULT_SAMPLE_SPACING_M: f64 = 1.0;

/// Why a [`SmoothParams`] is not acceptable, for edges (the service, the
/// command line) that want to reject bad input instead of relying on the
/// substitutions [`smooth`](super::smooth) makes.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SmoothParamsError {
    /// `sample_spacing_m` is zero, negative or not finite.
    #[error("sample_spacing_m must be a finite number > 0, got {0}")]
    BadSpacing(f64),
    /// `min_turn_radius_m` is negative or NaN.
    #[error("min_turn_radius_m must be >= 0, got {0}")]
    BadRadius(f64),
}

impl SmoothParams {
    /// Checks the parameters without substituting anything.
    pub fn validate(&self) -> Result<(), SmoothParamsError> {
        if !(self.sample_spacing_m.is_finite() && self.sample_spacing_m > 0.0) {
            return Err(SmoothParamsError::BadSpacing(self.sample_spacing_m));
        }
        match self.min_turn_radius_m {
            Some(r) if r.is_nan() || r < 0.0 => Err(SmoothParamsError::BadRadius(r)),
            _ => Ok(()),
        }
    }

    pub(super) fn spacing(&self) -> f64 {
        let s = self.sample_spacing_m;
        if s.is_finite() && s > 0.0 {
            s
        } else {
            DEFAULT_SAMPLE_SPACING_M
        }
    }

    pub(super) fn radius(&self) -> Option<f64> {
        self.min_turn_radius_m.filter(|r| *r >= 0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn params_validate_and_fall_back() {
        assert_eq!(SmoothParams::default().validate(), Ok(()));
        let bad = SmoothParams { sample_spacing_m: 0.0, ..SmoothParams::default() };
        assert_eq!(bad.validate(), Err(SmoothParamsError::BadSpacing(0.0)));
        assert_eq!(bad.spacing(), DEFAULT_SAMPLE_SPACING_M);
        let bad = SmoothParams { min_turn_radius_m: Some(-1.0), ..SmoothParams::default() };
        assert_eq!(bad.validate(), Err(SmoothParamsError::BadRadius(-1.0)));
        assert_eq!(bad.radius(), None);
        assert!(SmoothParams { min_turn_radius_m: Some(f64::NAN), ..SmoothParams::default() }
            .validate()
            .is_err());
    }
}
