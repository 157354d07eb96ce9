//! Typed parameters of every stage, with the paper's defaults (Tables 3–5) and the few values
//! that only the authors' implementation fixes (each one says so).
//!
//! Every parameter struct is `#[non_exhaustive]`, so that a field added later is not a breaking
//! change: outside this crate, build one from `Default` and set its fields
//! (`let mut p = EstimateParams::default(); p.model = ModelKind::Polynomial;`).

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::model::ModelKind;

/// Stage 1, edge detection with Canny (§2.1, Alg. 2, Table 3).
///
/// `#[non_exhaustive]`: outside this crate, build it from [`Default`] and set fields.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
#[non_exhaustive]
pub struct EdgeParams {
    /// Standard deviation of the Gaussian, in pixels. Default 2.0 (Table 3).
    pub gaussian_sigma_px: f64,
    /// Low Canny threshold as a percentile of the gradient norm, in (0, 1). Default 0.7 (Table 3).
    pub canny_low: f64,
    /// High Canny threshold as a percentile of the gradient norm, in (0, 1). Default 0.8
    /// (Table 3; the online interface's `--canny-high`).
    pub canny_high: f64,
    /// Floor of the low threshold, in grey levels per pixel of a 0–255 image. The paper is silent;
    /// the authors' code uses 2 so that a nearly flat image does not turn its noise into edges.
    pub min_low_threshold: f64,
    /// Floor of the high threshold (the authors' code: 4).
    pub min_high_threshold: f64,
    /// Locate each edge point to a fraction of a pixel across its edge
    /// ([`crate::edges::subpixel_offset`]). Not in the paper, whose edge points are pixel
    /// centres. Default off: on the real-camera benchmark (`docs/accuracy.md`) it cut the
    /// fisheye's median field error from 3.4 to 3.0 px (worst 15.9 to 4.8 px) but raised the two
    /// other cameras' (1.05 to 1.55 px, 2.93 to 3.49 px).
    pub subpixel: bool,
}

impl Default for EdgeParams {
    fn default() -> Self {
        EdgeParams { gaussian_sigma_px: 2.0, canny_low: 0.7, canny_high: 0.8, min_low_threshold: 2.0, min_high_threshold: 4.0, subpixel: false }
    }
}

impl EdgeParams {
    /// Number of passes of the recursive Gaussian filter (§2.1 step 1, ref. [6]): the authors use
    /// precision 2, i.e. ⌊2σ⌋ passes (4 for σ = 2), at least one.
    pub fn gaussian_iterations(&self) -> u32 {
        ((2.0 * self.gaussian_sigma_px).floor() as u32).max(1)
    }
}

/// Stage 1, edge cleaning (Alg. 3, Table 4).
///
/// `#[non_exhaustive]`: outside this crate, build it from [`Default`] and set fields.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
#[non_exhaustive]
pub struct CleanParams {
    /// Radius of the square neighbourhood, in pixels. Default 2 (Table 4).
    pub neighbourhood_radius_px: u32,
    /// Minimum number of edge points in the neighbourhood. Default **4**: the authors' code; the
    /// paper's Table 4 says 2.
    pub min_neighbor_points: u32,
    /// Minimum mean scalar product of the neighbours' orientations (EOSM / count). Default 0.95.
    pub min_orientation_value: f64,
    /// Minimum distance between kept edge points; 0 keeps them all. Default 1 (Table 4): one
    /// point, the most stable, is kept in each 3×3 window.
    pub min_point_distance_px: u32,
    /// A point with fewer neighbours than this is isolated and removed (the authors' value: 2).
    pub isolated_min_neighbors: u32,
    /// Passes of isolated-point removal (Alg. 3 allows 4).
    pub isolated_passes: u32,
    /// Edge points within this many pixels of the rim of a constant surround (a circular
    /// fisheye's black border, letterboxing: [`crate::frame`]) are dropped; 0 keeps them. Not in
    /// the paper.
    pub rim_margin_px: f64,
}

impl Default for CleanParams {
    fn default() -> Self {
        CleanParams {
            neighbourhood_radius_px: 2,
            min_neighbor_points: 4,
            min_orientation_value: 0.95,
            min_point_distance_px: 1,
            isolated_min_neighbors: 2,
            isolated_passes: 4,
            rim_margin_px: 8.0,
        }
    }
}

/// How much a point's vote for a line weighs (Alg. 12).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum VoteWeight {
    /// 1 / (1 + |nd|·Δρ): the paper's Alg. 12, whose `rect_distance` is the offset of the
    /// distance cell from the point's own cell.
    Distance,
    /// 1 / (1 + |nd|·Δρ + |Δθ| in degrees): the authors' implementation, which also lowers the
    /// vote by the difference between the line's angle and the point's orientation. It sharpens
    /// the peaks of short segments in angle; on `building.png` it gives 53 lines and a centre
    /// 0.6 px from the authors' estimate, where the paper's rule gives 76 lines and 12 px.
    #[default]
    DistanceAndAngle,
}

crate::option_names!(VoteWeight, "vote-weight", { DistanceAndAngle => "distance-and-angle", Distance => "distance" });

/// Stage 2, the improved Hough transform (§2.2, Alg. 4, 9–19, Table 5).
///
/// `#[non_exhaustive]`: outside this crate, build it from [`Default`] and set fields.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
#[non_exhaustive]
pub struct HoughParams {
    /// Smallest normalised distortion parameter of the first call. Default 0.0 (Table 5).
    pub p_min: f64,
    /// Largest normalised distortion parameter of the first call. Default 3.0 (Table 5).
    pub p_max: f64,
    /// Step between distortion slices. Default 0.1 (Table 5), so 31 slices.
    pub p_step: f64,
    /// Angle resolution of the Hough space, in degrees. Default 0.1 (Table 5).
    pub angle_resolution_deg: f64,
    /// Distance resolution of the Hough space, in pixels. Default 1.0 (Table 5).
    pub distance_resolution_px: f64,
    /// Maximum distance between a point and its line, in pixels. Default 3.0 (Table 5).
    pub max_distance_px: f64,
    /// Maximum difference between a point's orientation and its line's, in degrees. Default 10.
    pub max_angle_deg: f64,
    /// Maximum number of lines per slice. Default 100 (Table 5).
    pub max_lines: u32,
    /// A Hough cell must score above this to be a line candidate (the authors' value: 10).
    pub min_peak_score: f64,
    /// A line counts in the reliability measure v_i (eq. 4) only with at least this score (the
    /// authors' value: 20, the same as Alg. 17's MIN_POINTS_IN_LINE).
    pub min_line_score: f64,
    /// Weight of a vote.
    pub vote_weight: VoteWeight,
    /// With `p_min` = 0: when v_i rises towards p = 0, also vote p = −0.1 … −0.5 (pincushion).
    /// Not in the paper. Default on.
    pub search_pincushion: bool,
}

impl Default for HoughParams {
    fn default() -> Self {
        HoughParams {
            p_min: 0.0,
            p_max: 3.0,
            p_step: 0.1,
            angle_resolution_deg: 0.1,
            distance_resolution_px: 1.0,
            max_distance_px: 3.0,
            max_angle_deg: 10.0,
            max_lines: 100,
            min_peak_score: 10.0,
            min_line_score: 20.0,
            vote_weight: VoteWeight::DistanceAndAngle,
            search_pincushion: true,
        }
    }
}

impl HoughParams {
    /// The normalised parameter of every distortion slice of the first call, p_min first.
    pub fn slices(&self) -> Vec<f64> {
        let n = self.slice_count();
        (0..n).map(|i| self.p_min + i as f64 * self.p_step).collect()
    }

    /// 1 + ⌊(p_max − p_min)/p_step⌋ (with a little slack for rounding), or 1 if p_step is 0.
    pub fn slice_count(&self) -> usize {
        if self.p_step > 0.0 {
            1 + ((self.p_max - self.p_min) / self.p_step + 1e-9).floor() as usize
        } else {
            1
        }
    }

    /// Number of angle cells covering 180°.
    pub fn angle_cells(&self) -> u32 {
        (180.0 / self.angle_resolution_deg).round() as u32
    }

    /// How many angle cells a point votes on each side of its own orientation.
    pub fn angle_window(&self) -> u32 {
        (self.max_angle_deg / self.angle_resolution_deg).round() as u32
    }
}

/// What Alg. 5 does with the distortion centre.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CentreStrategy {
    /// The centre stays at the image centre; only p1 and p2 are optimised (`--no-center-opt`).
    Fixed,
    /// The centre is optimised with p1 and p2 in every minimisation (Alg. 7 as the paper writes
    /// it), unguarded.
    Free,
    /// The authors' guard (their implementation, not the paper): every minimisation first solves
    /// p1, p2 with the centre fixed, then all four from there, and keeps the fixed-centre result
    /// if the centre moved more than 0.2·W or 0.2·H or the model is not invertible.
    #[default]
    Guarded,
}

/// Stage 3, the iterative optimisation (§2.3, Alg. 5, 7, 20, 21).
///
/// `#[non_exhaustive]`: outside this crate, build it from [`Default`] and set fields.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
#[non_exhaustive]
pub struct SolverParams {
    /// Whether and how the distortion centre is optimised with p1, p2.
    pub centre: CentreStrategy,
    /// Finite-difference step for p1 and p2 (Alg. 7: h1 = 1e-4).
    pub h_p: f64,
    /// Finite-difference step for the centre, in pixels (Alg. 7: h2 = 1e-2).
    pub h_centre_px: f64,
    /// Initial damping γ (Alg. 7: 10); divided by 10 after an accepted step, multiplied by 10
    /// after a rejected one.
    pub gamma: f64,
    /// Maximum Newton iterations per optimisation (Alg. 7: 100).
    pub max_iterations: u32,
    /// Convergence tolerance of the Newton steps (Alg. 7: TOL = 1e-4).
    pub tolerance: f64,
    /// Relative growth of the point count that counts as progress (Alg. 5: TOL = 1e-2).
    pub growth_tolerance: f64,
    /// Hough/optimisation rounds without growth before stopping (Alg. 5: 3).
    pub max_fails: u32,
    /// Whether Alg. 5 also goes on while the count grew by more than TOL over the last two
    /// rounds (one stalled round in a steady climb does not end it). Not in the paper; default
    /// on.
    pub two_round_growth: bool,
    /// After Alg. 5, trim the points and lines that the model does not straighten (points more
    /// than 3 robust σ from their line, lines whose RMS is over 3 times the median line's: a
    /// cable, an arc, a corner) and minimise E once more over what is left
    /// ([`crate::optimise::trimmed_refinement`]). Not in the paper. Default on: on the
    /// real-camera benchmark it brings the median field error from 2.66 to 2.42 px, on the
    /// rendered one from 0.251 to 0.148 px (`docs/accuracy.md`).
    pub trim: bool,
    /// In that final minimisation, place each point of the lines at the sub-pixel position of
    /// its edge ([`crate::edges::subpixel_offset`], the vertex of the parabola through the
    /// gradient norms across the edge) instead of its pixel centre: the lines are the ones Alg. 5
    /// found at pixel centres, only their points are located more finely. Not in the paper.
    /// Default on (with `trim`): on the real-camera benchmark the median field error goes from
    /// 2.42 to 2.35 px and every camera's median down, on the rendered one the median field RMS
    /// from 0.148 to 0.111 px (`docs/accuracy.md`). No effect when the edge points are already
    /// sub-pixel ([`crate::params::EdgeParams::subpixel`]).
    pub subpixel_refinement: bool,
    /// Passes of that trimmed refinement (with `trim`): each trims the lines Alg. 5 captured
    /// with the model of the pass before and minimises E again. Not in the paper. Default 3: on
    /// the real-camera benchmark the median field error of the 48 shared views goes from 2.35
    /// (the single pass before, residuals in corrected coordinates) to 1.96 px, every camera's median down (fisheye640 3.02 -> 1.75 px); on the
    /// rendered one the median field RMS from 0.111 to 0.132 px, the worst field max unchanged
    /// (8.92 px), the grids' and fisheyes' lower (2.84 -> 2.10, 8.33 -> 6.85 px)
    /// (`docs/accuracy.md`). 1 to 100.
    pub trim_passes: u32,
    /// When the first Hough call's v_i at the top of its range is within 5 % of its best slice's
    /// (far from it), run Alg. 5 from the top as well and keep the model that makes both runs'
    /// lines the straighter ([`crate::estimate::TopStart`]). Not in the paper. Default on: on the
    /// real-camera benchmark it changes four views of the fisheye webcam (5.93 -> 1.87, 3.49 ->
    /// 1.22, 5.34 -> 4.10, 2.17 -> 3.24 px; strengths from 15–29 % to within 6 % of the truth),
    /// no view of the other lenses and no rendered scene (`docs/accuracy.md`).
    pub top_start: bool,
    /// When the model from the best slice is refused for its shape (a model no lens has, not one
    /// the lines leave uncertain), run Alg. 5 from the top of the range and keep its model if the
    /// gate accepts it and it straightens its own lines better ([`crate::estimate::RefusedStart`]).
    /// Not in the paper. Default on: on the real-camera benchmark it changes one view,
    /// `bumblebee2_left/left07` (refused; 1.73 px from the truth), and no rendered scene
    /// (`docs/accuracy.md`, stop 34).
    pub refused_start: bool,
    /// With the [`CentreStrategy::Guarded`] centre: when the optimised centre lies within
    /// [`crate::estimate::CENTRE_SIGNIFICANCE`] σ of where Alg. 5 started it, minimise E again
    /// over the same lines with the centre held there, and keep that model where it corrects the
    /// picture within the optimised model's field σ of it ([`crate::estimate::CentreFallback`]).
    /// Not in the paper. Default on: on the real-camera benchmark the median board RMS goes
    /// from 0.732 to 0.702 px (the compact camera's 0.32 to 0.13 px), on the rendered one no
    /// category is worse and the worst fisheye's field RMS goes from 1.96 to 0.11 px
    /// (`docs/accuracy.md`, stop 32).
    pub centre_fallback: bool,
    /// Safety cap on the number of rounds of Alg. 5 (not in the paper, which always converges).
    pub max_rounds: u32,
}

impl Default for SolverParams {
    fn default() -> Self {
        SolverParams {
            centre: CentreStrategy::Guarded,
            h_p: 1e-4,
            h_centre_px: 1e-2,
            gamma: 10.0,
            max_iterations: 100,
            tolerance: 1e-4,
            growth_tolerance: 1e-2,
            max_fails: 3,
            two_round_growth: true,
            trim: true,
            subpixel_refinement: true,
            trim_passes: 3,
            top_start: true,
            refused_start: true,
            centre_fallback: true,
            max_rounds: 50,
        }
    }
}

/// Every parameter of an estimate.
///
/// `#[non_exhaustive]`: outside this crate, build it from [`Default`] and set fields.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
#[non_exhaustive]
pub struct EstimateParams {
    /// Division (default) or polynomial model.
    pub model: ModelKind,
    /// Canny.
    pub edges: EdgeParams,
    /// Edge cleaning.
    pub clean: CleanParams,
    /// Improved Hough transform.
    pub hough: HoughParams,
    /// Iterative optimisation.
    pub solver: SolverParams,
    /// The gate on the result ([`crate::gate`]): an estimate whose centre or edge uncertainty
    /// ([`crate::uncertainty`]) exceeds this many pixels is refused as unreliable. `None`: the
    /// default tests instead (a correction whose uncertainty over the picture is over three
    /// quarters of the correction and over 1.5 % of the diagonal; a lens whose lines straighten only far beyond the
    /// Hough range; a pincushion no lens has; a circular fisheye corrected as pincushion);
    /// infinity disables the gate (a non-finite model and a centre outside the image are still
    /// refused).
    pub max_uncertainty_px: Option<f64>,
}

fn check_finite(name: &'static str, v: f64) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Error::param(name, v, "must be a finite number"))
    }
}

fn check_positive(name: &'static str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::param(name, v, "must be a positive number"))
    }
}

/// The most distortion slices of one Hough call.
pub const MAX_SLICES: usize = 10_000;

impl EstimateParams {
    /// Check every parameter; the first bad one is reported with the CLI option name.
    pub fn validate(&self) -> Result<()> {
        let e = &self.edges;
        check_positive("gaussian-sigma", e.gaussian_sigma_px)?;
        if e.gaussian_sigma_px > 100.0 {
            return Err(Error::param("gaussian-sigma", e.gaussian_sigma_px, "must be at most 100"));
        }
        for (name, v) in [("canny-low", e.canny_low), ("canny-high", e.canny_high)] {
            if !(v > 0.0 && v < 1.0) {
                return Err(Error::param(name, v, "must be in (0, 1)"));
            }
        }
        if e.canny_low > e.canny_high {
            return Err(Error::param("canny-high", e.canny_high, "must be at least canny-low (0.7 unless set)"));
        }
        check_finite("min-low-threshold", e.min_low_threshold)?;
        check_finite("min-high-threshold", e.min_high_threshold)?;

        let c = &self.clean;
        if c.neighbourhood_radius_px == 0 || c.neighbourhood_radius_px > 50 {
            return Err(Error::param("neighborhood-radius", c.neighbourhood_radius_px, "must be in 1..=50"));
        }
        if !(c.min_orientation_value.is_finite() && c.min_orientation_value <= 1.0) {
            return Err(Error::param("min-orientation-value", c.min_orientation_value, "must be at most 1"));
        }
        if c.min_point_distance_px > 50 {
            return Err(Error::param("min-distance-point", c.min_point_distance_px, "must be at most 50"));
        }
        if !(c.rim_margin_px.is_finite() && (0.0..=1000.0).contains(&c.rim_margin_px)) {
            return Err(Error::param("rim-margin", c.rim_margin_px, "must be a number of pixels from 0 to 1000"));
        }

        let h = &self.hough;
        check_finite("p-min", h.p_min)?;
        check_finite("p-max", h.p_max)?;
        if h.p_min > h.p_max {
            return Err(Error::param("p-min", h.p_min, "must not exceed p-max"));
        }
        if h.p_min <= -1.0 && self.model == ModelKind::Division {
            return Err(Error::param("p-min", h.p_min, "must be greater than -1 for the division model"));
        }
        if !(h.p_step.is_finite() && h.p_step >= 0.0) {
            return Err(Error::param("p-step", h.p_step, "must be a non-negative number"));
        }
        if h.p_step == 0.0 && h.p_max > h.p_min {
            return Err(Error::param("p-step", h.p_step, "must be positive when p-max > p-min"));
        }
        // Checked in floating point first: (p-max − p-min) / p-step can exceed any count.
        let slices = (h.p_max - h.p_min) / h.p_step;
        if h.p_step > 0.0 && h.p_max > h.p_min && (slices.is_nan() || slices > MAX_SLICES as f64) {
            let (name, value) = if h.p_max.abs() >= h.p_min.abs() { ("p-max", h.p_max) } else { ("p-min", h.p_min) };
            return Err(Error::param(name, value, "gives more than 10000 distortion slices (p-max - p-min at most 10000 x p-step)"));
        }
        if h.slice_count() > MAX_SLICES {
            return Err(Error::param("p-step", h.p_step, "gives more than 10000 distortion slices"));
        }
        check_positive("angle-resolution", h.angle_resolution_deg)?;
        if h.angle_resolution_deg > 10.0 || h.angle_cells() < 18 {
            return Err(Error::param("angle-resolution", h.angle_resolution_deg, "must be at most 10 degrees"));
        }
        if h.angle_resolution_deg < 0.01 {
            return Err(Error::param("angle-resolution", h.angle_resolution_deg, "must be at least 0.01 degrees"));
        }
        check_positive("distance-resolution", h.distance_resolution_px)?;
        if h.distance_resolution_px < 0.05 {
            return Err(Error::param("distance-resolution", h.distance_resolution_px, "must be at least 0.05 pixels"));
        }
        check_positive("max-distance", h.max_distance_px)?;
        if h.max_distance_px > 100.0 {
            return Err(Error::param("max-distance", h.max_distance_px, "must be at most 100 pixels"));
        }
        if !(h.max_angle_deg > 0.0 && h.max_angle_deg <= 90.0) {
            return Err(Error::param("max-angle", h.max_angle_deg, "must be in (0, 90] degrees"));
        }
        if h.max_lines == 0 || h.max_lines > 10_000 {
            return Err(Error::param("max-lines", h.max_lines, "must be in 1..=10000"));
        }
        check_finite("min-peak-score", h.min_peak_score)?;
        check_finite("min-line-score", h.min_line_score)?;

        let s = &self.solver;
        check_positive("h-p", s.h_p)?;
        check_positive("h-centre", s.h_centre_px)?;
        check_positive("gamma", s.gamma)?;
        check_positive("tolerance", s.tolerance)?;
        check_positive("growth-tolerance", s.growth_tolerance)?;
        if s.trim_passes == 0 || s.trim_passes > 100 {
            return Err(Error::param("trim-passes", s.trim_passes, "must be in 1..=100 (--no-trim turns the trimmed refinement off)"));
        }
        if let Some(u) = self.max_uncertainty_px {
            if !(u > 0.0) {
                return Err(Error::param("max-uncertainty", u, "must be a positive number of pixels (inf disables the bound)"));
            }
        }
        Ok(())
    }
}

/// How the corrected image is framed in the output (§2.4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Framing {
    /// As the authors' implementation: the corrected image is scaled about the distortion centre
    /// so that it fits the input size. For the division model the middle of the top or bottom
    /// edge (the nearer to the centre after correction) stays on the frame (their "amplification
    /// factor" 3); for the polynomial model the middle of the left or right edge does (factor 2).
    #[default]
    Authors,
    /// No rescaling: the scale at the distortion centre is kept, the corners are cropped.
    Same,
    /// Every input pixel is visible; the corners of the output are empty.
    Fit,
    /// The largest view with no empty output pixel.
    Fill,
}

crate::option_names!(Framing, "framing", { Authors => "authors", Same => "same", Fit => "fit", Fill => "fill" });

/// Resampling filter for the correction.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Interpolation {
    /// Bilinear, as the paper (Alg. 8).
    #[default]
    Bilinear,
    /// Bicubic (Catmull-Rom).
    Bicubic,
    /// Lanczos, 3 lobes.
    Lanczos3,
    /// Nearest neighbour: the input pixel nearest the exact source, ⌊s + ½⌋ in x and y, its
    /// values copied. What ffmpeg's `remap` filter picks with the `--export ffmpeg` maps (made
    /// with the same arithmetic), so that the two give the same pixels; no new values, for label
    /// or mask images.
    Nearest,
}

crate::option_names!(Interpolation, "interpolation", { Bilinear => "bilinear", Bicubic => "bicubic", Lanczos3 => "lanczos3", Nearest => "nearest" });

/// Parameters of the correction (stage 4).
///
/// `#[non_exhaustive]`: outside this crate, build it from [`Default`] and set fields.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(default)]
#[non_exhaustive]
pub struct CorrectParams {
    /// How the corrected image is scaled into the output.
    pub framing: Framing,
    /// Resampling filter.
    pub interpolation: Interpolation,
    /// Output size in pixels; `None` keeps the input's size.
    pub output_size: Option<(u32, u32)>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers() {
        let p = EstimateParams::default();
        assert_eq!(p.hough.slice_count(), 31);
        assert_eq!(p.hough.angle_cells(), 1800);
        assert_eq!(p.hough.angle_window(), 100);
        assert_eq!(p.edges.gaussian_iterations(), 4);
        assert_eq!(p.clean.min_neighbor_points, 4);
        p.validate().unwrap();
    }

    #[test]
    fn bad_values_are_rejected() {
        let mut p = EstimateParams::default();
        p.hough.p_min = 2.0;
        p.hough.p_max = 1.0;
        assert!(matches!(p.validate(), Err(Error::InvalidParameter { name: "p-min", .. })));
        let mut p = EstimateParams::default();
        p.hough.max_distance_px = f64::NAN;
        assert!(matches!(p.validate(), Err(Error::InvalidParameter { name: "max-distance", .. })));
        let mut p = EstimateParams::default();
        p.hough.max_angle_deg = 91.0;
        assert!(p.validate().is_err());
        let mut p = EstimateParams::default();
        p.edges.canny_high = 1.0;
        assert!(p.validate().is_err());
        for passes in [0, 101] {
            let mut p = EstimateParams::default();
            p.solver.trim_passes = passes;
            assert!(matches!(p.validate(), Err(Error::InvalidParameter { name: "trim-passes", .. })), "{passes}");
        }
        let mut p = EstimateParams::default();
        p.solver.trim_passes = 100;
        assert!(p.validate().is_ok());
    }
}
