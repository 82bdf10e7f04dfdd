//! Generator parameters and the named presets.

use crate::block::Material;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// A side of the rectangular block, for naming clean straight edges.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    Bottom,
    Right,
    Top,
    Left,
}

/// Every irregularity the generator can apply, each a named parameter.
/// Lengths in mm, angles in degrees.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeneratorParams {
    pub material: Material,
    /// Wall length (cell edge) of the foil, mm. The paper: 10.
    pub cell_mm: f64,
    /// Foil thickness, mm. The paper: 0.1.
    pub foil_mm: f64,
    /// Block height (T), mm. The paper: 40.
    pub height_mm: f64,
    /// Nominal cell angle: angle of the single walls to L, degrees (60 = regular hexagon;
    /// towards 90 over-expanded, rectangular; smaller under-expanded, elongated along L).
    pub cell_angle_deg: f64,
    /// Largest deviation of the local cell angle from nominal (smooth random field), deg.
    pub expansion_amplitude_deg: f64,
    /// Shortest wavelength of the expansion field, mm.
    pub expansion_wavelength_mm: f64,
    /// Sagitta of the ribbon bow over one metre of ribbon, mm (sign random).
    pub bow_mm: f64,
    /// Amplitude of the ribbon waviness, mm.
    pub waviness_mm: f64,
    /// Wavelength of the ribbon waviness, mm.
    pub waviness_wavelength_mm: f64,
    /// Global shear of the block (columns lean by this angle), deg.
    pub shear_deg: f64,
    /// Standard deviation of the rigid displacement of each bonded wall pair (and so of
    /// its two nodes), mm.
    pub node_scatter_mm: f64,
    /// Largest random sagitta of single walls, mm (walls that dents shorten buckle more,
    /// keeping their foil length).
    pub wall_bow_mm: f64,
    /// Locally crushed regions per square metre.
    pub dents_per_m2: f64,
    /// Radius of a dent, mm.
    pub dent_radius_mm: f64,
    /// Radial crush at a dent's centre, mm.
    pub dent_depth_mm: f64,
    /// Largest inward tearing of ragged edges, mm.
    pub ragged_mm: f64,
    /// Sides that are clean straight cuts (not ragged).
    pub clean_edges: Vec<Side>,
}

/// A named parameter set.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// A perfect regular hexagonal block with four clean edges.
    Regular,
    /// A block as it usually comes: mild expansion variation, bow, a few dents.
    Typical,
    /// A bad block: strong irregularity everywhere, ragged on three sides.
    Harsh,
}

impl Preset {
    pub const ALL: [Preset; 3] = [Preset::Regular, Preset::Typical, Preset::Harsh];

    pub fn params(self) -> GeneratorParams {
        let base = GeneratorParams {
            material: Material::Aluminium,
            cell_mm: 10.0,
            foil_mm: 0.1,
            height_mm: 40.0,
            cell_angle_deg: 60.0,
            expansion_amplitude_deg: 0.0,
            expansion_wavelength_mm: 400.0,
            bow_mm: 0.0,
            waviness_mm: 0.0,
            waviness_wavelength_mm: 300.0,
            shear_deg: 0.0,
            node_scatter_mm: 0.0,
            wall_bow_mm: 0.0,
            dents_per_m2: 0.0,
            dent_radius_mm: 25.0,
            dent_depth_mm: 0.0,
            ragged_mm: 0.0,
            clean_edges: vec![Side::Bottom, Side::Right, Side::Top, Side::Left],
        };
        match self {
            Preset::Regular => base,
            Preset::Typical => GeneratorParams {
                expansion_amplitude_deg: 4.0,
                expansion_wavelength_mm: 400.0,
                bow_mm: 3.0,
                waviness_mm: 0.5,
                shear_deg: 0.5,
                node_scatter_mm: 0.05,
                wall_bow_mm: 0.15,
                dents_per_m2: 2.0,
                dent_radius_mm: 25.0,
                dent_depth_mm: 4.0,
                ragged_mm: 4.0,
                clean_edges: vec![Side::Bottom, Side::Left],
                ..base
            },
            Preset::Harsh => GeneratorParams {
                expansion_amplitude_deg: 8.0,
                expansion_wavelength_mm: 500.0,
                bow_mm: 8.0,
                waviness_mm: 0.8,
                shear_deg: 2.0,
                node_scatter_mm: 0.12,
                wall_bow_mm: 0.3,
                dents_per_m2: 6.0,
                dent_radius_mm: 30.0,
                dent_depth_mm: 7.0,
                ragged_mm: 8.0,
                clean_edges: vec![Side::Bottom],
                ..base
            },
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Preset::Regular => "regular",
            Preset::Typical => "typical",
            Preset::Harsh => "harsh",
        }
    }
}

impl fmt::Display for Preset {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Preset {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Preset::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| format!("unknown preset {s:?}; choose one of regular, typical, harsh"))
    }
}

impl GeneratorParams {
    /// Checks every parameter's range, naming the first one that is off.
    pub fn check(&self) -> Result<(), super::GenerateError> {
        self.check_ranges().map_err(super::GenerateError::Parameter)
    }

    fn check_ranges(&self) -> Result<(), String> {
        let positive = [
            ("cell_mm", self.cell_mm),
            ("foil_mm", self.foil_mm),
            ("height_mm", self.height_mm),
            ("expansion_wavelength_mm", self.expansion_wavelength_mm),
            ("waviness_wavelength_mm", self.waviness_wavelength_mm),
            ("dent_radius_mm", self.dent_radius_mm),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{name} = {v}: must be a positive number"));
            }
        }
        let non_negative = [
            ("expansion_amplitude_deg", self.expansion_amplitude_deg),
            ("bow_mm", self.bow_mm),
            ("waviness_mm", self.waviness_mm),
            ("node_scatter_mm", self.node_scatter_mm),
            ("wall_bow_mm", self.wall_bow_mm),
            ("dents_per_m2", self.dents_per_m2),
            ("dent_depth_mm", self.dent_depth_mm),
            ("ragged_mm", self.ragged_mm),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{name} = {v}: must be zero or positive"));
            }
        }
        let lo = self.cell_angle_deg - self.expansion_amplitude_deg;
        let hi = self.cell_angle_deg + self.expansion_amplitude_deg;
        if !(lo >= 20.0 && hi <= 89.0) {
            return Err(format!(
                "cell_angle_deg ± expansion_amplitude_deg spans {lo:.1}°..{hi:.1}°; keep it within 20°..89°"
            ));
        }
        if !(self.shear_deg.is_finite() && self.shear_deg.abs() <= 15.0) {
            return Err(format!(
                "shear_deg = {}: must be within ±15°",
                self.shear_deg
            ));
        }
        if self.dent_depth_mm > 0.4 * self.dent_radius_mm {
            return Err(format!(
                "dent_depth_mm = {} is more than 0.4 × dent_radius_mm = {}: the crush would fold the cells over",
                self.dent_depth_mm, self.dent_radius_mm
            ));
        }
        if self.node_scatter_mm > 0.1 * self.cell_mm {
            return Err(format!(
                "node_scatter_mm = {} is more than a tenth of the cell: walls would cross",
                self.node_scatter_mm
            ));
        }
        Ok(())
    }
}
