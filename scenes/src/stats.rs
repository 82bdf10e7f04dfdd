//! Statistics of a block map: what a person checks before trusting a block.

use crate::block::Block;
use crate::cells::cells;
use crate::geom::{bounding_box, signed_area};
use serde::Serialize;

/// Summary of a sample: mean, spread and percentiles.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Distribution {
    pub count: usize,
    pub mean: f64,
    pub std: f64,
    pub min: f64,
    pub p05: f64,
    pub p50: f64,
    pub p95: f64,
    pub max: f64,
}

impl Distribution {
    pub fn of(values: &[f64]) -> Distribution {
        if values.is_empty() {
            return Distribution {
                count: 0,
                mean: f64::NAN,
                std: f64::NAN,
                min: f64::NAN,
                p05: f64::NAN,
                p50: f64::NAN,
                p95: f64::NAN,
                max: f64::NAN,
            };
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n;
        let q = |p: f64| v[((p * (n - 1.0)).round() as usize).min(v.len() - 1)];
        Distribution {
            count: v.len(),
            mean,
            std: var.sqrt(),
            min: v[0],
            p05: q(0.05),
            p50: q(0.5),
            p95: q(0.95),
            max: v[v.len() - 1],
        }
    }
}

/// Figures of a block map.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct BlockStats {
    pub nodes: usize,
    pub walls: usize,
    pub double_walls: usize,
    /// Double walls over all walls.
    pub double_wall_fraction: f64,
    /// Nodes joining 1, 2, 3 walls (the first two only at the block's edge).
    pub node_degree_counts: [usize; 4],
    pub cells: usize,
    pub cell_area_mm2: Distribution,
    pub cell_angle_deg: Distribution,
    /// Cells whose area is under 80 % of the median: crushed (dents).
    pub crushed_cells: usize,
    pub outline_area_mm2: f64,
    pub bbox_mm: [f64; 4],
    pub clean_edges: usize,
}

impl BlockStats {
    pub fn of(block: &Block) -> BlockStats {
        let cs = cells(block);
        let areas: Vec<f64> = cs.iter().map(|c| c.area_mm2).collect();
        let angles: Vec<f64> = cs.iter().filter_map(|c| c.angle_deg(block)).collect();
        let area = Distribution::of(&areas);
        let crushed = areas.iter().filter(|&&a| a < 0.8 * area.p50).count();
        let double = block.walls.iter().filter(|w| w.double).count();
        let mut deg = [0usize; 4];
        for d in block.node_degrees() {
            deg[d.min(3)] += 1;
        }
        let (lo, hi) = bounding_box(block.outline.iter().copied()).unwrap_or_default();
        BlockStats {
            nodes: block.nodes.len(),
            walls: block.walls.len(),
            double_walls: double,
            double_wall_fraction: if block.walls.is_empty() {
                0.0
            } else {
                double as f64 / block.walls.len() as f64
            },
            node_degree_counts: deg,
            cells: cs.len(),
            cell_area_mm2: area,
            cell_angle_deg: Distribution::of(&angles),
            crushed_cells: crushed,
            outline_area_mm2: signed_area(&block.outline).abs(),
            bbox_mm: [lo.x, lo.y, hi.x, hi.y],
            clean_edges: block.clean_edges.len(),
        }
    }
}
