//! The physics scorer: ranks candidate cuts by simulated damage, through the planner's
//! [`CutScorer`] trait, and scores a whole plan.
//!
//! Hierarchy: each candidate runs the fast local model (the cut wall and two rings of
//! walls, [`RegionOptions::local`]); the larger patch model ([`RegionOptions::patch`])
//! is the reference it is compared against ([`compare`]).

use super::material::Material;
use super::network::Network;
use super::plunge::{plunge, KnifeSpec, PlungeResult};
use super::region::{arc_length_of, around_cut, RegionOptions};
use planner::index::BlockIndex;
use planner::scorer::{Candidate, CutScorer};
use scenes::block::Block;
use scenes::geom::Vec2;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;

/// How damage is summed from a plunge's results (each term 1 at its limit).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DamageWeights {
    /// Permanent set of the cut wall that counts as one unit of damage, mm.
    pub residual_mm: f64,
    /// Contact force on a neighbouring wall that counts as one unit, N.
    pub collateral_n: f64,
}

impl Default for DamageWeights {
    fn default() -> Self {
        DamageWeights {
            residual_mm: 0.1,
            collateral_n: 1.0,
        }
    }
}

/// One cut's simulated outcome with its damage score.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CutScore {
    pub wall: usize,
    pub x_mm: f64,
    pub y_mm: f64,
    pub knife_deg: f64,
    /// Block node index at each end of the cut wall.
    pub nodes: [usize; 2],
    /// Sum of: worst bond utilisation, permanent set / its unit, worst collateral force /
    /// its unit. Not a number when the simulation did not converge.
    pub damage: f64,
    pub result: PlungeResult,
}

/// Scores cuts by simulating their plunge on a model of the block around them.
pub struct PhysicsScorer<'b> {
    pub index: BlockIndex<'b>,
    pub material: Material,
    pub knife: KnifeSpec,
    pub options: RegionOptions,
    pub weights: DamageWeights,
}

/// Why a cut could not be simulated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScoreError {
    #[error(transparent)]
    Region(#[from] super::region::RegionError),
    #[error(transparent)]
    Network(#[from] super::network::NetworkError),
}

impl<'b> PhysicsScorer<'b> {
    pub fn new(block: &'b Block, knife: KnifeSpec) -> Self {
        PhysicsScorer {
            index: BlockIndex::new(block),
            material: Material::of(block.material),
            knife,
            options: RegionOptions::local(),
            weights: DamageWeights::default(),
        }
    }

    /// Simulates the plunge at `point` (block frame) on `wall`, blade at `knife_rad`, on
    /// the intact block.
    pub fn simulate(
        &self,
        wall: usize,
        point: Vec2,
        knife_rad: f64,
        options: &RegionOptions,
    ) -> Result<CutScore, ScoreError> {
        self.simulate_after(wall, point, knife_rad, options, &BTreeSet::new())
    }

    /// [`Self::simulate`] on the block as earlier plunges left it: the walls in `severed`
    /// are cut through and carry no load.
    pub fn simulate_after(
        &self,
        wall: usize,
        point: Vec2,
        knife_rad: f64,
        options: &RegionOptions,
        severed: &BTreeSet<usize>,
    ) -> Result<CutScore, ScoreError> {
        let block = self.index.block;
        let w = block
            .walls
            .get(wall)
            .ok_or(super::region::RegionError::NoSuchWall {
                wall,
                count: block.walls.len(),
            })?;
        let s = arc_length_of(&w.points, point);
        let reach = 0.5 * self.knife.width_mm + 0.5;
        let region = around_cut(
            &self.index,
            &self.material,
            wall,
            s,
            reach,
            options,
            severed,
        )?;
        let mut net = Network::build(region.spec.clone())?;
        let result = plunge(
            &mut net,
            region.cut_wall,
            Vec2::ZERO,
            knife_rad,
            &self.knife,
        );
        let damage = if result.converged {
            result.max_bond_utilisation()
                + result.residual_deflection_mm / self.weights.residual_mm
                + result.max_collateral_n() / self.weights.collateral_n
        } else {
            f64::NAN
        };
        let nodes = [
            region.block_nodes[result.node_loads[0].node],
            region.block_nodes[result.node_loads[1].node],
        ];
        let mut result = result;
        for (k, n) in nodes.iter().enumerate() {
            result.node_loads[k].node = *n;
        }
        Ok(CutScore {
            wall,
            x_mm: point.x,
            y_mm: point.y,
            knife_deg: knife_rad.to_degrees().rem_euclid(180.0),
            nodes,
            damage,
            result,
        })
    }
}

impl CutScorer for PhysicsScorer<'_> {
    fn name(&self) -> &'static str {
        "physics"
    }
    fn cheap(&self) -> bool {
        false
    }
    fn score(&self, c: &Candidate) -> f64 {
        // A place that cannot be simulated, or whose simulation did not settle, ranks
        // behind every one that did (but ahead of nothing that breaks a hard rule: the
        // planner adds those penalties itself).
        match self.simulate(c.wall, c.point, c.knife_rad, &self.options) {
            Ok(s) if s.damage.is_finite() => s.damage,
            _ => 1e3,
        }
    }
}

/// Agreement of the local model with the patch model over a sample of cuts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Agreement {
    pub cuts: usize,
    /// Both models converged on these.
    pub compared: usize,
    /// Median and worst relative difference of the peak deflection of the cut wall.
    pub deflection_median: f64,
    pub deflection_worst: f64,
    /// Median and worst relative difference of the larger node force.
    pub node_load_median: f64,
    pub node_load_worst: f64,
    /// Share of compared cuts within 10 % on both.
    pub within_10_percent: f64,
}

/// Runs `cuts` (wall, point, knife angle) on both models and measures how far apart they are.
pub fn compare(scorer: &PhysicsScorer, cuts: &[(usize, Vec2, f64)]) -> Agreement {
    let mut dd = Vec::new();
    let mut dn = Vec::new();
    let mut within = 0;
    for &(w, p, a) in cuts {
        let (Ok(l), Ok(r)) = (
            scorer.simulate(w, p, a, &RegionOptions::local()),
            scorer.simulate(w, p, a, &RegionOptions::patch()),
        ) else {
            continue;
        };
        if !(l.result.converged && r.result.converged) {
            continue;
        }
        let rel = |x: f64, y: f64| (x - y).abs() / y.abs().max(1e-9);
        let d = rel(l.result.peak_deflection_mm, r.result.peak_deflection_mm);
        let fl = l
            .result
            .node_loads
            .iter()
            .map(|n| n.force_n)
            .fold(0.0, f64::max);
        let fr = r
            .result
            .node_loads
            .iter()
            .map(|n| n.force_n)
            .fold(0.0, f64::max);
        let n = rel(fl, fr);
        within += usize::from(d <= 0.1 && n <= 0.1);
        dd.push(d);
        dn.push(n);
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let worst = |v: &Vec<f64>| v.iter().copied().fold(f64::NAN, f64::max);
    let compared = dd.len();
    Agreement {
        cuts: cuts.len(),
        compared,
        deflection_worst: worst(&dd),
        node_load_worst: worst(&dn),
        deflection_median: med(&mut dd),
        node_load_median: med(&mut dn),
        within_10_percent: if compared > 0 {
            within as f64 / compared as f64
        } else {
            f64::NAN
        },
    }
}
