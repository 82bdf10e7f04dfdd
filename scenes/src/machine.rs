//! The machine as every crate sees it: the knife ([`Knife`]), the gantry with its rotary
//! head ([`MachineSettings`]) and the head's kinematics (where the knife and the camera are
//! for a head position and angle).
//!
//! One type per concept: the planner checks the knife's footprint against the walls, the
//! physics pushes the walls with it and the twin's controller severs the walls it crosses,
//! all with the same [`Knife`].

use crate::geom::Vec2;
use serde::{Deserialize, Serialize};

/// The blade of the rotary knife: a `width_mm × thickness_mm` rectangle whose long axis
/// turns with the head (the A axis). Where it sits on the head is the machine's
/// ([`MachineSettings::knife_offset_mm`]), said once there.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Knife {
    /// Blade width, along its cutting edge (across the wall at a square cut), mm.
    pub width_mm: f64,
    /// Blade thickness, across its cutting edge, mm.
    pub thickness_mm: f64,
}

impl Default for Knife {
    /// The paper's knife: 5 × 0.3 mm.
    fn default() -> Self {
        Knife {
            width_mm: 5.0,
            thickness_mm: 0.3,
        }
    }
}

impl Knife {
    /// The blade's cutting edge at `at` with its long axis at `angle_rad`: the segment a
    /// plunge severs walls along.
    pub fn edge(&self, at: Vec2, angle_rad: f64) -> (Vec2, Vec2) {
        let half = Vec2::from_angle(angle_rad) * (0.5 * self.width_mm);
        (at - half, at + half)
    }

    /// The blade's footprint at `at` and `angle_rad`: its four corners, counter-clockwise.
    pub fn footprint(&self, at: Vec2, angle_rad: f64) -> [Vec2; 4] {
        let u = Vec2::from_angle(angle_rad) * (0.5 * self.width_mm);
        let v = Vec2::from_angle(angle_rad).perp() * (0.5 * self.thickness_mm);
        [at + u - v, at + u + v, at - u + v, at - u - v]
    }
}

/// G-code flavour.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Dialect {
    /// grblHAL with an A axis.
    Grblhal,
    /// LinuxCNC (same X Y Z A words, `%` delimited).
    Linuxcnc,
}

/// The gantry, its rotary head and its travel (the `[machine]` section of the settings).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MachineSettings {
    pub dialect: Dialect,
    /// Knife centre relative to the rotary axis at A = 0, mm (machine frame).
    pub knife_offset_mm: [f64; 2],
    /// Camera centre relative to the rotary axis at A = 0, mm.
    pub camera_offset_mm: [f64; 2],
    /// Where the block map's origin lies in the machine frame (after Home), mm.
    pub block_origin_mm: [f64; 2],
    /// Travel of X and Y, mm (from 0).
    pub travel_mm: [f64; 2],
    /// Lowest Z the knife can reach, mm (negative: below the block top at Z = 0).
    pub z_min_mm: f64,
    /// Safe height for travel, above the block top, mm.
    pub safe_z_mm: f64,
    /// How far below the block's underside the knife goes (into the backing), mm.
    pub backing_depth_mm: f64,
    /// Feed of the plunge and of the retract, mm/min.
    pub plunge_feed_mm_min: f64,
    pub retract_feed_mm_min: f64,
    /// Rapid rates for the time estimate, mm/min and deg/min.
    pub rapid_xy_mm_min: f64,
    pub rapid_a_deg_min: f64,
}

impl Default for MachineSettings {
    fn default() -> Self {
        MachineSettings {
            dialect: Dialect::Grblhal,
            knife_offset_mm: [40.0, 0.0],
            camera_offset_mm: [-40.0, 0.0],
            block_origin_mm: [50.0, 50.0],
            travel_mm: [1500.0, 1200.0],
            z_min_mm: -50.0,
            safe_z_mm: 5.0,
            backing_depth_mm: 2.0,
            plunge_feed_mm_min: 90_000.0,
            retract_feed_mm_min: 90_000.0,
            rapid_xy_mm_min: 20_000.0,
            rapid_a_deg_min: 36_000.0,
        }
    }
}

impl MachineSettings {
    /// The block frame's origin in the machine frame.
    pub fn machine_from_block(&self) -> Vec2 {
        Vec2::new(self.block_origin_mm[0], self.block_origin_mm[1])
    }

    /// Head X/Y that puts the knife on `knife_in_machine` at head angle `a_deg`.
    pub fn head_for_knife(&self, knife_in_machine: Vec2, a_deg: f64) -> Vec2 {
        knife_in_machine - offset(self.knife_offset_mm, a_deg)
    }

    /// The knife point for a head at `head` and angle `a_deg` (the inverse of
    /// [`Self::head_for_knife`]).
    pub fn knife_for_head(&self, head: Vec2, a_deg: f64) -> Vec2 {
        head + offset(self.knife_offset_mm, a_deg)
    }

    /// Head X/Y that puts the camera's centre over `camera_in_machine` at head angle
    /// `a_deg` (for scanning: the camera sits on the other side of the rotary plate).
    pub fn head_for_camera(&self, camera_in_machine: Vec2, a_deg: f64) -> Vec2 {
        camera_in_machine - offset(self.camera_offset_mm, a_deg)
    }
}

fn offset(o: [f64; 2], a_deg: f64) -> Vec2 {
    Vec2::new(o[0], o[1]).rotated(a_deg.to_radians())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn head_and_knife_are_inverse_and_the_edge_spans_the_width() {
        let m = MachineSettings::default();
        let k = Vec2::new(300.0, 200.0);
        for a in [0.0, 33.0, 90.0, 179.9] {
            let back = m.knife_for_head(m.head_for_knife(k, a), a);
            assert!(back.dist(k) < 1e-9, "{a}: {back:?}");
        }
        let knife = Knife {
            width_mm: 8.0,
            thickness_mm: 0.3,
        };
        let (p, q) = knife.edge(k, 0.3);
        assert!((p.dist(q) - 8.0).abs() < 1e-12);
        let f = knife.footprint(k, 0.3);
        assert!((f[0].dist(f[1]) - 0.3).abs() < 1e-12 && (f[1].dist(f[2]) - 8.0).abs() < 1e-12);
    }
}
