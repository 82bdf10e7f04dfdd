//! Where a workflow's settings come from: the defaults, a TOML file, `section.key=value`
//! overrides, in that order. One place, so the CLI, the console and a study read them
//! the same way.

use crate::Result;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// A settings file and overrides on top of it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SettingsSource {
    /// Planner settings (TOML); the defaults without one.
    pub file: Option<PathBuf>,
    /// `section.key=value` overrides, e.g. `cut.knife_width_mm=4`.
    pub set: Vec<String>,
}

impl SettingsSource {
    /// The settings in force, checked.
    pub fn load(&self) -> Result<planner::Settings> {
        let s = match &self.file {
            Some(p) => planner::Settings::load(p)?,
            None => planner::Settings::default(),
        };
        let s = s.with_overrides(&self.set)?;
        s.check()?;
        Ok(s)
    }

    /// Settings from a file alone (or the defaults).
    pub fn file(file: Option<PathBuf>) -> Self {
        SettingsSource {
            file,
            set: Vec::new(),
        }
    }
}

/// The spring-loaded hold-down, as the physics sees it: a friction foundation under every
/// wall (see `physics::fast::HoldDown`); and the blade's faces on the foil
/// (`physics::plunge::BladeFaces`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HoldDownRequest {
    /// Pressure on the block, kPa (0: no hold-down; the block is then held against rigid
    /// motion only).
    pub pressure_kpa: f64,
    /// Friction coefficient of the table and of the plate.
    pub friction: f64,
    /// Displacement at which a wall's edges start to slide on the table, mm.
    pub presliding_mm: f64,
    /// Friction of the blade's faces on the foil (0: frictionless; the fast and the rapier
    /// models').
    pub blade_friction: f64,
    /// Each blade face's bevel to the blade's mid-plane, degrees.
    pub blade_bevel_deg: f64,
}

impl Default for HoldDownRequest {
    fn default() -> Self {
        let h = physics::fast::HoldDown::default();
        let f = physics::plunge::BladeFaces::default();
        HoldDownRequest {
            pressure_kpa: h.pressure_kpa,
            friction: h.friction,
            presliding_mm: h.presliding_mm,
            blade_friction: f.friction,
            blade_bevel_deg: f.bevel_deg,
        }
    }
}

impl HoldDownRequest {
    /// The physics scorer on `block` with this hold-down and blade faces, checked.
    pub fn scorer<'b>(
        &self,
        block: &'b scenes::Block,
        knife: scenes::machine::Knife,
    ) -> Result<physics::scorer::PhysicsScorer<'b>> {
        let mut sc = physics::scorer::PhysicsScorer::with_fast(block, knife, self.fast_options()?);
        sc.faces = self.faces()?;
        Ok(sc)
    }

    /// The blade's faces, checked.
    pub fn faces(&self) -> Result<physics::plunge::BladeFaces> {
        if !(self.blade_friction.is_finite() && (0.0..=2.0).contains(&self.blade_friction)) {
            crate::error::refuse!(
                "blade friction {}: must be a number from 0 to 2",
                self.blade_friction
            );
        }
        if !(self.blade_bevel_deg.is_finite()
            && self.blade_bevel_deg >= 1.0
            && self.blade_bevel_deg <= 60.0)
        {
            crate::error::refuse!(
                "blade bevel {}°: must be from 1° to 60° (each face to the blade's mid-plane)",
                self.blade_bevel_deg
            );
        }
        Ok(physics::plunge::BladeFaces {
            friction: self.blade_friction,
            bevel_deg: self.blade_bevel_deg,
        })
    }

    /// The fast model's options for this hold-down, checked.
    pub fn fast_options(&self) -> Result<physics::fast::FastOptions> {
        use physics::fast::{FastOptions, HoldDown};
        for (name, v) in [
            ("hold-down pressure (kPa)", self.pressure_kpa),
            ("friction", self.friction),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                crate::error::refuse!("{name} {v}: must be a number ≥ 0");
            }
        }
        if !(self.presliding_mm.is_finite() && self.presliding_mm > 0.0) {
            crate::error::refuse!(
                "pre-sliding displacement {} mm: must be a number > 0",
                self.presliding_mm
            );
        }
        if self.pressure_kpa == 0.0 || self.friction == 0.0 {
            return Ok(FastOptions::unheld(FastOptions::default().rings));
        }
        Ok(FastOptions::with_hold_down(HoldDown {
            pressure_kpa: self.pressure_kpa,
            friction: self.friction,
            presliding_mm: self.presliding_mm,
        }))
    }
}
