//! `node-distance`: why the physics scorer places a cut where it does along a wall. One
//! square plunge at each distance from a node (0.5 … 5 mm) into an inner single wall of a
//! regular block, the damage measure and each of its terms against the distance.

use crate::error::{refuse, write_file};
use crate::progress::{Progress, Step};
use crate::{Error, Result};
use physics::plunge::Knife;
use physics::scorer::CutScore;
use scenes::generate::Preset;
use scenes::geom::Vec2;
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;
use std::path::PathBuf;

/// The sweep to run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NodeDistanceRequest {
    pub preset: Preset,
    pub seed: u64,
    /// Nearest and farthest distance from node a, mm, and the step.
    pub from_mm: f64,
    pub to_mm: f64,
    pub step_mm: f64,
    /// The blade turned from square to the wall, degrees.
    pub turn_deg: f64,
    /// Also run each plunge on rapier on the hold-down (the scorer's conditions, with the
    /// same blade faces).
    pub rapier: bool,
    /// The hold-down the fast model stands on.
    pub hold_down: crate::settings::HoldDownRequest,
    /// The rows as CSV, and the plot (.svg or .png).
    pub csv: Option<PathBuf>,
    pub plot: Option<PathBuf>,
}

impl Default for NodeDistanceRequest {
    fn default() -> Self {
        NodeDistanceRequest {
            preset: Preset::Regular,
            seed: 1,
            from_mm: 0.5,
            to_mm: 5.0,
            step_mm: 0.25,
            turn_deg: 0.0,
            rapier: false,
            hold_down: Default::default(),
            csv: None,
            plot: None,
        }
    }
}

/// One distance.
#[derive(Clone, Debug, Serialize)]
pub struct DistanceRow {
    pub distance_mm: f64,
    /// The scorer's damage and its three terms (fast model).
    pub damage: f64,
    pub bond_term: f64,
    pub set_term: f64,
    pub collateral_term: f64,
    /// Which node's bond is the worse one: "near" or "far".
    pub worst_bond: &'static str,
    /// The blade's push on the near and the far piece, N.
    pub near_push_n: f64,
    pub far_push_n: f64,
    /// What reaches each bond (the damage's bond term): the rest of the push goes into the
    /// hold-down's friction under the piece, N; the near bond's moment, N·mm.
    pub near_bond_force_n: f64,
    pub far_bond_force_n: f64,
    pub near_bond_moment_n_mm: f64,
    pub far_bond_moment_n_mm: f64,
    pub peak_deflection_mm: f64,
    /// How far the intact wall gives there under 1 N across it before the blade severs it,
    /// µm/N: in its surroundings on the hold-down (fast model), and between rigid nodes
    /// (the clamped-clamped closed form a³b³/3EIL³). Not part of the damage yet.
    pub intact_compliance_um_per_n: f64,
    pub clamped_compliance_um_per_n: f64,
    /// Rapier's damage on the hold-down, when asked for.
    pub rapier_damage: Option<f64>,
    /// The knife's force on its plunge from this wall (cutting edge and faces' friction),
    /// N, and the faces' plan-view friction on the cut ends, N.
    pub knife_force_n: f64,
    pub face_friction_n: f64,
}

/// The sweep's rows and what they say.
#[derive(Clone, Debug, Serialize)]
pub struct NodeDistanceReport {
    pub wall: usize,
    pub wall_length_mm: f64,
    pub rows: Vec<DistanceRow>,
    /// Where the damage is least, mm from the node.
    pub least_damage_at_mm: f64,
    /// The term that grows fastest toward the node (what pushes a cut away from it;
    /// "none" where every term falls toward it).
    pub dominant_term_near_node: &'static str,
    /// The hold-down's foundation under every wall, N/mm² (friction that holds a piece).
    pub foundation_n_per_mm2: f64,
    pub seconds: f64,
    /// The plots written: damage, and the intact wall's compliance.
    pub plots: Vec<PathBuf>,
}

/// An inner single wall of the block: the nearest to the centre longer than 6 mm.
fn inner_wall(block: &scenes::Block) -> Option<usize> {
    let c = scenes::geom::centroid(&block.outline);
    (0..block.walls.len())
        .filter(|&w| !block.walls[w].double && block.walls[w].length_mm() > 6.0)
        .min_by(|&x, &y| {
            let d = |w: usize| block.walls[w].points[0].dist(c);
            d(x).total_cmp(&d(y))
        })
}

/// Runs the sweep.
pub fn node_distance(
    r: &NodeDistanceRequest,
    progress: &dyn Progress,
) -> Result<NodeDistanceReport> {
    if !(r.from_mm > 0.0 && r.to_mm > r.from_mm && r.step_mm > 0.0 && r.to_mm <= 20.0) {
        refuse!(
            "--from-mm {}, --to-mm {}, --step-mm {}: give 0 < from < to ≤ 20 and a step above 0",
            r.from_mm,
            r.to_mm,
            r.step_mm
        );
    }
    if !(r.turn_deg.is_finite() && r.turn_deg.abs() < 60.0) {
        refuse!(
            "--turn-deg {}: give an angle under 60° from square",
            r.turn_deg
        );
    }
    let block = scenes::generate::generate(&r.preset.params(), 200.0, 200.0, r.seed)?.block;
    let Some(wall) = inner_wall(&block) else {
        refuse!("the generated block has no single wall longer than 6 mm near its centre");
    };
    let w = &block.walls[wall];
    let length = w.length_mm();
    if r.to_mm >= length - 0.5 {
        refuse!(
            "--to-mm {}: the wall is {length:.1} mm long; stay 0.5 mm short of its far node",
            r.to_mm
        );
    }
    let sc = r.hold_down.scorer(&block, Knife::default())?;
    let ei = physics::Section::of(&sc.material, block.foil_mm, block.height_mm, false).ei_n_mm2;
    let n = ((r.to_mm - r.from_mm) / r.step_mm + 1e-9).floor() as usize + 1;
    let step = Step::new(progress, "plunging along the wall", Some(n as u64));
    let t0 = std::time::Instant::now();
    let mut rows = Vec::new();
    let mut foundation = 0.0;
    for i in 0..n {
        let d = r.from_mm + i as f64 * r.step_mm;
        let (p, t): (Vec2, Vec2) = physics::network::point_at(&w.points, d);
        let knife = t.perp().angle() + r.turn_deg.to_radians();
        let (s, sur, fp): (CutScore, _, _) = sc
            .simulate_fast_with(wall, p, knife, &Default::default(), &sc.fast)
            .map_err(|e| Error::Request(format!("the plunge {d} mm from the node: {e}")))?;
        // The arc length from node a of the place (d from the nearer node a).
        let intact = physics::fast::intact_compliance_mm_per_n(&sur, &block, &sc.material, d)
            .map_err(|e| Error::Request(format!("the intact wall {d} mm from the node: {e}")))?;
        foundation = sur.foundation_n_per_mm2();
        let clamped = physics::beam::clamped_clamped_deflection_at_load(1.0, d, length, ei);
        let res = &s.result;
        // The node nearer the plunge is node a of the wall (distance d from it).
        let (near, far) = (&res.node_loads[0], &res.node_loads[1]);
        let near_is_a = s.nodes[0] == w.a;
        let (near, far) = if near_is_a { (near, far) } else { (far, near) };
        let push = |k: usize| fp.blade_push[if near_is_a { k } else { 1 - k }].0.norm();
        let set_term = (res.max_moment_ratio - 1.0).max(0.0);
        let collateral_term = res.max_collateral_n() / sc.weights.collateral_n;
        let rapier_damage = if r.rapier {
            Some(
                sc.simulate_held(wall, p, knife, &Default::default())
                    .map_err(|e| {
                        Error::Request(format!("the rapier plunge {d} mm from the node: {e}"))
                    })?
                    .damage,
            )
        } else {
            None
        };
        rows.push(DistanceRow {
            distance_mm: d,
            damage: s.damage,
            bond_term: res.max_bond_utilisation(),
            set_term,
            collateral_term,
            worst_bond: if near.utilisation >= far.utilisation {
                "near"
            } else {
                "far"
            },
            near_push_n: push(0),
            near_bond_moment_n_mm: near.moment_n_mm,
            far_bond_moment_n_mm: far.moment_n_mm,
            far_push_n: push(1),
            near_bond_force_n: near.force_n,
            far_bond_force_n: far.force_n,
            peak_deflection_mm: res.peak_deflection_mm,
            intact_compliance_um_per_n: 1e3 * intact,
            clamped_compliance_um_per_n: 1e3 * clamped,
            rapier_damage,
            knife_force_n: res.knife_force_n,
            face_friction_n: res.face_friction_n,
        });
        step.set(i as u64 + 1);
    }
    drop(step);
    let least = rows
        .iter()
        .filter(|r| r.damage.is_finite())
        .min_by(|a, b| a.damage.total_cmp(&b.damage))
        .map_or(f64::NAN, |r| r.distance_mm);
    let dominant = match (rows.first(), rows.last()) {
        (Some(a), Some(b)) => {
            let grow = [
                ("bond", a.bond_term - b.bond_term),
                ("permanent set", a.set_term - b.set_term),
                ("collateral", a.collateral_term - b.collateral_term),
            ];
            grow.iter()
                .filter(|g| g.1 > 0.0)
                .max_by(|x, y| x.1.total_cmp(&y.1))
                .map_or("none", |g| g.0)
        }
        _ => "none",
    };
    let mut report = NodeDistanceReport {
        wall,
        wall_length_mm: length,
        rows,
        least_damage_at_mm: least,
        dominant_term_near_node: dominant,
        foundation_n_per_mm2: foundation,
        seconds: t0.elapsed().as_secs_f64(),
        plots: Vec::new(),
    };
    if let Some(p) = &r.csv {
        let header: Vec<&str> = "distance_mm,damage,bond_term,set_term,collateral_term,worst_bond,near_push_n,far_push_n,near_bond_force_n,far_bond_force_n,near_bond_moment_n_mm,far_bond_moment_n_mm,peak_deflection_mm,intact_compliance_um_per_n,clamped_compliance_um_per_n,rapier_damage,knife_force_n,face_friction_n".split(',').collect();
        let csv = crate::table::csv_text(
            &header,
            report.rows.iter().map(|row| {
                vec![
                    row.distance_mm.to_string(),
                    format!("{:.6}", row.damage),
                    format!("{:.6}", row.bond_term),
                    format!("{:.6}", row.set_term),
                    format!("{:.6}", row.collateral_term),
                    row.worst_bond.to_string(),
                    format!("{:.6}", row.near_push_n),
                    format!("{:.6}", row.far_push_n),
                    format!("{:.6}", row.near_bond_force_n),
                    format!("{:.6}", row.far_bond_force_n),
                    format!("{:.6}", row.near_bond_moment_n_mm),
                    format!("{:.6}", row.far_bond_moment_n_mm),
                    format!("{:.6}", row.peak_deflection_mm),
                    format!("{:.4}", row.intact_compliance_um_per_n),
                    format!("{:.4}", row.clamped_compliance_um_per_n),
                    row.rapier_damage
                        .map_or(String::new(), |d| format!("{d:.6}"))
                        .to_string(),
                    format!("{:.6}", row.knife_force_n),
                    format!("{:.6}", row.face_friction_n),
                ]
            }),
        )?;
        write_file(p, csv)?;
    }
    if let Some(p) = &r.plot {
        let line = |f: &dyn Fn(&DistanceRow) -> f64| -> Vec<(f64, f64)> {
            report
                .rows
                .iter()
                .filter(|r| f(r).is_finite())
                .map(|r| (r.distance_mm, f(r)))
                .collect()
        };
        let mut series = vec![
            ("damage (fast model)", "#d7191c", line(&|r| r.damage)),
            ("bond utilisation", "#1f5fbf", line(&|r| r.bond_term)),
            ("permanent set (M/Mp − 1)", "#fdae61", line(&|r| r.set_term)),
            ("collateral / unit", "#1a9641", line(&|r| r.collateral_term)),
        ];
        if r.rapier {
            series.push((
                "damage (rapier on the hold-down)",
                "#7b3294",
                line(&|r| r.rapier_damage.unwrap_or(f64::NAN)),
            ));
        }
        let damage_svg = render::plot::line_plot_svg(
            &format!(
                "A plunge {}° from square, {:.1} mm single wall: damage by distance from the node",
                r.turn_deg, length
            ),
            "distance from the node, mm",
            "damage and its terms",
            &series,
        );
        let compliance_svg = render::plot::line_plot_svg(
            "The intact wall before the blade severs it: its give under 1 N across it",
            "distance from the node, mm",
            "compliance, µm/N",
            &[
                (
                    "in its surroundings on the hold-down (fast model)",
                    "#1f5fbf",
                    line(&|r| r.intact_compliance_um_per_n),
                ),
                (
                    "between rigid nodes (a³b³/3EIL³)",
                    "#d7191c",
                    line(&|r| r.clamped_compliance_um_per_n),
                ),
            ],
        );
        let stem = p.file_stem().map_or_else(
            || "node-distance".into(),
            |s| s.to_string_lossy().into_owned(),
        );
        let png = p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png"));
        let second = p.with_file_name(format!(
            "{stem}-compliance.{}",
            if png { "png" } else { "svg" }
        ));
        for (path, svg) in [(p.clone(), damage_svg), (second, compliance_svg)] {
            if png {
                write_file(&path, render::svg_to_png(&svg)?)?;
            } else {
                write_file(&path, svg)?;
            }
            report.plots.push(path);
        }
    }
    Ok(report)
}

impl std::fmt::Display for NodeDistanceReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let rapier = self.rows.iter().any(|r| r.rapier_damage.is_some());
        let mut t = format!(
            "plunges along wall {} ({:.1} mm, single) of a regular block, fast model, in {:.1} s\n  from node  damage  bond   set    collat.  blade's push N   through the bonds N   intact / clamped µm/N{}\n             near / far          near / far\n",
            self.wall,
            self.wall_length_mm,
            self.seconds,
            if rapier { "   rapier damage" } else { "" }
        );
        for r in &self.rows {
            let _ = writeln!(
                t,
                "  {:5.2} mm  {:6.3}  {:5.3}  {:5.3}  {:6.3}   {:5.3} / {:5.3}    {:5.3} / {:5.3}      {:6.2} / {:6.2}{}",
                r.distance_mm,
                r.damage,
                r.bond_term,
                r.set_term,
                r.collateral_term,
                r.near_push_n,
                r.far_push_n,
                r.near_bond_force_n,
                r.far_bond_force_n,
                r.intact_compliance_um_per_n,
                r.clamped_compliance_um_per_n,
                r.rapier_damage.map_or(String::new(), |d| format!("   {d:6.3}"))
            );
        }
        let toward = if self.dominant_term_near_node == "none" {
            "no term grows toward the node".to_string()
        } else {
            format!(
                "toward the node the {} term grows most",
                self.dominant_term_near_node
            )
        };
        let _ = writeln!(
            t,
            "  least damage at {:.2} mm from the node; {toward}",
            self.least_damage_at_mm
        );
        if let (Some(r), Some(last)) = (self.rows.first(), self.rows.last()) {
            let _ = writeln!(
                t,
                "  at {:.2} mm the blade pushes the far piece {:.3} N harder than the near one, and {:.3} N of that reaches the bond: the rest is the hold-down's friction under the longer piece (foundation {:.3} N/mm², peak deflection {:.4} mm)",
                r.distance_mm,
                r.far_push_n - r.near_push_n,
                r.far_bond_force_n - r.near_bond_force_n,
                self.foundation_n_per_mm2,
                r.peak_deflection_mm
            );
            let _ = writeln!(
                t,
                "  the bonds' moments: near {:.3} / far {:.3} N·mm at {:.2} mm, {:.3} / {:.3} N·mm at {:.2} mm",
                r.near_bond_moment_n_mm,
                r.far_bond_moment_n_mm,
                r.distance_mm,
                last.near_bond_moment_n_mm,
                last.far_bond_moment_n_mm,
                last.distance_mm
            );
        }
        if let (Some(r), Some(last)) = (self.rows.first(), self.rows.last()) {
            let _ = writeln!(
                t,
                "  the knife's force from the wall: {:.3} N at {:.2} mm, {:.3} N at {:.2} mm (cutting edge and faces); the faces' friction across: {:.3} / {:.3} N",
                r.knife_force_n,
                r.distance_mm,
                last.knife_force_n,
                last.distance_mm,
                r.face_friction_n,
                last.face_friction_n
            );
        }
        for p in &self.plots {
            let _ = writeln!(t, "  plot {}", p.display());
        }
        f.write_str(&t)
    }
}
