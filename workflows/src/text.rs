//! Pieces of the reports' text that several reports share.

use scenes::stats::{BlockStats, Distribution};
use std::fmt::Write as _;

fn dist_line(name: &str, d: &Distribution, unit: &str) -> String {
    format!(
        "  {name:<12} mean {:>7.2} {unit}  sd {:>6.2}  min {:>7.2}  p5 {:>7.2}  median {:>7.2}  p95 {:>7.2}  max {:>7.2}\n",
        d.mean, d.std, d.min, d.p05, d.p50, d.p95, d.max
    )
}

/// A block's figures in a few lines.
pub fn stats_text(s: &BlockStats) -> String {
    let mut t = String::new();
    let _ = writeln!(
        t,
        "  {} nodes, {} walls ({} double: {:.1} %), {} cells, {} crushed cells",
        s.nodes,
        s.walls,
        s.double_walls,
        100.0 * s.double_wall_fraction,
        s.cells,
        s.crushed_cells
    );
    let _ = writeln!(
        t,
        "  nodes joining 1/2/3 walls: {}/{}/{}; outline {:.0} × {:.0} mm, {:.3} m², {} clean edge(s)",
        s.node_degree_counts[1],
        s.node_degree_counts[2],
        s.node_degree_counts[3],
        s.bbox_mm[2] - s.bbox_mm[0],
        s.bbox_mm[3] - s.bbox_mm[1],
        s.outline_area_mm2 * 1e-6,
        s.clean_edges
    );
    t.push_str(&dist_line("cell area", &s.cell_area_mm2, "mm²"));
    t.push_str(&dist_line("cell angle", &s.cell_angle_deg, "°  "));
    t
}
