//! The map families of the paper's experiments and the parameters that
//! decide a layout (the module docs of [`super`] list each family's).

use super::MAX_ATTEMPTS;
use std::fmt;
use std::str::FromStr;

/// A map family of the paper's experiments (section 5.1). The module docs
/// list each family's parameters.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Family {
    /// 500 x 500 m, moderate clutter (20-30 % coverage), margin 5 m.
    Short,
    /// 1000 x 1000 m, moderate clutter (20-30 % coverage), margin 5 m.
    Large,
    /// 500 x 500 m, about 10 % coverage, margin 5 m.
    Sparse,
    /// 500 x 500 m, more than 60 % coverage with overlapping obstacles, margin 2 m.
    Dense,
    /// 1000 x 1000 m, more than 60 % coverage with overlapping obstacles, margin
    /// 2 m: the paper's dense clutter at the large map's size (like
    /// `examples/maps/dense_b.json`).
    DenseLarge,
}

impl Family {
    pub const ALL: [Family; 5] =
        [Family::Short, Family::Large, Family::Sparse, Family::Dense, Family::DenseLarge];

    /// The lower-case name used on the command line and in map names.
    pub fn name(self) -> &'static str {
        match self {
            Family::Short => "short",
            Family::Large => "large",
            Family::Sparse => "sparse",
            Family::Dense => "dense",
            Family::DenseLarge => "dense-large",
        }
    }

    pub(super) fn params(self) -> Params {
        let moderate = Amount::Coverage { lo: 0.20, hi: 0.30, cap: 0.32 };
        match self {
            Family::Short => Params::family(500.0, 5.0, (10.0, 50.0), moderate, false),
            Family::Large => Params::family(1000.0, 5.0, (20.0, 100.0), moderate, false),
            Family::Sparse => Params::family(
                500.0,
                5.0,
                (10.0, 50.0),
                Amount::Coverage { lo: 0.09, hi: 0.105, cap: 0.11 },
                false,
            ),
            Family::Dense => {
                let amount = Amount::Coverage { lo: 0.61, hi: 0.64, cap: 0.66 };
                Params::family(500.0, 2.0, (10.0, 500.0 / 12.0), amount, true)
            }
            Family::DenseLarge => {
                let amount = Amount::Coverage { lo: 0.61, hi: 0.64, cap: 0.66 };
                Params::family(1000.0, 2.0, (20.0, 1000.0 / 12.0), amount, true)
            }
        }
    }

    /// Separates the random streams of the families, so that `short` and
    /// `sparse` with the same seed are unrelated maps.
    pub(super) fn stream_tag(self) -> u64 {
        match self {
            Family::Short => 1,
            Family::Large => 2,
            Family::Sparse => 3,
            Family::Dense => 4,
            Family::DenseLarge => 5,
        }
    }
}

impl fmt::Display for Family {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A family name that is not one of [`Family::ALL`]'s.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown map family {0:?} (expected one of {names})", names = Family::ALL.map(Family::name).join(", "))]
pub struct UnknownFamily(pub String);

impl FromStr for Family {
    type Err = UnknownFamily;

    fn from_str(s: &str) -> Result<Family, UnknownFamily> {
        Family::ALL.into_iter().find(|f| f.name() == s).ok_or_else(|| UnknownFamily(s.to_string()))
    }
}
/// Everything that decides a layout.
#[derive(Debug, Clone)]
pub(super) struct Params {
    /// Side of the square bounds, metres; the bounds start at the origin.
    pub(super) size_m: f64,
    /// The map's safety margin `r_safe`, metres.
    pub(super) margin_m: f64,
    /// Range of both semi-axes, metres.
    pub(super) semi_axis_m: (f64, f64),
    /// Either a coverage range to land in or an exact obstacle count.
    pub(super) amount: Amount,
    /// Whether obstacles may overlap (else their inflated ellipses are disjoint).
    pub(super) overlap: bool,
    /// Free ring around start and goal beyond the inflated obstacles, metres.
    pub(super) clearance_m: f64,
    /// Where start and goal are drawn, as fractions of the side.
    pub(super) start_frac: (f64, f64),
    pub(super) goal_frac: (f64, f64),
    /// Cells per side of the coverage and certificate rasters.
    pub(super) raster_cells: usize,
    /// Whether every obstacle must keep a way from start to goal open (else
    /// the certificate is only searched for at the end).
    pub(super) keep_connected: bool,
    pub(super) max_attempts: u64,
}

#[derive(Debug, Clone, Copy)]
pub(super) enum Amount {
    /// Stop at a target drawn from `[lo, hi]`; never exceed `cap`. The gap
    /// between `hi` and `cap` leaves the last obstacle room to fit.
    Coverage {
        lo: f64,
        hi: f64,
        cap: f64,
    },
    Count(usize),
}

impl Params {
    pub(super) fn family(
        size_m: f64,
        margin_m: f64,
        semi_axis_m: (f64, f64),
        amount: Amount,
        overlap: bool,
    ) -> Params {
        Params {
            size_m,
            margin_m,
            semi_axis_m,
            amount,
            overlap,
            clearance_m: 0.01 * size_m,
            start_frac: (0.04, 0.10),
            goal_frac: (0.90, 0.98),
            // 1.25 m cells on 500 m: fine enough that the certificate passes
            // the narrow gaps of dense maps with a 2 m margin.
            raster_cells: 400,
            keep_connected: true,
            max_attempts: MAX_ATTEMPTS,
        }
    }

    pub(super) fn scaling(n_obstacles: usize, size_m: f64) -> Params {
        Params {
            size_m,
            margin_m: 5.0,
            semi_axis_m: (10.0, 50.0),
            amount: Amount::Count(n_obstacles),
            overlap: false,
            clearance_m: 10.0,
            start_frac: (0.01, 0.01),
            goal_frac: (0.99, 0.99),
            raster_cells: ((size_m / 2.5).ceil() as usize).clamp(400, 2000),
            // Separated obstacles seldom close a way, and one search per
            // cut on a 2000 x 2000 raster would cost more than the map.
            keep_connected: false,
            max_attempts: 8,
        }
    }
}
