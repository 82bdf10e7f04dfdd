//! The physics scorer: ranks candidate cuts by simulated damage ([`PhysicsScorer::rank`],
//! which the application layer hands the planner as its cut scorer), and scores a whole
//! plan.
//!
//! Hierarchy: each candidate runs the fast model ([`super::fast`]: the block around the
//! cut wall as a linear frame of twelve rings on the hold-down, condensed once per wall to
//! the wall's nodes, with the blade's contacts solved on top). Two measurements say how
//! far to trust it ([`compare`]): against the rapier patch model
//! ([`RegionOptions::patch`], nonlinear, six segments a wall) on the region and edge
//! both can model, and against itself with twice the rings (the far field it leaves out).

use super::fast::{blade_touches, plunge_fast, FastError, FastOptions, Surroundings};
use super::material::Material;
use super::network::Network;
use super::plunge::{plunge, BladeFaces, Knife, PlungeResult, PlungeSteps, SetShape};
use super::region::{arc_length_of, around_cut_cached, FarFieldCache, RegionOptions};
use rayon::prelude::*;
use scenes::block::Block;
use scenes::geom::Vec2;
use scenes::index::BlockIndex;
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

/// Which model simulated a cut.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Model {
    /// The linear frame on the hold-down ([`super::fast`]).
    Fast,
    /// A rapier multibody of a region ([`RegionOptions`]).
    Rapier,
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
    /// Sum of: worst bond utilisation, permanent set / its unit (the fast model, linear,
    /// counts the overload past the plastic moment instead: max(0, M/Mp − 1)), worst
    /// collateral force / its unit. Not a number when the simulation did not converge.
    pub damage: f64,
    pub model: Model,
    pub result: PlungeResult,
    /// Why the fast model handed this cut to rapier on the hold-down (`None`: it did not).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub escalated: Option<String>,
}

/// Scores cuts by simulating their plunge on a model of the block around them.
pub struct PhysicsScorer<'b> {
    pub index: BlockIndex<'b>,
    pub material: Material,
    pub knife: Knife,
    /// The blade's faces on the foil: their friction and bevel (on the fast model and on
    /// rapier's, the same law).
    pub faces: BladeFaces,
    /// How the rapier models step a plunge.
    pub steps: PlungeSteps,
    /// The fast model every candidate runs.
    pub fast: FastOptions,
    pub weights: DamageWeights,
    /// Hand a cut the fast model cannot follow ([`beyond_linear`]) to rapier on the
    /// hold-down ([`PlungeModel::Held`]), in the planner's ranking and in
    /// [`Self::simulate_in_order`] on the fast model.
    pub escalate: bool,
    /// The model the planner's ranking ([`PhysicsScorer::rank`]) simulates each candidate on:
    /// the fast model (escalating as above) or rapier on the hold-down
    /// ([`PlungeModel::Held`]); the others have no hold-down and are not scorers.
    pub ranking: PlungeModel,
    /// The relative difference of damage the planner does not act on ([`RESOLUTION`]):
    /// places of a cut within it of the least damage rank by the paper's rule.
    pub resolution: f64,
    /// Surroundings of walls of the intact block, condensed once (the planner asks for
    /// many places on the same wall).
    cache: std::sync::Mutex<std::collections::HashMap<usize, std::sync::Arc<Surroundings>>>,
    /// The rapier models' far fields, condensed once for every region that shares one.
    far_fields: FarFieldCache,
}

/// How far apart two places' damage must be before the scorer prefers one, relative:
/// 10 %, the agreement of its two models in its own conditions (node force and deflection
/// within 10 % of rapier on the hold-down, over plans, edges and corners:
/// `physics::rapier_on_the_hold_down_agrees…`). A difference below it is not evidence
/// against the paper's rule (cut as close to the node as the clearance allows), which
/// then decides; a square cut's damage varies by 12 % along a whole wall (0.048 at
/// 0.5 mm, 0.043 from 2 mm on), a turned cut's by 2× and more.
pub const RESOLUTION: f64 = 0.1;

/// Why a cut could not be simulated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScoreError {
    #[error(transparent)]
    Region(#[from] super::region::RegionError),
    #[error(transparent)]
    Network(#[from] super::network::NetworkError),
    #[error(transparent)]
    Fast(#[from] FastError),
}

impl<'b> PhysicsScorer<'b> {
    /// The scorer with the default hold-down ([`super::fast::HoldDown::default`]).
    pub fn new(block: &'b Block, knife: Knife) -> Self {
        Self::with_fast(block, knife, FastOptions::default())
    }

    pub fn with_fast(block: &'b Block, knife: Knife, fast: FastOptions) -> Self {
        PhysicsScorer {
            index: BlockIndex::new(block),
            material: Material::of(block.material),
            knife,
            faces: BladeFaces::default(),
            steps: PlungeSteps::default(),
            fast,
            weights: DamageWeights::default(),
            escalate: true,
            ranking: PlungeModel::Fast,
            resolution: RESOLUTION,
            cache: Default::default(),
            far_fields: Default::default(),
        }
    }

    /// A scorer with this one's settings on another block (the same block as plunges
    /// left it: [`carry_set`]). Its caches start empty.
    pub fn on_block<'c>(&self, block: &'c Block) -> PhysicsScorer<'c> {
        PhysicsScorer {
            index: BlockIndex::new(block),
            material: self.material.clone(),
            knife: self.knife,
            faces: self.faces,
            steps: self.steps.clone(),
            fast: self.fast.clone(),
            weights: self.weights.clone(),
            escalate: self.escalate,
            ranking: self.ranking,
            resolution: self.resolution,
            cache: Default::default(),
            far_fields: Default::default(),
        }
    }

    /// The wall and the arc length along it of the point nearest `point`.
    fn wall_at(
        &self,
        wall: usize,
        point: Vec2,
    ) -> Result<(&'b scenes::block::Wall, f64), ScoreError> {
        let w = super::region::wall_of(self.index.block(), wall)?;
        Ok((w, arc_length_of(&w.points, point)))
    }

    fn damage(&self, r: &PlungeResult, model: Model) -> f64 {
        if !r.converged {
            return f64::NAN;
        }
        let set = match model {
            Model::Rapier => r.residual_deflection_mm / self.weights.residual_mm,
            Model::Fast => (r.max_moment_ratio - 1.0).max(0.0),
        };
        r.max_bond_utilisation() + set + r.max_collateral_n() / self.weights.collateral_n
    }

    /// The fast model's plunge at `point` (block frame) on `wall`, blade at `knife_rad`,
    /// on the block as earlier plunges left it (`severed`: cut through, no load).
    pub fn simulate_fast(
        &self,
        wall: usize,
        point: Vec2,
        knife_rad: f64,
        severed: &BTreeSet<usize>,
    ) -> Result<CutScore, ScoreError> {
        self.simulate_fast_with(wall, point, knife_rad, severed, &self.fast)
            .map(|(s, _, _)| s)
    }

    /// [`Self::simulate_fast`] with other options; also returns the surroundings and the
    /// plunge's field.
    pub fn simulate_fast_with(
        &self,
        wall: usize,
        point: Vec2,
        knife_rad: f64,
        severed: &BTreeSet<usize>,
        options: &FastOptions,
    ) -> Result<
        (
            CutScore,
            std::sync::Arc<Surroundings>,
            super::fast::FastPlunge,
        ),
        ScoreError,
    > {
        let block = self.index.block();
        let (w, s) = self.wall_at(wall, point)?;
        let touches = blade_touches(&self.index, wall, point, knife_rad, &self.knife, severed);
        let cacheable = touches.is_empty() && severed.is_empty() && *options == self.fast;
        let cached = if cacheable {
            self.cache.lock().ok().and_then(|c| c.get(&wall).cloned())
        } else {
            None
        };
        let sur = match cached {
            Some(s) => s,
            None => {
                let sur = std::sync::Arc::new(Surroundings::new(
                    &self.index,
                    &self.material,
                    wall,
                    severed,
                    &touches,
                    options,
                )?);
                if cacheable {
                    if let Ok(mut c) = self.cache.lock() {
                        c.insert(wall, sur.clone());
                    }
                }
                sur
            }
        };
        let fp = plunge_fast(
            &sur,
            block,
            &self.material,
            s,
            knife_rad,
            &self.knife,
            &self.faces,
        )?;
        let damage = self.damage(&fp.result, Model::Fast);
        let score = CutScore {
            wall,
            x_mm: point.x,
            y_mm: point.y,
            knife_deg: knife_rad.to_degrees().rem_euclid(180.0),
            nodes: [w.a, w.b],
            damage,
            model: Model::Fast,
            result: fp.result.clone(),
            escalated: None,
        };
        Ok((score, sur, fp))
    }

    /// The fast model's plunge, handed to rapier on the hold-down when the linear model
    /// cannot follow it ([`beyond_linear`]) and [`Self::escalate`] says so; the score
    /// says why in `escalated`. If rapier cannot take it, the fast model's answer stands;
    /// so it does where the blade presses a neighbouring wall (collateral contact): rapier
    /// pushes an overlapped neighbour along the least overlap, not along the blade's face,
    /// and on such cuts it slides by millimetres where the fast model moves 0.3 mm
    /// (`physics::rapier_is_not_handed_a_blade_that_presses_a_neighbour`).
    pub fn simulate_escalating(
        &self,
        wall: usize,
        point: Vec2,
        knife_rad: f64,
        severed: &BTreeSet<usize>,
    ) -> Result<CutScore, ScoreError> {
        let fast = self.simulate_fast(wall, point, knife_rad, severed)?;
        let Some(why) = beyond_linear(&fast.result)
            .filter(|_| self.escalate && fast.result.collateral.is_empty())
        else {
            return Ok(fast);
        };
        match self.simulate_held(wall, point, knife_rad, severed) {
            Ok(mut r) if r.result.converged => {
                r.escalated = Some(why.to_string());
                Ok(r)
            }
            _ => Ok(fast),
        }
    }

    /// Rapier on the hold-down ([`PlungeModel::Held`]): one ring of rapier walls
    /// ([`RegionOptions::held`]), the block beyond as the linear far field; where that
    /// plunge slides or yields ([`beyond_linear`], which the far field cannot), again on
    /// [`RegionOptions::held_wide`], so that the walls that do are rapier's.
    pub fn simulate_held(
        &self,
        wall: usize,
        point: Vec2,
        knife_rad: f64,
        severed: &BTreeSet<usize>,
    ) -> Result<CutScore, ScoreError> {
        let near = RegionOptions::held(self.fast.hold_down.clone());
        let r = self.simulate_after(wall, point, knife_rad, &near, severed)?;
        let wide = RegionOptions::held_wide(self.fast.hold_down.clone());
        if wide.rings <= near.rings || beyond_linear(&r.result).is_none() {
            return Ok(r);
        }
        self.simulate_after(wall, point, knife_rad, &wide, severed)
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
        let (_, s) = self.wall_at(wall, point)?;
        let reach = 0.5 * self.knife.width_mm + 0.5;
        let region = around_cut_cached(
            &self.index,
            &self.material,
            wall,
            s,
            reach,
            options,
            severed,
            Some(&self.far_fields),
        )?;
        let mut net = Network::build(region.spec.clone())?;
        net.set_solver_iterations(options.solver_iterations);
        // On the hold-down every step is a static solve from rest: the blade may reach
        // its thickness sooner.
        let steps = if net.is_held_down() {
            PlungeSteps {
                grow_steps: self.steps.grow_steps.min(HELD_GROW_STEPS),
                ..self.steps.clone()
            }
        } else {
            self.steps.clone()
        };
        let result = plunge(
            &mut net,
            region.cut_wall,
            Vec2::ZERO,
            knife_rad,
            &self.knife,
            &self.faces,
            &steps,
        );
        let damage = self.damage(&result, Model::Rapier);
        let nodes = [
            region.block_nodes[result.node_loads[0].node],
            region.block_nodes[result.node_loads[1].node],
        ];
        let mut result = result;
        for (k, n) in nodes.iter().enumerate() {
            result.node_loads[k].node = *n;
        }
        for shape in &mut result.set_shapes {
            for p in &mut shape.points_mm {
                *p = *p + region.origin;
            }
        }
        for (n, _) in &mut result.set_nodes {
            *n = region.block_nodes[*n];
        }
        Ok(CutScore {
            wall,
            x_mm: point.x,
            y_mm: point.y,
            knife_deg: knife_rad.to_degrees().rem_euclid(180.0),
            nodes,
            damage,
            model: Model::Rapier,
            result,
            escalated: None,
        })
    }
}

/// Why the linear fast model cannot follow a plunge it simulated (`None`: it can): a
/// moment past the plastic moment (a linear model gives no permanent set) or a hold-down
/// force past friction (a linear foundation does not slide). Rapier on the hold-down
/// takes both: its hinges yield and its foundation slides.
pub fn beyond_linear(r: &PlungeResult) -> Option<&'static str> {
    if r.max_moment_ratio > 1.0 {
        Some("past the plastic moment")
    } else if r.slip_utilisation > 1.0 {
        Some("the hold-down slides")
    } else {
        None
    }
}

/// What one executed plunge did to the block, on the fast model.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlungeDamage {
    /// Index of the plunge in the run.
    pub plunge: usize,
    /// Each wall the blade crossed (not severed before), as the fast model saw its cut.
    pub walls: Vec<CutScore>,
    /// Walls the blade crossed that the model could not take (a cut at a node, …).
    pub unmodelled: Vec<(usize, String)>,
    /// Walls that earlier plunges left bent past yield, carried into this plunge's
    /// model in their new shape ([`carry_set`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub carried_set: Vec<usize>,
}

impl PlungeDamage {
    /// The worst damage of the plunge's walls (NaN if one did not converge).
    pub fn damage(&self) -> f64 {
        self.walls.iter().map(|w| w.damage).fold(0.0, |a, d| {
            if a.is_nan() || d.is_nan() {
                f64::NAN
            } else {
                a.max(d)
            }
        })
    }
}

/// Which model simulates a plunge.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlungeModel {
    /// The scorer's: a linear frame of twelve rings on the hold-down ([`super::fast`]),
    /// handing what it cannot follow to rapier on the hold-down
    /// ([`PhysicsScorer::simulate_escalating`]).
    #[default]
    Fast,
    /// Rapier, three rings, two segments a wall ([`RegionOptions::local`]).
    Local,
    /// Rapier, three rings, six segments a wall, fine at the cut ([`RegionOptions::patch`]).
    Patch,
    /// Rapier in the scorer's conditions: one ring of walls (three where the walls slide
    /// or yield), two segments a wall with Gauss hinges, on the scorer's hold-down, the
    /// block beyond out to the fast model's twelve rings as a linear frame condensed onto
    /// the region's edge ([`PhysicsScorer::simulate_held`]; without a hold-down, three
    /// rings and a free edge held against rigid motion).
    Held,
}

/// Steps over which the blade grows on the hold-down (each step there a static solve
/// from rest). Measured on three walls of a typical block, square and turned 0.35 rad
/// (midpoint hinges, four segments a wall, no far field): the same deflection and node
/// force as over 12 steps within 0.3 %, in two thirds of the steps.
pub const HELD_GROW_STEPS: usize = 4;

impl PlungeModel {
    /// The rapier region's options (`None` for the fast model); `hold_down` is the
    /// scorer's, for the held model.
    pub fn region_options(
        self,
        hold_down: Option<&super::fast::HoldDown>,
    ) -> Option<RegionOptions> {
        match self {
            PlungeModel::Fast => None,
            PlungeModel::Local => Some(RegionOptions::local()),
            PlungeModel::Patch => Some(RegionOptions::patch()),
            PlungeModel::Held => Some(RegionOptions::held(hold_down.cloned())),
        }
    }
}

/// A plunge as made: the knife point (block frame) and the blade's direction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlungeAt {
    pub at: Vec2,
    pub knife_rad: f64,
}

/// What one plunge meets: the walls it severs (its cutting edge crosses them and no plunge
/// before it severed them), with where it crosses each, and the walls severed before it.
struct Severing {
    crossed: Vec<(usize, Vec2)>,
    before: BTreeSet<usize>,
}

impl PhysicsScorer<'_> {
    /// What each plunge meets, in order.
    fn severing(&self, plunges: &[PlungeAt]) -> Vec<Severing> {
        let mut severed = BTreeSet::new();
        plunges
            .iter()
            .map(|p| {
                let (a, b) = self.knife.edge(p.at, p.knife_rad);
                let mut crossed: Vec<(usize, Vec2)> = Vec::new();
                for h in self.index.walls().crossings(a, b) {
                    if !severed.contains(&h.wall) && crossed.last().is_none_or(|c| c.0 != h.wall) {
                        crossed.push((h.wall, h.at));
                    }
                }
                let before = severed.clone();
                severed.extend(crossed.iter().map(|c| c.0));
                Severing { crossed, before }
            })
            .collect()
    }

    /// Simulates plunges in the order they are made: each severs every wall its cutting
    /// edge crosses, and each crossed wall is simulated on the block as the plunges before
    /// it left it (their walls cut through, carrying no load), or on the intact block when
    /// `independent`. The walls are simulated in parallel (rayon); `progress(done, total)`
    /// counts them. `cancelled` is asked between walls: when it says so, the walls not yet
    /// started are left out and `None` is returned.
    pub fn simulate_in_order(
        &self,
        plunges: &[PlungeAt],
        model: PlungeModel,
        independent: bool,
        progress: &(dyn Fn(usize, usize) + Sync),
        cancelled: &(dyn Fn() -> bool + Sync),
    ) -> Option<Vec<PlungeDamage>> {
        let severing = self.severing(plunges);
        let jobs: Vec<(usize, usize, Vec2)> = severing
            .iter()
            .enumerate()
            .flat_map(|(k, sv)| sv.crossed.iter().map(move |&(w, at)| (k, w, at)))
            .collect();
        let done = std::sync::atomic::AtomicUsize::new(0);
        let counted = |n: usize| {
            let n = done.fetch_add(n, std::sync::atomic::Ordering::Relaxed) + n;
            progress(n.min(jobs.len()), jobs.len());
        };
        let all: Vec<usize> = (0..jobs.len()).collect();
        let mut results = self.simulate_jobs(
            &jobs,
            &all,
            &severing,
            plunges,
            model,
            independent,
            &counted,
            cancelled,
        )?;
        // A plunge that left walls bent past yield: the plunges after it are simulated
        // again on the block as it left them (the set walls in their new shape, at rest
        // there), in order, one set at a time. Plans rarely leave any, so this costs
        // nothing on most.
        let mut carried: Option<Block> = None;
        let mut set_by: Vec<(usize, usize)> = Vec::new();
        let mut from_job = 0;
        loop {
            let next_set = (from_job..jobs.len())
                .filter(|_| !independent)
                .find(|&j| matches!(&results[j], Ok(s) if !s.result.set_shapes.is_empty()));
            let Some(j) = next_set else {
                break;
            };
            let k = jobs[j].0;
            let base = carried.as_ref().unwrap_or(self.index.block());
            let mut shapes = Vec::new();
            let mut nodes = Vec::new();
            for jj in j..jobs.len() {
                if jobs[jj].0 != k {
                    break;
                }
                if let Ok(s) = &results[jj] {
                    shapes.extend(s.result.set_shapes.iter().cloned());
                    nodes.extend(s.result.set_nodes.iter().copied());
                }
            }
            set_by.extend(shapes.iter().map(|s| (k, s.wall)));
            let next = carry_set(base, &shapes, &nodes);
            let later: Vec<usize> = (j..jobs.len()).filter(|&jj| jobs[jj].0 > k).collect();
            let again = self.on_block(&next).simulate_jobs(
                &jobs,
                &later,
                &severing,
                plunges,
                model,
                independent,
                &|_| {},
                cancelled,
            )?;
            for (jj, r) in later.iter().zip(again) {
                results[*jj] = r;
            }
            carried = Some(next);
            from_job = later.first().copied().unwrap_or(jobs.len());
        }
        let mut out: Vec<PlungeDamage> = (0..plunges.len())
            .map(|plunge| PlungeDamage {
                plunge,
                walls: Vec::new(),
                unmodelled: Vec::new(),
                carried_set: set_by
                    .iter()
                    .filter(|(k, _)| *k < plunge)
                    .map(|(_, w)| *w)
                    .collect(),
            })
            .collect();
        for (&(k, wall, _), r) in jobs.iter().zip(results) {
            match r {
                Ok(s) => out[k].walls.push(s),
                Err(e) => out[k].unmodelled.push((wall, e.to_string())),
            }
        }
        Some(out)
    }

    /// The jobs `which` of [`Self::simulate_in_order`] (plunge, wall, where), in
    /// parallel, on this scorer's block; `None` when cancelled.
    #[allow(clippy::too_many_arguments)]
    fn simulate_jobs(
        &self,
        jobs: &[(usize, usize, Vec2)],
        which: &[usize],
        severing: &[Severing],
        plunges: &[PlungeAt],
        model: PlungeModel,
        independent: bool,
        counted: &(dyn Fn(usize) + Sync),
        cancelled: &(dyn Fn() -> bool + Sync),
    ) -> Option<Vec<Result<CutScore, ScoreError>>> {
        let none = BTreeSet::new();
        let options = model.region_options(self.fast.hold_down.as_ref());
        let stop = std::sync::atomic::AtomicBool::new(false);
        let results: Vec<Option<Result<CutScore, ScoreError>>> = which
            .par_iter()
            .map(|&j| {
                let (k, wall, at) = jobs[j];
                if stop.load(std::sync::atomic::Ordering::Relaxed) || cancelled() {
                    stop.store(true, std::sync::atomic::Ordering::Relaxed);
                    return None;
                }
                let before = if independent {
                    &none
                } else {
                    &severing[k].before
                };
                let knife = plunges[k].knife_rad;
                let r = match &options {
                    None => self.simulate_escalating(wall, at, knife, before),
                    Some(_) if model == PlungeModel::Held => {
                        self.simulate_held(wall, at, knife, before)
                    }
                    Some(o) => self.simulate_after(wall, at, knife, o, before),
                };
                counted(1);
                Some(r)
            })
            .collect();
        if stop.load(std::sync::atomic::Ordering::Relaxed) {
            return None;
        }
        results.into_iter().collect()
    }
}

/// `block` as a plunge left it: each wall of `shapes` takes its new centre line, at rest
/// in it (a hinge past yield keeps its set and unloads to nothing: elastic–perfectly
/// plastic, so the bent wall is a wall drawn bent), and each node of `nodes` (block node,
/// displacement in mm) stays where the plunge left it, the walls meeting it redrawn to it
/// (a wall's points moved by its two ends' displacements, in proportion along it). A set
/// wall's shape ends on its nodes as they were left.
pub fn carry_set(block: &Block, shapes: &[SetShape], nodes: &[(usize, Vec2)]) -> Block {
    let mut out = block.clone();
    let finite = |p: &Vec2| p.x.is_finite() && p.y.is_finite();
    let mut moved = vec![Vec2::ZERO; block.nodes.len()];
    for &(n, d) in nodes {
        if n < moved.len() && finite(&d) {
            moved[n] = d;
            out.nodes[n] = block.nodes[n] + d;
        }
    }
    for w in &mut out.walls {
        let (da, db) = (moved[w.a], moved[w.b]);
        if da == Vec2::ZERO && db == Vec2::ZERO {
            continue;
        }
        let length = scenes::geom::polyline_length(&w.points).max(1e-12);
        let mut s = 0.0;
        let mut last = w.points[0];
        for p in &mut w.points {
            s += p.dist(last);
            last = *p;
            let t = (s / length).clamp(0.0, 1.0);
            *p = *p + da * (1.0 - t) + db * t;
        }
    }
    for sh in shapes {
        let Some(w) = out.walls.get_mut(sh.wall) else {
            continue;
        };
        if sh.points_mm.len() < 2 || !sh.points_mm.iter().all(finite) {
            continue;
        }
        let mut points = sh.points_mm.clone();
        let last = points.len() - 1;
        points[0] = out.nodes[w.a];
        points[last] = out.nodes[w.b];
        w.points = points;
    }
    out
}

impl PhysicsScorer<'_> {
    /// What the ranking is called (the plan records it).
    pub fn ranking_name(&self) -> &'static str {
        match self.ranking {
            PlungeModel::Held => "physics (rapier on the hold-down)",
            _ => "physics",
        }
    }

    /// A candidate place's rank, lower better: its simulated damage on the ranking's
    /// model. A place that cannot be simulated, or whose simulation did not settle, ranks
    /// behind every one that did (1000; the planner adds the penalties of the hard rules
    /// itself).
    pub fn rank(&self, wall: usize, point: Vec2, knife_rad: f64) -> f64 {
        let none = BTreeSet::new();
        let simulated = match self.ranking {
            PlungeModel::Held => self.simulate_held(wall, point, knife_rad, &none),
            _ => self.simulate_escalating(wall, point, knife_rad, &none),
        };
        match simulated {
            Ok(s) if s.damage.is_finite() => s.damage,
            _ => 1e3,
        }
    }
}

/// How far apart two models are over a sample of cuts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Agreement {
    /// What was compared with what.
    pub models: String,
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
    /// Seconds the reference model took per cut (each on one thread).
    pub reference_seconds_per_cut: f64,
    /// Each cut: peak deflection and larger node force on both models (fast first).
    pub per_cut: Vec<ComparedCut>,
}

/// One cut on both models.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ComparedCut {
    pub wall: usize,
    pub knife_deg: f64,
    pub converged: [bool; 2],
    pub deflection_mm: [f64; 2],
    pub node_force_n: [f64; 2],
}

fn agreement(models: String, pairs: &[(CutScore, CutScore)], cuts: usize, secs: f64) -> Agreement {
    let mut dd = Vec::new();
    let mut dn = Vec::new();
    let mut within = 0;
    let force = |x: &PlungeResult| x.node_loads.iter().map(|n| n.force_n).fold(0.0, f64::max);
    let per_cut = pairs
        .iter()
        .map(|(l, r)| ComparedCut {
            wall: l.wall,
            knife_deg: l.knife_deg,
            converged: [l.result.converged, r.result.converged],
            deflection_mm: [l.result.peak_deflection_mm, r.result.peak_deflection_mm],
            node_force_n: [force(&l.result), force(&r.result)],
        })
        .collect();
    for (l, r) in pairs {
        let (l, r) = (&l.result, &r.result);
        if !(l.converged && r.converged) {
            continue;
        }
        let rel = |x: f64, y: f64| (x - y).abs() / y.abs().max(1e-9);
        let d = rel(l.peak_deflection_mm, r.peak_deflection_mm);
        let n = rel(force(l), force(r));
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
        models,
        cuts,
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
        reference_seconds_per_cut: secs / cuts.max(1) as f64,
        per_cut,
    }
}

/// Runs `cuts` (wall, point, knife angle) on the fast model and on the rapier patch model
/// ([`RegionOptions::patch`]), on the region and edge both can model: the patch's rings,
/// the edge free and held against rigid motion, no hold-down (rapier has no foundation).
pub fn compare(scorer: &PhysicsScorer, cuts: &[(usize, Vec2, f64)]) -> Agreement {
    let patch = RegionOptions::patch();
    let fast = FastOptions::unheld(patch.rings);
    let none = BTreeSet::new();
    paired(
        format!(
            "fast vs rapier patch ({} rings, {} segments a wall, free edge, no hold-down)",
            patch.rings, patch.wall_segments
        ),
        cuts,
        |w, p, a| Ok(scorer.simulate_fast_with(w, p, a, &none, &fast)?.0),
        |w, p, a| scorer.simulate(w, p, a, &patch),
    )
}

/// Runs `cuts` on the scorer's fast model and on rapier on the hold-down
/// ([`PlungeModel::Held`]), both on the scorer's hold-down with the blade's contacts: the
/// same structure (rapier's rings, and beyond them the far field, linear on both), linear
/// and not.
pub fn compare_held(scorer: &PhysicsScorer, cuts: &[(usize, Vec2, f64)]) -> Agreement {
    let held = PlungeModel::Held
        .region_options(scorer.fast.hold_down.as_ref())
        .unwrap_or_else(RegionOptions::local);
    // With the far field rapier stands for the scorer's whole region; without, for its
    // own rings.
    let fast = if held.far_rings > held.rings {
        scorer.fast.clone()
    } else {
        FastOptions {
            rings: held.rings,
            ..scorer.fast.clone()
        }
    };
    let none = BTreeSet::new();
    paired(
        format!(
            "fast ({} rings) vs rapier on the hold-down ({} rings, {} where the walls slide or yield, {} segments a wall, the far field to {} rings condensed onto its edge, the scorer's hold-down)",
            fast.rings,
            held.rings,
            super::region::HELD_RINGS_WIDE.max(held.rings),
            held.wall_segments,
            held.far_rings.max(held.rings)
        ),
        cuts,
        |w, p, a| Ok(scorer.simulate_fast_with(w, p, a, &none, &fast)?.0),
        |w, p, a| scorer.simulate_held(w, p, a, &none),
    )
}

/// Runs every cut on `model` and on `reference`, timing the reference, and measures how
/// far apart they are (cuts either cannot take are left out).
fn paired(
    models: String,
    cuts: &[(usize, Vec2, f64)],
    model: impl Fn(usize, Vec2, f64) -> Result<CutScore, ScoreError> + Sync,
    reference: impl Fn(usize, Vec2, f64) -> Result<CutScore, ScoreError> + Sync,
) -> Agreement {
    // In parallel (rayon): the reference takes seconds a cut.
    let done: Vec<(CutScore, CutScore, f64)> = cuts
        .par_iter()
        .filter_map(|&(w, p, a)| {
            let l = model(w, p, a).ok()?;
            let t0 = std::time::Instant::now();
            let r = reference(w, p, a).ok()?;
            Some((l, r, t0.elapsed().as_secs_f64()))
        })
        .collect();
    let secs = done.iter().map(|d| d.2).sum();
    let pairs: Vec<(CutScore, CutScore)> = done.into_iter().map(|(l, r, _)| (l, r)).collect();
    agreement(models, &pairs, cuts.len(), secs)
}

/// Runs `cuts` on the scorer's fast model and on the same with twice the rings and
/// elements a third as long: what the far field and the discretisation it leaves out are
/// worth.
pub fn compare_far_field(scorer: &PhysicsScorer, cuts: &[(usize, Vec2, f64)]) -> Agreement {
    let big = FastOptions {
        rings: 2 * scorer.fast.rings,
        element_mm: (scorer.fast.element_mm / 3.0).min(1.0),
        ..scorer.fast.clone()
    };
    let none = BTreeSet::new();
    paired(
        format!(
            "fast ({} rings) vs fast with {} rings and elements of {:.2} mm",
            scorer.fast.rings, big.rings, big.element_mm
        ),
        cuts,
        |w, p, a| Ok(scorer.simulate_fast_with(w, p, a, &none, &scorer.fast)?.0),
        |w, p, a| Ok(scorer.simulate_fast_with(w, p, a, &none, &big)?.0),
    )
}
