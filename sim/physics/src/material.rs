//! Foil materials as named parameter sets, and the wall section they give.
//!
//! Units throughout the physics: millimetres, grams, milliseconds. Force is then in
//! newtons (1 g·mm/ms² = 1 N), moment in N·mm, stress and modulus in MPa (N/mm²).

use serde::{Deserialize, Serialize};

/// Mechanical constants of one foil material.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    pub name: String,
    /// Young's modulus of the foil, MPa (aluminium ≈ 70 000).
    pub youngs_modulus_mpa: f64,
    /// Yield (or, for paper, limit of proportionality) stress, MPa: bending beyond the
    /// plastic moment leaves a permanent set.
    pub yield_stress_mpa: f64,
    /// Density, g/mm³ (only the quasi-static solve's inertia; results do not depend on it).
    pub density_g_per_mm3: f64,
    /// Node bond strength as a force per mm of block height, N/mm: the load a glued
    /// junction carries before it opens. A nominal value; use your supplier's node
    /// strength.
    pub bond_strength_n_per_mm: f64,
    /// Node bond peel strength as a moment per mm of block height, N·mm/mm.
    pub bond_peel_n_mm_per_mm: f64,
    /// Work to part the foil per area of cut, N/mm (= kJ/m²): the knife's cutting edge
    /// needs this times the foil's thickness along the blade to go down through a wall
    /// ([`super::plunge::cutting_force_n`]). A nominal value (the project's references
    /// give none); measure yours as the knife's force over the foil it crosses.
    #[serde(default = "nominal_cutting_resistance")]
    pub cutting_resistance_n_per_mm: f64,
}

fn nominal_cutting_resistance() -> f64 {
    Material::aluminium().cutting_resistance_n_per_mm
}

impl Material {
    /// Aluminium 5052 foil (the paper's material): E = 70 GPa, yield 215 MPa.
    pub fn aluminium() -> Material {
        Material {
            name: "aluminium".into(),
            youngs_modulus_mpa: 70_000.0,
            yield_stress_mpa: 215.0,
            density_g_per_mm3: 2.68e-3,
            bond_strength_n_per_mm: 2.0,
            bond_peel_n_mm_per_mm: 0.25,
            cutting_resistance_n_per_mm: 20.0,
        }
    }

    /// Aramid paper (Nomex-type) impregnated with phenolic resin.
    pub fn aramid() -> Material {
        Material {
            name: "aramid".into(),
            youngs_modulus_mpa: 3_400.0,
            yield_stress_mpa: 60.0,
            density_g_per_mm3: 0.9e-3,
            bond_strength_n_per_mm: 1.0,
            bond_peel_n_mm_per_mm: 0.12,
            cutting_resistance_n_per_mm: 8.0,
        }
    }

    /// The material a block names.
    pub fn of(m: scenes::block::Material) -> Material {
        match m {
            scenes::block::Material::Aluminium => Material::aluminium(),
            scenes::block::Material::Aramid => Material::aramid(),
        }
    }

    /// Looks a material up by name (`aluminium`, `aramid`).
    pub fn named(name: &str) -> Option<Material> {
        match name {
            "aluminium" | "aluminum" => Some(Material::aluminium()),
            "aramid" => Some(Material::aramid()),
            _ => None,
        }
    }
}

/// The plan-view section of one wall: a plate edge-on, bending about the block's height
/// axis. A double wall is two foils bonded into one section of twice the thickness.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Section {
    /// Bending stiffness E·I, N·mm², with I = h·t³/12.
    pub ei_n_mm2: f64,
    /// Plastic moment σy·h·t²/4, N·mm.
    pub plastic_moment_n_mm: f64,
    /// Mass per mm of wall length, g/mm.
    pub mass_per_mm: f64,
    /// Total thickness, mm.
    pub thickness_mm: f64,
}

impl Section {
    pub fn of(m: &Material, foil_mm: f64, height_mm: f64, double: bool) -> Section {
        let t = if double { 2.0 * foil_mm } else { foil_mm };
        Section {
            ei_n_mm2: m.youngs_modulus_mpa * height_mm * t.powi(3) / 12.0,
            plastic_moment_n_mm: m.yield_stress_mpa * height_mm * t * t / 4.0,
            mass_per_mm: m.density_g_per_mm3 * height_mm * t,
            thickness_mm: t,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_wall_stiffness() {
        // PHYSICS-NOTES: EI of one 0.1 mm × 40 mm aluminium wall = 233.3 N·mm².
        let s = Section::of(&Material::aluminium(), 0.1, 40.0, false);
        assert!((s.ei_n_mm2 - 233.333).abs() < 0.01, "{}", s.ei_n_mm2);
        let d = Section::of(&Material::aluminium(), 0.1, 40.0, true);
        assert!((d.ei_n_mm2 / s.ei_n_mm2 - 8.0).abs() < 1e-9);
    }
}
