//! Ranking candidate cuts. The planner asks a [`CutScorer`] which of the feasible places
//! on a wall is best; this crate's scorer is geometric, and the application layer hands it
//! another through the same trait that ranks by simulated damage (the physics crate's).

use scenes::geom::Vec2;

/// One place the knife could plunge to sever a wall.
#[derive(Clone, Debug, PartialEq)]
pub struct Candidate {
    pub wall: usize,
    pub point: Vec2,
    /// Direction along the wall at the point (unit).
    pub tangent: Vec2,
    /// Distance to the nearest node, mm.
    pub node_distance_mm: f64,
    /// Distance to the drawn contour, mm.
    pub deviation_mm: f64,
    /// Knife angle turned away from the optimal one, degrees (absolute).
    pub angle_offset_deg: f64,
    /// Face-to-face distance from the blade to the nearest other wall, mm.
    pub clearance_mm: f64,
    pub double: bool,
    /// Direction of the blade's long axis, radians (block frame).
    pub knife_rad: f64,
    /// Arc length of the point along its wall, mm.
    pub along_mm: f64,
}

/// Lower is better.
pub trait CutScorer: Sync {
    fn name(&self) -> &'static str;
    fn score(&self, c: &Candidate) -> f64;
    /// Whether the scorer is cheap enough for the placement search (thousands of
    /// placements). An expensive one (a simulation) ranks only the final placement's cuts;
    /// the search then ranks with the geometric scorer.
    fn cheap(&self) -> bool {
        true
    }
    /// The relative difference of score this scorer cannot tell apart (0: every
    /// difference counts). When the planner ranks every place of a cut, the places
    /// within it of the best one are equally good as far as the scorer knows, and the
    /// paper's rule picks among them: the one nearest the optimal node distance.
    fn resolution(&self) -> f64 {
        0.0
    }
}

/// Node distance off the optimum dominates (a wall cut far from its junction deforms),
/// then the knife's turn away from square to the wall, then a little reward for clearance.
#[derive(Clone, Debug)]
pub struct GeometricScorer {
    pub optimal_node_distance_mm: f64,
}

impl CutScorer for GeometricScorer {
    fn name(&self) -> &'static str {
        "geometric"
    }
    fn score(&self, c: &Candidate) -> f64 {
        let node = (c.node_distance_mm - self.optimal_node_distance_mm).abs();
        node + 0.05 * c.angle_offset_deg
            + 0.02 * (1.0 - c.clearance_mm.min(1.0))
            + 0.01 * c.deviation_mm
    }
}
