//! Where the planner and the physics meet: the physics scorer as the planner's
//! [`CutScorer`], and a plan's cuts as the plunges that make them. The two crates know
//! nothing of each other; this layer joins them.

use physics::scorer::{PhysicsScorer, PlungeAt};
use planner::plan::{Plan, PlanCut};
use planner::scorer::{Candidate, CutScorer};
use scenes::geom::Vec2;

/// The physics scorer ranking the planner's candidate places by simulated damage.
pub struct PhysicsCutScorer<'s, 'b>(pub &'s PhysicsScorer<'b>);

impl CutScorer for PhysicsCutScorer<'_, '_> {
    fn name(&self) -> &'static str {
        self.0.ranking_name()
    }
    fn cheap(&self) -> bool {
        false
    }
    fn score(&self, c: &Candidate) -> f64 {
        self.0.rank(c.wall, c.point, c.knife_rad)
    }
    fn resolution(&self) -> f64 {
        self.0.resolution
    }
}

/// A plan's cut as the plunge that makes it.
pub fn plunge_of(c: &PlanCut) -> PlungeAt {
    PlungeAt {
        at: Vec2::new(c.x_mm, c.y_mm),
        knife_rad: c.knife_deg.to_radians(),
    }
}

/// A plan's cuts as plunges, in the plan's order.
pub fn plunges_of(plan: &Plan) -> Vec<PlungeAt> {
    plan.cuts.iter().map(plunge_of).collect()
}
