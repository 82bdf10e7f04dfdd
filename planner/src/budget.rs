//! The error budget: every error a plunge meets, what each figure means statistically, and
//! the closed-form chance that a cut goes wrong. The planner chooses cut places with it,
//! `validate`'s rule checker flags against it, and `validate --plan`'s Monte Carlo draws
//! from the same model — this module is the one definition all three read.
//!
//! ## What each figure means
//! - `cut.positioning_error_mm` (machine): a bound the knife's position stays within 95 %
//!   of the time, per axis. The error is normal with σ = bound / 1.96 on each axis.
//! - `cut.angle_error_deg` (rotary head): the same kind of 95 % bound; σ = bound / 1.96.
//! - `budget.scan_node_rms_mm` (scan): the node error RMS that `scan --report` prints
//!   (radial, over both axes); each node moves by a normal error of σ = RMS / √2 per axis,
//!   its walls with it.
//! - `budget.knife_width_tolerance_mm` (blade): the width is uniform within ± this.
//!
//! ## The node zone
//! The zone is about the **cut point**, the blade's centre line where it crosses the wall:
//! the paper's rule is "a cut point is at least 0.5 mm from any node", and its 0.5 mm is a
//! distance of cut points. The blade's 0.3 mm thickness is not added; the zone already holds
//! the margin the paper chose for it. A cut goes wrong at its node when, after every error,
//! its cut point lies nearer the node than `cut.node_clearance_mm` (or past it, off the
//! wall's end): along the wall, the plunge is off by `e_t + e_n · tan φ` from where it was
//! meant (φ the knife's turn from square, `e_t`, `e_n` the position error along and across
//! the wall relative to the wall, which moves with its nodes), so the error along the wall
//! is normal with σ² = (σ_pos² + σ_node²) / cos² φ.
//!
//! ## The neighbours
//! The blade touches another wall when its face-to-face clearance is used up by the
//! position error (both the knife's and the neighbour's nodes'), the angle error swinging
//! the blade's ends (half the width times the angle) and half the width tolerance.
//!
//! ## The limits
//! A job goes wrong when any cut does. `budget.max_job_risk` bounds that chance and
//! `budget.max_cut_risk` the chance of any one cut (the verdict of `validate --plan`). The
//! planner plans to `budget.planning_share` of the job limit, shared equally over the job's
//! cuts, half to the node zone and half to the neighbours (a union bound): so a job it calls
//! clean goes wrong in at most that share of the job limit, and the Monte Carlo's own
//! sampling error (200 trials by default) does not turn it into a no-go.

pub use crate::settings::BudgetSettings;
use crate::settings::{CutSettings, Settings};

/// A 95 % two-sided bound of a normal error is this many standard deviations.
pub const Z95: f64 = 1.959_963_984_540_054;

/// The standard normal's cumulative distribution.
pub fn normal_cdf(z: f64) -> f64 {
    0.5 * libm::erfc(-z / std::f64::consts::SQRT_2)
}

/// The `z` with `normal_cdf(z) = 1 − p` (the one-sided quantile), for 0 < p < 1.
pub fn upper_quantile(p: f64) -> f64 {
    let p = p.clamp(1e-15, 1.0 - 1e-15);
    let (mut lo, mut hi) = (-9.0f64, 9.0f64);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if 1.0 - normal_cdf(mid) > p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The error model of one set of settings, as standard deviations.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ErrorModel {
    /// The knife's position, σ per axis, mm.
    pub position_sigma_mm: f64,
    /// The head's angle, σ, radians.
    pub angle_sigma_rad: f64,
    /// Each node's position from the scan, σ per axis, mm.
    pub node_sigma_mm: f64,
    /// The blade's width tolerance, ± mm (uniform).
    pub width_tolerance_mm: f64,
    pub knife_width_mm: f64,
    pub node_clearance_mm: f64,
    pub max_cut_risk: f64,
    pub max_job_risk: f64,
    pub planning_share: f64,
}

/// What one cut may risk, and the distances that keeps it to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CutLimits {
    /// The chance the planner allows each cut at its node.
    pub node_zone_risk: f64,
    /// The chance the planner allows each cut of touching a neighbour.
    pub touch_risk: f64,
    /// The nearest a square cut may stand to its node, mm.
    pub min_node_distance_mm: f64,
    /// The face-to-face clearance the blade needs from every other wall, mm.
    pub min_clearance_mm: f64,
}

impl ErrorModel {
    pub fn new(cut: &CutSettings, budget: &BudgetSettings) -> ErrorModel {
        ErrorModel {
            position_sigma_mm: cut.positioning_error_mm / Z95,
            angle_sigma_rad: cut.angle_error_deg.to_radians() / Z95,
            node_sigma_mm: budget.scan_node_rms_mm / std::f64::consts::SQRT_2,
            width_tolerance_mm: budget.knife_width_tolerance_mm,
            knife_width_mm: cut.knife_width_mm,
            node_clearance_mm: cut.node_clearance_mm,
            max_cut_risk: budget.max_cut_risk,
            max_job_risk: budget.max_job_risk,
            planning_share: budget.planning_share,
        }
    }

    /// σ of where the cut point lands along its wall, for a knife turned `offset_rad` from
    /// square, mm.
    pub fn along_sigma_mm(&self, offset_rad: f64) -> f64 {
        let base = self.position_sigma_mm.hypot(self.node_sigma_mm);
        base / offset_rad.cos().abs().max(0.05)
    }

    /// σ of the blade's distance to a neighbouring wall, mm.
    pub fn clearance_sigma_mm(&self) -> f64 {
        let swing = 0.5 * self.knife_width_mm * self.angle_sigma_rad;
        (self.position_sigma_mm.powi(2) + self.node_sigma_mm.powi(2) + swing * swing).sqrt()
    }

    /// Chance that a cut `node_distances_mm` from its wall's nodes (measured from the cut
    /// point, one per end) lands within the clearance of one of them or past it.
    pub fn node_zone_risk(&self, node_distances_mm: &[f64], offset_rad: f64) -> f64 {
        let sigma = self.along_sigma_mm(offset_rad);
        let p: f64 = node_distances_mm
            .iter()
            .map(|&d| {
                if sigma > 0.0 {
                    normal_cdf((self.node_clearance_mm - d) / sigma)
                } else if d < self.node_clearance_mm {
                    1.0
                } else {
                    0.0
                }
            })
            .sum();
        p.min(1.0)
    }

    /// Chance that a blade `clearance_mm` face to face from its nearest neighbour touches it.
    pub fn touch_risk(&self, clearance_mm: f64) -> f64 {
        let room = clearance_mm - 0.5 * self.width_tolerance_mm;
        let sigma = self.clearance_sigma_mm();
        if sigma > 0.0 {
            1.0 - normal_cdf(room / sigma)
        } else if room <= 0.0 {
            1.0
        } else {
            0.0
        }
    }

    /// The per-cut limits for a job of `cuts` plunges.
    pub fn limits(&self, cuts: usize) -> CutLimits {
        let per_cut = (self.planning_share * self.max_job_risk / cuts.max(1) as f64)
            .min(self.planning_share * self.max_cut_risk);
        let half = 0.5 * per_cut;
        let z = upper_quantile(half);
        CutLimits {
            node_zone_risk: half,
            touch_risk: half,
            min_node_distance_mm: self.node_clearance_mm + z * self.along_sigma_mm(0.0),
            min_clearance_mm: 0.5 * self.width_tolerance_mm + z * self.clearance_sigma_mm(),
        }
    }
}

impl Settings {
    /// The error budget of these settings ([`crate::budget`]).
    pub fn error_model(&self) -> ErrorModel {
        ErrorModel::new(&self.cut, &self.budget)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_normal_distribution_and_its_quantile_agree_with_tables() {
        assert!((normal_cdf(0.0) - 0.5).abs() < 1e-12);
        assert!((normal_cdf(Z95) - 0.975).abs() < 1e-9);
        assert!((normal_cdf(-1.0) - 0.158_655_253_9).abs() < 1e-9);
        assert!((upper_quantile(0.025) - Z95).abs() < 1e-9);
        assert!((upper_quantile(1e-4) - 3.719_016_485).abs() < 1e-6);
    }

    #[test]
    fn the_defaults_keep_a_square_cut_near_its_node_and_a_job_within_its_share() {
        let m = ErrorModel::new(&CutSettings::default(), &BudgetSettings::default());
        // 0.1 mm at 95 %: σ 0.051 mm; with the scan's 0.0072 mm, 0.0515 mm along the wall.
        assert!((m.along_sigma_mm(0.0) - 0.0515).abs() < 5e-4);
        let l = m.limits(200);
        // 0.5 × 5 % over 200 cuts, half each: 6.25e-5 a cut at its node, z 3.84.
        assert!((l.node_zone_risk - 6.25e-5).abs() < 1e-12);
        assert!(l.min_node_distance_mm > 0.69 && l.min_node_distance_mm < 0.71);
        // The risk at the limit's distance is the limit.
        let r = m.node_zone_risk(&[l.min_node_distance_mm, 9.0], 0.0);
        assert!((r - l.node_zone_risk).abs() < 1e-9, "{r}");
        assert!((m.touch_risk(l.min_clearance_mm) - l.touch_risk).abs() < 1e-9);
        // A turned knife spreads the landing along the wall.
        assert!(m.node_zone_risk(&[0.7], 0.5) > m.node_zone_risk(&[0.7], 0.0));
        // A cut at the bare clearance lands in the zone half the time.
        assert!((m.node_zone_risk(&[0.5], 0.0) - 0.5).abs() < 1e-9);
    }
}
