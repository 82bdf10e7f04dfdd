//! What a scan found ([`ScanMap`], the frames merged), which of its walls are double,
//! and the block map made of it (the outline follows the cells recognised whole, other
//! faces inside it are unknown).

use scenes::geom::Vec2;
use scenes::Block;
use serde::Serialize;
use std::collections::HashMap;

/// What a scan found, machine frame.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ScanMap {
    pub nodes: Vec<Vec2>,
    /// (node, node, width mm, double)
    pub walls: Vec<(usize, usize, f64, bool)>,
    pub frames: usize,
    /// Frames left out because they were out of focus (their area is unknown unless
    /// another frame saw it).
    pub out_of_focus: Vec<usize>,
    /// How the frames were registered (corrections all zero when registration is off).
    #[serde(skip)]
    pub registration: crate::registration::Registration,
    /// The area covered by frames (where nodes are trusted: with
    /// [`crate::scan::ScanOptions::take_within_mm`], the squares inside the frames' discs), machine frame.
    pub covered_lo: Vec2,
    pub covered_hi: Vec2,
}

#[derive(Debug, thiserror::Error)]
pub enum MapError {
    #[error("the scanned map is not a valid block map: {0}")]
    Invalid(String),
    #[error("the scan recognised no whole cell ({nodes} nodes, {walls} walls): scan a larger region, or check the light and focus")]
    NoCells { nodes: usize, walls: usize },
}

/// The scan as a block map (the generator's JSON), in machine coordinates: straight walls
/// between the nodes found. The outline is the boundary of the cells recognised whole
/// (following their walls); faces inside it that are not cells (a wall or a frame not
/// recognised) are the map's unknown regions. Nodes and walls outside the outline, and the
/// ends of walls cut by the block's edge, are not in the map.
///
/// `frame_origin` is the machine position of the map's origin: zero for a map in machine
/// coordinates, the block origin for one in the block frame.
pub fn to_block(
    map: &ScanMap,
    height_mm: f64,
    foil_mm: f64,
    frame_origin: Vec2,
) -> Result<Block, MapError> {
    let mut map = map.clone();
    for p in &mut map.nodes {
        *p = *p - frame_origin;
    }
    map.covered_lo = map.covered_lo - frame_origin;
    map.covered_hi = map.covered_hi - frame_origin;
    let map = &map;
    let (lo, hi) = (map.covered_lo, map.covered_hi);
    let wall = |a: usize, b: usize, double: bool| scenes::Wall {
        a,
        b,
        double,
        points: vec![map.nodes[a].rounded(1e-4), map.nodes[b].rounded(1e-4)],
        thickness_mm: if double { 2.0 * foil_mm } else { foil_mm },
    };
    let mut all = Block {
        nodes: map.nodes.iter().map(|p| p.rounded(1e-4)).collect(),
        walls: map
            .walls
            .iter()
            .map(|&(a, b, _, double)| wall(a, b, double))
            .collect(),
        height_mm,
        foil_mm,
        ..Block::empty(vec![lo, Vec2::new(hi.x, lo.y), hi, Vec2::new(lo.x, hi.y)])
    };
    // Faces much larger than a cell are two or more cells with a wall not seen: unknown.
    let mut cells = scenes::cells::cells_with_degree(&all, 2);
    let mut areas: Vec<f64> = cells.iter().map(|c| c.area_mm2).collect();
    areas.sort_by(f64::total_cmp);
    let typical = areas.get(areas.len() / 2).copied().unwrap_or(0.0);
    cells.retain(|c| c.area_mm2 <= 1.6 * typical);
    let rings = scenes::cells::cell_cover(&all, &cells);
    let outline = rings
        .iter()
        .filter(|r| scenes::geom::signed_area(r) > 0.0)
        .max_by(|a, b| scenes::geom::signed_area(a).total_cmp(&scenes::geom::signed_area(b)))
        .cloned()
        .ok_or(MapError::NoCells {
            nodes: map.nodes.len(),
            walls: map.walls.len(),
        })?;
    let unknown: Vec<Vec<Vec2>> = rings
        .into_iter()
        .filter(|r| scenes::geom::signed_area(r) < 0.0)
        .filter(|r| scenes::geom::point_in_polygon(scenes::geom::centroid(r), &outline))
        .map(|mut r| {
            r.reverse();
            r
        })
        .collect();
    // Keep what lies on or inside the outline.
    let on_or_in = |p: Vec2| {
        scenes::geom::point_in_polygon(p, &outline)
            || scenes::geom::distance_to_polygon_boundary(p, &outline) <= 1e-6
    };
    let keep_node: Vec<bool> = all.nodes.iter().map(|p| on_or_in(*p)).collect();
    let walls: Vec<(usize, usize, bool)> = map
        .walls
        .iter()
        .filter(|w| {
            keep_node[w.0] && keep_node[w.1] && on_or_in(all.nodes[w.0].lerp(all.nodes[w.1], 0.5))
        })
        .map(|w| (w.0, w.1, w.3))
        .collect();
    let mut used = vec![false; map.nodes.len()];
    for &(a, b, _) in &walls {
        used[a] = true;
        used[b] = true;
    }
    let mut index = vec![usize::MAX; map.nodes.len()];
    let mut nodes = Vec::new();
    for i in (0..map.nodes.len()).filter(|&i| used[i]) {
        index[i] = nodes.len();
        nodes.push(map.nodes[i].rounded(1e-4));
    }
    all.walls = walls
        .iter()
        .map(|&(a, b, double)| scenes::Wall {
            a: index[a],
            b: index[b],
            ..wall(a, b, double)
        })
        .collect();
    all.nodes = nodes;
    all.outline = outline.iter().map(|p| p.rounded(1e-4)).collect();
    all.unknown = unknown
        .into_iter()
        .map(|r| r.iter().map(|p| p.rounded(1e-4)).collect())
        .collect();
    all.source = Some(serde_json::json!({ "scanned": {
        "frames": map.frames,
        "covered_mm": [[lo.x, lo.y], [hi.x, hi.y]],
    } }));
    let problems = all.problems();
    if let Some(p) = problems.first() {
        return Err(MapError::Invalid(format!(
            "{p} ({} problems)",
            problems.len()
        )));
    }
    Ok(all)
}

/// Which walls (node, node, width mm) are double. Of a cell's six walls the two along L
/// are double (two foils bonded), and all the bond lines between the same two strips are
/// collinear: double walls lie on straight lines along L, alternating with cells. So a
/// wall along L (within 20°) that is collinear with another wall along L (the line
/// between their midpoints within 4° of both, within 50 mm) is on a bond line and double,
/// however wide it was seen: matte foil under a dome glows on a double wall's faces as on
/// a single one's, and the widths of the two kinds overlap. A wall along L with no such
/// partner in view (the end of a bond line at the edge of the scan) is double only when it
/// is plainly as wide as two foils (1.6× the typical width).
pub fn classify_double(
    nodes: &[Vec2],
    walls: &[(usize, usize, f64)],
    ribbon_deg: f64,
) -> Vec<bool> {
    let mut widths: Vec<f64> = walls.iter().map(|w| w.2).collect();
    widths.sort_by(f64::total_cmp);
    // Most walls are single: a third of the way up the widths is a single wall's.
    let single = widths.get(widths.len() / 3).copied().unwrap_or(0.0);
    let ribbon = Vec2::from_angle(ribbon_deg.to_radians());
    let dir = |k: usize| (nodes[walls[k].1] - nodes[walls[k].0]).normalized();
    let mid = |k: usize| nodes[walls[k].0].lerp(nodes[walls[k].1], 0.5);
    let along: Vec<bool> = (0..walls.len())
        .map(|k| dir(k).dot(ribbon).abs() > 20f64.to_radians().cos())
        .collect();
    // The walls along L by a coarse grid of their midpoints, to find partners nearby.
    let cell = 50.0;
    let mut grid: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
    for k in (0..walls.len()).filter(|&k| along[k]) {
        let m = mid(k);
        grid.entry(((m.x / cell).floor() as i64, (m.y / cell).floor() as i64))
            .or_default()
            .push(k);
    }
    let limit = 4f64.to_radians().sin();
    let on_a_bond_line = |k: usize| {
        let (m, d) = (mid(k), dir(k));
        let (gx, gy) = ((m.x / cell).floor() as i64, (m.y / cell).floor() as i64);
        (-1..=1).any(|dx| {
            (-1..=1).any(|dy| {
                grid.get(&(gx + dx, gy + dy))
                    .into_iter()
                    .flatten()
                    .any(|&o| {
                        let between = mid(o) - m;
                        let far = between.norm();
                        o != k
                            && far > 1.0
                            && far < cell
                            && d.cross(dir(o)).abs() < limit
                            && d.cross(between * (1.0 / far)).abs() < limit
                    })
            })
        })
    };
    (0..walls.len())
        .map(|k| along[k] && (on_a_bond_line(k) || walls[k].2 > 1.6 * single))
        .collect()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn double_walls_lie_along_l_on_a_line_with_another_or_alone_twice_as_wide() {
        // A bond line at y = 0 (walls 0–1, 2–3, wide), a single wall across (4–5), a wide
        // wall along L alone at y = 7 (6–7, 1.4× wide: no partner, not wide enough alone),
        // one alone but twice as wide (8–9), and a wall seen no wider than a single one on
        // the bond line at y = 0 (10–11: matte foil under a dome).
        let nodes = vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(10.0, 0.2),
            Vec2::new(30.0, 0.6),
            Vec2::new(40.0, 0.8),
            Vec2::new(15.0, 2.0),
            Vec2::new(20.0, 10.0),
            Vec2::new(60.0, 7.0),
            Vec2::new(70.0, 7.0),
            Vec2::new(60.0, 30.0),
            Vec2::new(70.0, 30.0),
            Vec2::new(55.0, 1.2),
            Vec2::new(65.0, 1.4),
        ];
        let mut walls = vec![
            (0, 1, 0.2),
            (2, 3, 0.21),
            (4, 5, 0.1),
            (6, 7, 0.14),
            (8, 9, 0.2),
            (10, 11, 0.1),
        ];
        // Enough single walls to set the typical width.
        for _ in 0..10 {
            walls.push((4, 5, 0.1));
        }
        let d = classify_double(&nodes, &walls, 0.0);
        assert_eq!(&d[..6], &[true, true, false, false, true, true]);
        // Alone, the same narrow wall along L is single.
        let alone = [(0, 1, 0.1), (4, 5, 0.1), (4, 5, 0.1)];
        assert_eq!(classify_double(&nodes, &alone, 0.0), vec![false; 3]);
        // Turned 30°: nothing lies along L any more.
        assert!(classify_double(&nodes, &walls, 30.0).iter().all(|x| !x));
    }
}
