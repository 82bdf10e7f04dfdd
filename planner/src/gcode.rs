//! G-code for a gantry with a rotary knife head: straight moves only, every move with an
//! explicit A word (several controllers interpolate a rotary axis badly along arcs).
//!
//! Head kinematics: the knife sits `knife_offset_mm` from the rotation axis (at A = 0), so
//! the X/Y written for a cut is `knife point − R(A)·offset`. Z = 0 is the block's top
//! face; a plunge goes through the block's height into the backing.

use crate::plan::Plan;
use crate::settings::{Dialect, MachineSettings};
use scenes::geom::Vec2;
use std::fmt::Write as _;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GcodeError {
    #[error("cut {cut} (wall {wall}) needs the head at X {x:.3} Y {y:.3}, outside the machine's travel 0..{max_x} × 0..{max_y} mm; move the block (machine.block_origin_mm) or the part")]
    OutsideTravel {
        cut: usize,
        wall: usize,
        x: f64,
        y: f64,
        max_x: f64,
        max_y: f64,
    },
    #[error("the plunge to Z {z:.3} mm (block height {height} mm + backing {backing} mm) is below the machine's lowest Z {z_min} mm")]
    TooDeep {
        z: f64,
        height: f64,
        backing: f64,
        z_min: f64,
    },
    #[error("the plan has no cut to write")]
    Empty,
}

/// A rapid move of the head to `head` (machine frame) at height `z_mm` and angle
/// `a_deg`, in the words every program of honeycut uses.
pub fn rapid_to(head: Vec2, z_mm: f64, a_deg: f64) -> String {
    format!(
        "G0 X{:.4} Y{:.4} Z{:.3} A{:.3}",
        head.x, head.y, z_mm, a_deg
    )
}

/// One programmed cut, as written.
#[derive(Clone, Debug, PartialEq)]
pub struct WrittenCut {
    pub head: Vec2,
    /// Unwrapped head angle, degrees (equals the cut's knife angle modulo 180°).
    pub a_deg: f64,
}

/// The program and, per cut, where the head goes.
pub fn write(plan: &Plan, m: &MachineSettings) -> Result<(String, Vec<WrittenCut>), GcodeError> {
    if plan.cuts.is_empty() {
        return Err(GcodeError::Empty);
    }
    let z_bottom = -(plan.block_height_mm + m.backing_depth_mm);
    if z_bottom < m.z_min_mm {
        return Err(GcodeError::TooDeep {
            z: z_bottom,
            height: plan.block_height_mm,
            backing: m.backing_depth_mm,
            z_min: m.z_min_mm,
        });
    }
    let origin = Vec2::new(m.block_origin_mm[0], m.block_origin_mm[1]);
    let mut out = String::new();
    let mut written = Vec::with_capacity(plan.cuts.len());
    if m.dialect == Dialect::Linuxcnc {
        out.push_str("%\n");
    }
    // Comments stay plain ASCII (controllers and senders expect it): other characters of
    // the pattern's name become '?', and parentheses would end the comment.
    let name: String = plan
        .pattern_source
        .chars()
        .map(|c| {
            if c.is_ascii() && c != '(' && c != ')' && !c.is_ascii_control() {
                c
            } else {
                '?'
            }
        })
        .collect();
    let _ = writeln!(
        out,
        "(honeycut plan: {} cuts, part {name})",
        plan.cuts.len()
    );
    let _ = writeln!(
        out,
        "(dialect {:?}; knife offset {:.3} {:.3} mm; block origin {:.3} {:.3} mm)",
        m.dialect, m.knife_offset_mm[0], m.knife_offset_mm[1], origin.x, origin.y
    );
    out.push_str("G21 G90 G17 G94\n");
    let _ = writeln!(out, "G0 Z{:.3} A0.000", m.safe_z_mm);
    let mut a_prev = 0.0f64;
    for (i, c) in plan.cuts.iter().enumerate() {
        // Unwrap: the fold of knife_deg (mod 180) nearest the previous A.
        let base = c.knife_deg;
        let k = ((a_prev - base) / 180.0).round();
        let a = base + 180.0 * k;
        let knife = origin + Vec2::new(c.x_mm, c.y_mm);
        let head = m.head_for_knife(knife, a);
        if !(0.0..=m.travel_mm[0]).contains(&head.x) || !(0.0..=m.travel_mm[1]).contains(&head.y) {
            return Err(GcodeError::OutsideTravel {
                cut: i,
                wall: c.wall,
                x: head.x,
                y: head.y,
                max_x: m.travel_mm[0],
                max_y: m.travel_mm[1],
            });
        }
        let _ = writeln!(
            out,
            "(cut {i}: wall {}{}, node {:.2} mm, deviation {:.2} mm)",
            c.wall,
            if c.double { " double" } else { "" },
            c.node_distance_mm,
            c.deviation_mm
        );
        let _ = writeln!(out, "G0 X{:.4} Y{:.4} A{:.3}", head.x, head.y, a);
        let _ = writeln!(
            out,
            "G1 Z{:.3} A{:.3} F{:.0}",
            z_bottom, a, m.plunge_feed_mm_min
        );
        let _ = writeln!(out, "G0 Z{:.3} A{:.3}", m.safe_z_mm, a);
        written.push(WrittenCut { head, a_deg: a });
        a_prev = a;
    }
    out.push_str("M2\n");
    if m.dialect == Dialect::Linuxcnc {
        out.push_str("%\n");
    }
    Ok((out, written))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn head_kinematics_invert_and_rotate_the_offsets() {
        let m = MachineSettings {
            knife_offset_mm: [40.0, 0.0],
            camera_offset_mm: [-40.0, 5.0],
            ..MachineSettings::default()
        };
        let p = Vec2::new(300.0, 200.0);
        // At A = 90° the knife offset (40, 0) points along +y: the head sits 40 mm below.
        let h = m.head_for_knife(p, 90.0);
        assert!(
            (h.x - 300.0).abs() < 1e-9 && (h.y - 160.0).abs() < 1e-9,
            "{h:?}"
        );
        for a in [0.0, 33.3, 180.0, -725.0] {
            assert!(m.knife_for_head(m.head_for_knife(p, a), a).dist(p) < 1e-9);
        }
        // The camera at A = 0 is 40 mm on the other side and 5 mm up.
        let c = m.head_for_camera(p, 0.0);
        assert!(
            (c.x - 340.0).abs() < 1e-9 && (c.y - 195.0).abs() < 1e-9,
            "{c:?}"
        );
    }
}
