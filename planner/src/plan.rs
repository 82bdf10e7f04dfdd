//! The plan as other tools read it (JSON).

use crate::cuts::ProblemKind;
use crate::settings::{BudgetSettings, CutSettings, MachineSettings, SearchSettings};
use scenes::geom::Vec2;
use serde::{Deserialize, Serialize};

pub const PLAN_FORMAT: &str = "honeycut-plan";
pub const PLAN_VERSION: u32 = 1;

/// Where the part sits: `block_from_pattern = translate(x, y) ∘ rotate(angle)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    pub x_mm: f64,
    pub y_mm: f64,
    pub angle_deg: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanContour {
    pub points: Vec<Vec2>,
    pub hole: bool,
}

/// One knife plunge, in cutting order. Positions in the block frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanCut {
    pub x_mm: f64,
    pub y_mm: f64,
    /// Direction of the blade's long axis, degrees in [0, 180) (the knife is symmetric).
    pub knife_deg: f64,
    /// Index into the block's walls.
    pub wall: usize,
    pub double: bool,
    pub node_distance_mm: f64,
    pub deviation_mm: f64,
    /// Face-to-face distance from the blade to the nearest other wall (10 = none near).
    pub clearance_mm: f64,
    /// Turn from the optimal angle (square across the wall), degrees.
    pub angle_offset_deg: f64,
    /// Moved off its wall onto the outside node's other walls.
    pub relocated: bool,
    pub problems: Vec<ProblemKind>,
    pub contour: usize,
    /// Chance, under the error budget, that the cut lands within the node clearance
    /// (closed form, [`crate::budget`]).
    #[serde(default)]
    pub node_zone_risk: f64,
    /// Chance, under the error budget, that the blade touches its nearest other wall.
    #[serde(default)]
    pub touch_risk: f64,
}

/// A problem point left in the plan.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Problem {
    pub x_mm: f64,
    pub y_mm: f64,
    pub wall: Option<usize>,
    pub reason: ProblemReason,
    pub message: String,
}

/// Why a problem point is one: a cut's [`ProblemKind`], or the part not coming free.
#[derive(Copy, Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProblemReason {
    /// No place on the wall outside the part is far enough from every node.
    NodeZone,
    /// The cut is on a double wall (two bonded foils).
    DoubleWall,
    /// No knife angle within the limit clears the other walls.
    KnifeBlocked,
    /// The only places are further than the maximum deviation from the contour.
    TooFar,
    /// The cut is outside the node zone but lands in it more often than the error budget
    /// allows (the deviation limit keeps it nearer the node).
    NodeZoneRisk,
    /// The part is still joined to the block after every cut.
    Attached,
}

impl From<ProblemKind> for ProblemReason {
    fn from(k: ProblemKind) -> Self {
        match k {
            ProblemKind::NodeZone => ProblemReason::NodeZone,
            ProblemKind::DoubleWall => ProblemReason::DoubleWall,
            ProblemKind::KnifeBlocked => ProblemReason::KnifeBlocked,
            ProblemKind::TooFar => ProblemReason::TooFar,
            ProblemKind::NodeZoneRisk => ProblemReason::NodeZoneRisk,
        }
    }
}

/// The part's outline as it will be cut: through the cut points of each contour.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AsCut {
    pub outlines: Vec<Vec<Vec2>>,
    /// Largest distance of a cut point from the drawn contour, mm.
    pub max_deviation_mm: f64,
}

/// Totals of the cutting order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OrderStats {
    /// Knife-tip travel between cuts, mm.
    pub travel_mm: f64,
    /// Rotation of the head between cuts, degrees.
    pub rotation_deg: f64,
}

/// The settings a plan was made with (cut rules flat, as other tools expect).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanSettings {
    #[serde(flatten)]
    pub cut: CutSettings,
    pub search: SearchSettings,
    pub machine: MachineSettings,
    /// Plans written before the error budget was a setting read as the defaults.
    #[serde(default)]
    pub budget: BudgetSettings,
}

impl From<&crate::Settings> for PlanSettings {
    fn from(s: &crate::Settings) -> Self {
        PlanSettings {
            cut: s.cut.clone(),
            search: s.search.clone(),
            machine: s.machine.clone(),
            budget: s.budget.clone(),
        }
    }
}

impl From<&PlanSettings> for crate::Settings {
    fn from(s: &PlanSettings) -> Self {
        crate::Settings {
            cut: s.cut.clone(),
            search: s.search.clone(),
            machine: s.machine.clone(),
            budget: s.budget.clone(),
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Plan {
    pub format: String,
    pub version: u32,
    pub placement: Placement,
    pub contours_mm: Vec<PlanContour>,
    pub cuts: Vec<PlanCut>,
    pub problems: Vec<Problem>,
    pub settings: PlanSettings,
    pub as_cut: AsCut,
    pub order: OrderStats,
    pub objective: Option<ObjectiveRecord>,
    pub scorer: String,
    /// Placements the search tried: screened, or evaluated in full
    /// ([`SearchRecord::placements`]).
    pub evaluations: usize,
    /// How the search went: its stages, what each tried and found, why it stopped.
    #[serde(default)]
    pub search: Option<SearchRecord>,
    pub block_height_mm: f64,
    pub pattern_source: String,
}

/// One stage of the placement search as it went.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StageRecord {
    /// "corner", "corner refine", "block", "block refine" or "polish".
    pub stage: String,
    /// Of those evaluated, the placements given up early (worse than the best so far).
    pub given_up: usize,
    /// Placements fully evaluated in this stage.
    pub evaluated: usize,
    /// Placements screened in this stage (their double-wall cuts estimated, no cut
    /// chosen: [`crate::placement::Search::screen`]).
    #[serde(default)]
    pub screened: usize,
    /// The fewest double-wall cuts the screen expected of a placement in this stage.
    #[serde(default)]
    pub best_screened_double_walls: Option<usize>,
    /// The best placement's problem points besides double-wall cuts, after this stage.
    pub best_problem_points: Option<usize>,
    /// The best placement's double-wall cuts, after this stage.
    pub best_double_walls_cut: Option<usize>,
    pub seconds: f64,
}

/// The placement search's record.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SearchRecord {
    pub stages: Vec<StageRecord>,
    /// Placements fully evaluated, every stage and the final one.
    pub evaluated: usize,
    /// Of those, the placements given up early (worse than the best so far).
    pub given_up: usize,
    /// Placements screened, every stage.
    #[serde(default)]
    pub screened: usize,
    pub seconds: f64,
    /// Whether placements over the whole block were tried (not only from its corner).
    pub whole_block: bool,
    /// Whether the time budget cut the search short.
    #[serde(default)]
    pub timed_out: bool,
    /// Why the search stopped.
    pub stopped: String,
}

impl SearchRecord {
    /// Placements tried: screened, or evaluated in full.
    pub fn placements(&self) -> usize {
        self.screened + self.evaluated
    }

    /// The placements tried, in words: "5210 placements (5140 screened, 70 in full)".
    pub fn tried(&self) -> String {
        if self.screened == 0 {
            format!("{} placements", self.evaluated)
        } else {
            format!(
                "{} placements ({} screened, {} in full)",
                self.placements(),
                self.screened,
                self.evaluated
            )
        }
    }

    /// Where the search looked, in words: "from the block's corner", or "from the corner
    /// and over the whole block".
    pub fn reach(&self) -> &'static str {
        if self.whole_block {
            "from the corner and over the whole block"
        } else {
            "from the block's corner"
        }
    }
}

/// The objective's terms as saved.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectiveRecord {
    pub problem_points: usize,
    pub double_walls_cut: usize,
    pub max_deviation_mm: f64,
    pub mean_node_error_mm: f64,
    pub material_mm2: f64,
}

#[derive(Debug, thiserror::Error)]
pub enum PlanFileError {
    #[error("{path}: cannot read: {source}")]
    Read {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: line {line}, column {column}: not a valid plan: {message}")]
    Parse {
        path: std::path::PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
    #[error("{path}: cannot write: {source}")]
    Write {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Invalid {
        path: std::path::PathBuf,
        message: String,
    },
}

impl Plan {
    /// The chance that a job of this plan goes wrong under its error budget, in the
    /// planner's closed form: 1 − Π (1 − node zone − touch) over the cuts.
    pub fn job_risk(&self) -> f64 {
        1.0 - self
            .cuts
            .iter()
            .map(|c| 1.0 - (c.node_zone_risk + c.touch_risk).min(1.0))
            .product::<f64>()
    }

    /// The plan as pretty JSON (a plan holds only finite numbers, so this cannot fail
    /// on a plan [`crate::plan`] made; a non-finite number is an error, never an empty file).
    pub fn to_json_string(&self) -> Result<String, serde_json::Error> {
        serde_json::to_string_pretty(self)
    }

    /// Writes the plan as JSON to `path`.
    pub fn save(&self, path: &std::path::Path) -> Result<(), PlanFileError> {
        let text = self.to_json_string().map_err(|e| PlanFileError::Invalid {
            path: path.to_path_buf(),
            message: format!("cannot write the plan as JSON: {e}"),
        })?;
        std::fs::write(path, text + "\n").map_err(|source| PlanFileError::Write {
            path: path.to_path_buf(),
            source,
        })
    }

    pub fn load(path: &std::path::Path) -> Result<Plan, PlanFileError> {
        let text = std::fs::read_to_string(path).map_err(|source| PlanFileError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        let plan: Plan = serde_json::from_str(&text).map_err(|e| PlanFileError::Parse {
            path: path.to_path_buf(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        })?;
        if plan.format != PLAN_FORMAT || plan.version != PLAN_VERSION {
            return Err(PlanFileError::Invalid {
                path: path.to_path_buf(),
                message: format!("format {:?} version {} is not a plan this build reads ({PLAN_FORMAT:?} version {PLAN_VERSION})", plan.format, plan.version),
            });
        }
        Ok(plan)
    }
}
