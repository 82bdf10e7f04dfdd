//! Every number of the planner is a setting with the paper's default, read from TOML and
//! overridable on the command line.

pub use scenes::machine::{Dialect, Knife, MachineSettings};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Knife and cutting rules (paper, sections 2 and 4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CutSettings {
    /// Blade width, across the wall, mm.
    pub knife_width_mm: f64,
    /// Blade thickness, along the wall, mm.
    pub knife_thickness_mm: f64,
    /// A cut point is at least this far from every node, mm.
    pub node_clearance_mm: f64,
    /// Cut points lie outside the part at most this far from its contour, mm.
    pub max_deviation_mm: f64,
    /// With problem points, other cut places are searched within this radius, mm.
    pub relocation_radius_mm: f64,
    /// The knife may turn this far from the optimal angle (across the wall), degrees.
    pub knife_angle_limit_deg: f64,
    /// Resolution of the knife angle search (the rotary head's step), degrees.
    pub knife_angle_step_deg: f64,
    /// Positioning error of the machine, mm: a bound kept 95 % of the time, per axis
    /// (σ = this / 1.96; [`crate::budget`] says how it is used).
    pub positioning_error_mm: f64,
    /// Angular error of the rotary head, degrees: a bound kept 95 % of the time.
    pub angle_error_deg: f64,
}

impl Default for CutSettings {
    fn default() -> Self {
        CutSettings {
            knife_width_mm: 5.0,
            knife_thickness_mm: 0.3,
            node_clearance_mm: 0.5,
            max_deviation_mm: 5.0,
            relocation_radius_mm: 5.0,
            knife_angle_limit_deg: 30.0,
            knife_angle_step_deg: 0.1,
            positioning_error_mm: 0.1,
            angle_error_deg: 0.1,
        }
    }
}

impl CutSettings {
    /// The blade these rules are for.
    pub fn knife(&self) -> Knife {
        Knife {
            width_mm: self.knife_width_mm,
            thickness_mm: self.knife_thickness_mm,
        }
    }
    /// The node distance the paper asks cuts to be as near as possible to: the clearance.
    /// How much nearer than that a cut may not come is the error budget's
    /// ([`crate::budget::CutLimits::min_node_distance_mm`]); scorers rank places by their
    /// distance from this.
    pub fn optimal_node_distance_mm(&self) -> f64 {
        self.node_clearance_mm
    }
}

/// How hard the placement search works.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SearchSettings {
    /// Rotations tried besides the heuristic ones, evenly over 180°.
    pub rotations: usize,
    /// Translation samples per lattice period along each axis.
    pub shifts: usize,
    /// Refinement rounds around each of the best placements (each halves the steps).
    pub refine_rounds: usize,
    /// How many of a stage's best placements are refined.
    pub refine_starts: usize,
    /// Allow any rotation (false: keep the drawing's orientation).
    pub rotate: bool,
    /// When the corner leaves problems: placements screened over the whole block …
    pub block_placements: usize,
    /// … over this many rotations (evenly over 360°, besides the heuristic ones).
    pub block_rotations: usize,
    /// Of each stage's screened placements (and where its descents ended), the best this
    /// many are fully evaluated.
    pub check_placements: usize,
    /// Rounds of the last refinement, by the full objective, around the best placement.
    pub polish_rounds: usize,
    /// The search stops at the end of the batch in which this much time has passed, with
    /// the best found so far, s. The stages are sized to finish in about a second on a
    /// 2-core machine; the default of 10 s is a guard (a huge part, a slow machine), set
    /// well above that so that the same inputs give the same plan on a loaded machine too.
    pub time_budget_s: f64,
}

impl Default for SearchSettings {
    fn default() -> Self {
        SearchSettings {
            rotations: 12,
            shifts: 8,
            refine_rounds: 4,
            refine_starts: 24,
            rotate: true,
            block_placements: 2000,
            block_rotations: 24,
            check_placements: 24,
            polish_rounds: 2,
            time_budget_s: 10.0,
        }
    }
}

/// All planner settings (`honeycut.toml`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct Settings {
    pub cut: CutSettings,
    pub search: SearchSettings,
    pub machine: MachineSettings,
    pub budget: BudgetSettings,
}

#[derive(Debug, thiserror::Error)]
pub enum SettingsError {
    #[error("{path}: cannot read: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("--set {item}: {message}")]
    Override { item: String, message: String },
    #[error("setting {name} = {value}: {why}")]
    Range {
        name: &'static str,
        value: f64,
        why: &'static str,
    },
}

impl Settings {
    /// The knife these settings describe.
    pub fn knife(&self) -> Knife {
        self.cut.knife()
    }

    pub fn load(path: &Path) -> Result<Settings, SettingsError> {
        let text = std::fs::read_to_string(path).map_err(|source| SettingsError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let s: Settings = toml::from_str(&text).map_err(|e| SettingsError::Parse {
            path: path.to_path_buf(),
            message: e.to_string().trim_end().replace('\n', " "),
        })?;
        s.check()?;
        Ok(s)
    }

    /// Applies `section.key=value` overrides (value in TOML syntax, e.g. `cut.knife_width_mm=4`
    /// or `machine.dialect="linuxcnc"`), through the same schema as the file.
    pub fn with_overrides(&self, overrides: &[String]) -> Result<Settings, SettingsError> {
        if overrides.is_empty() {
            return Ok(self.clone());
        }
        let mut tree: toml::Table =
            toml::from_str(&self.to_toml()).map_err(|e| SettingsError::Override {
                item: String::new(),
                message: e.to_string(),
            })?;
        for item in overrides {
            let bad = |message: String| SettingsError::Override {
                item: item.clone(),
                message,
            };
            let (key, value) = item.split_once('=').ok_or_else(|| {
                bad("write it as section.key=value, e.g. cut.knife_width_mm=4".into())
            })?;
            let (section, name) = key.trim().split_once('.').ok_or_else(|| {
                bad("the key needs its section: cut., search., machine. or budget.".into())
            })?;
            // Parse the value as TOML; a bare word is taken as a string (dialect names).
            let parsed: toml::Value =
                toml::from_str::<toml::Table>(&format!("v = {}", value.trim()))
                    .ok()
                    .and_then(|mut t| t.remove("v"))
                    .unwrap_or_else(|| toml::Value::String(value.trim().to_string()));
            let table = tree
                .get_mut(section)
                .and_then(|v| v.as_table_mut())
                .ok_or_else(|| {
                    bad(format!(
                        "there is no settings section {section:?}; use cut, search, machine or budget"
                    ))
                })?;
            if !table.contains_key(name) {
                let valid: Vec<&str> = table.keys().map(String::as_str).collect();
                return Err(bad(format!(
                    "{section} has no setting {name:?}; its settings are {}",
                    valid.join(", ")
                )));
            }
            // Integers are accepted where floats are expected.
            let parsed = match (&table[name], parsed) {
                (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
                (_, v) => v,
            };
            table.insert(name.to_string(), parsed);
        }
        let s: Settings = toml::Value::Table(tree)
            .try_into()
            .map_err(|e: toml::de::Error| SettingsError::Override {
                item: overrides.join(" "),
                message: e.to_string().trim_end().replace('\n', " "),
            })?;
        s.check()?;
        Ok(s)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).unwrap_or_default()
    }

    /// Checks ranges, naming the first setting that is off.
    pub fn check(&self) -> Result<(), SettingsError> {
        let c = &self.cut;
        let m = &self.machine;
        let positive = [
            ("cut.knife_width_mm", c.knife_width_mm),
            ("cut.knife_thickness_mm", c.knife_thickness_mm),
            ("cut.max_deviation_mm", c.max_deviation_mm),
            ("cut.knife_angle_step_deg", c.knife_angle_step_deg),
            ("machine.safe_z_mm", m.safe_z_mm),
            ("machine.plunge_feed_mm_min", m.plunge_feed_mm_min),
            ("machine.retract_feed_mm_min", m.retract_feed_mm_min),
            ("machine.rapid_xy_mm_min", m.rapid_xy_mm_min),
            ("machine.rapid_a_deg_min", m.rapid_a_deg_min),
            ("machine.travel_mm[0]", m.travel_mm[0]),
            ("machine.travel_mm[1]", m.travel_mm[1]),
        ];
        for (name, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(SettingsError::Range {
                    name,
                    value,
                    why: "must be a positive number",
                });
            }
        }
        let non_negative = [
            ("cut.node_clearance_mm", c.node_clearance_mm),
            ("cut.relocation_radius_mm", c.relocation_radius_mm),
            ("cut.positioning_error_mm", c.positioning_error_mm),
            ("cut.angle_error_deg", c.angle_error_deg),
            ("search.time_budget_s", self.search.time_budget_s),
            ("machine.backing_depth_mm", m.backing_depth_mm),
            ("budget.scan_node_rms_mm", self.budget.scan_node_rms_mm),
            (
                "budget.knife_width_tolerance_mm",
                self.budget.knife_width_tolerance_mm,
            ),
        ];
        for (name, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(SettingsError::Range {
                    name,
                    value,
                    why: "must be zero or positive",
                });
            }
        }
        if !(c.knife_angle_limit_deg.is_finite() && (0.0..=90.0).contains(&c.knife_angle_limit_deg))
        {
            return Err(SettingsError::Range {
                name: "cut.knife_angle_limit_deg",
                value: c.knife_angle_limit_deg,
                why: "must be within 0..90",
            });
        }
        for (name, value) in [
            ("budget.max_cut_risk", self.budget.max_cut_risk),
            ("budget.max_job_risk", self.budget.max_job_risk),
            ("budget.planning_share", self.budget.planning_share),
        ] {
            if !(value.is_finite() && value > 0.0 && value <= 1.0) {
                return Err(SettingsError::Range {
                    name,
                    value,
                    why: "must be a share above 0 and at most 1",
                });
            }
        }
        for (name, value) in [
            (
                "machine.knife_offset_mm",
                m.knife_offset_mm[0] + m.knife_offset_mm[1],
            ),
            (
                "machine.camera_offset_mm",
                m.camera_offset_mm[0] + m.camera_offset_mm[1],
            ),
            (
                "machine.block_origin_mm",
                m.block_origin_mm[0] + m.block_origin_mm[1],
            ),
            ("machine.z_min_mm", m.z_min_mm),
        ] {
            if !value.is_finite() {
                return Err(SettingsError::Range {
                    name,
                    value,
                    why: "must be finite",
                });
            }
        }
        Ok(())
    }
}

/// The error budget's settings besides the machine's (`[budget]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BudgetSettings {
    /// The scan's node error RMS, mm (radial, as `scan --report` prints it; the twin
    /// camera measures 0.0102 mm).
    pub scan_node_rms_mm: f64,
    /// The blade's width tolerance, ± mm (uniform).
    pub knife_width_tolerance_mm: f64,
    /// Go only when no cut goes wrong in more than this share of jobs …
    pub max_cut_risk: f64,
    /// … and no more than this share of jobs has a cut that goes wrong.
    pub max_job_risk: f64,
    /// The share of `max_job_risk` the planner plans to (the rest is headroom for the
    /// model's and the Monte Carlo's errors).
    pub planning_share: f64,
}

impl Default for BudgetSettings {
    fn default() -> Self {
        BudgetSettings {
            scan_node_rms_mm: 0.0102,
            knife_width_tolerance_mm: 0.05,
            max_cut_risk: 0.01,
            max_job_risk: 0.05,
            planning_share: 0.5,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_and_round_trip_through_toml() {
        let s = Settings::default();
        assert_eq!(s.cut.knife_width_mm, 5.0);
        assert_eq!(s.cut.knife_thickness_mm, 0.3);
        assert_eq!(s.cut.node_clearance_mm, 0.5);
        assert_eq!(s.cut.max_deviation_mm, 5.0);
        assert_eq!(s.cut.relocation_radius_mm, 5.0);
        let back: Settings = toml::from_str(&s.to_toml()).expect("parse");
        assert_eq!(back, s);
        let partial: Settings =
            toml::from_str("[cut]\nknife_angle_limit_deg = 20.0\n").expect("parse");
        assert_eq!(partial.cut.knife_angle_limit_deg, 20.0);
        assert_eq!(partial.cut.knife_width_mm, 5.0);
        assert!(toml::from_str::<Settings>("[cut]\nknife_widht_mm = 4\n").is_err());
        let o = s
            .with_overrides(&[
                "cut.knife_width_mm=4".into(),
                "machine.dialect=linuxcnc".into(),
                "search.shifts=2".into(),
            ])
            .expect("overrides");
        assert_eq!(o.cut.knife_width_mm, 4.0);
        assert_eq!(o.machine.dialect, Dialect::Linuxcnc);
        assert_eq!(o.search.shifts, 2);
        for bad in [
            "cut.knife_widht_mm=4",
            "knife_width_mm=4",
            "cut.knife_width_mm",
            "tool.x=1",
            "cut.knife_width_mm=-1",
            "cut.knife_width_mm=\"wide\"",
        ] {
            assert!(s.with_overrides(&[bad.to_string()]).is_err(), "{bad}");
        }
    }
}
