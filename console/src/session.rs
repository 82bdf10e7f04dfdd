//! What the operator has loaded, planned, checked and run in this window, and the rule
//! that guards Start. Plain data: no egui, no threads, so the rule is tested on its own.

use scenes::pattern::Pattern;
use scenes::Block;
use std::path::PathBuf;
use workflows::machine::RunSummary;
use workflows::plan::PlanReport;
use workflows::risk::PlanRiskReport;
use workflows::simulate::SimulateReport;

/// A block map and the file it is in.
#[derive(Clone, Debug)]
pub struct LoadedBlock {
    /// Shared with the requests that take it (`input`): handing it over copies nothing.
    pub block: std::sync::Arc<Block>,
    pub path: PathBuf,
    /// Where it came from, in words ("generated, seed 1", "scanned", a file).
    pub source: String,
}

impl LoadedBlock {
    /// The block as a request's input: handed over as loaded, not read again.
    pub fn input(&self) -> workflows::input::Input<Block> {
        workflows::input::Input::Loaded {
            from: self.path.clone(),
            value: std::sync::Arc::clone(&self.block),
        }
    }
}

/// A plan made in this session, with the files the workflows wrote for it.
#[derive(Clone, Debug)]
pub struct PlannedPart {
    pub report: PlanReport,
    pub settings: planner::Settings,
    pub plan_path: PathBuf,
    pub gcode_path: PathBuf,
    /// Which plan of the session this is: a validation or simulation counts for the
    /// plan of its own generation only.
    pub generation: u64,
}

impl PlannedPart {
    /// The plan as a request's input: handed over as planned, not read again.
    pub fn input(&self) -> workflows::input::Input<planner::plan::Plan> {
        workflows::input::Input::loaded(self.plan_path.clone(), self.report.plan.clone())
    }
}

/// A job started from the console.
#[derive(Clone, Debug, Default)]
pub struct JobState {
    pub cuts_done: u64,
    pub cuts_total: u64,
    pub started: Option<std::time::Instant>,
    /// The last position the machine reported (machine frame X, Y, Z, A) and its time.
    pub position: Option<(f64, [f64; 4])>,
    /// The knife's path as reported, in the block frame (the live trail).
    pub trail: Vec<[f64; 2]>,
    /// How the job ended (`None` while it runs).
    pub summary: Option<RunSummary>,
    /// Why it stopped, when it did not finish.
    pub fault: Option<String>,
    /// The journal to resume from.
    pub journal: PathBuf,
    /// Since when the operator has held it (Feed hold), and how long earlier holds took:
    /// the time left counts only the time it moved.
    pub held_since: Option<std::time::Instant>,
    pub held_s: f64,
}

impl JobState {
    /// Seconds left, from the pace so far (None before the first cut).
    pub fn eta_s(&self) -> Option<f64> {
        let held = self.held_s + self.held_since.map_or(0.0, |h| h.elapsed().as_secs_f64());
        let t = (self.started?.elapsed().as_secs_f64() - held).max(0.0);
        (self.cuts_done > 0 && self.cuts_total >= self.cuts_done)
            .then(|| t / self.cuts_done as f64 * (self.cuts_total - self.cuts_done) as f64)
    }
}

/// Everything the window shows and the order it was done in.
#[derive(Debug, Default)]
pub struct Session {
    /// The folder every file of the session goes to.
    pub dir: PathBuf,
    /// The true block: what the twin's knife cuts.
    pub block: Option<LoadedBlock>,
    /// The map plans are made on: the scanned map after a Scan, else the block itself.
    pub map: Option<LoadedBlock>,
    /// The pattern spec (a file or `builtin:NAME`) and the pattern it loaded.
    pub pattern: Option<(String, Pattern)>,
    pub plan: Option<PlannedPart>,
    /// The Monte Carlo verdict, for the plan of its generation.
    pub validation: Option<(u64, PlanRiskReport)>,
    /// The twin's simulation, for the plan of its generation.
    pub simulation: Option<(u64, SimulateReport)>,
    /// A Start without a passed validation, and the reason the operator gave.
    pub override_reason: Option<(u64, String)>,
    pub job: Option<JobState>,
    next_generation: u64,
}

/// Why Start is not allowed yet (the first thing missing), or `None` when it is.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum StartBlocked {
    NoPlan,
    NotSimulated,
    NotValidated,
    ValidationFailed,
    JobRunning,
}

impl std::fmt::Display for StartBlocked {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            StartBlocked::NoPlan => "plan a part first",
            StartBlocked::NotSimulated => "simulate this plan first",
            StartBlocked::NotValidated => "validate this plan first (or override with a reason)",
            StartBlocked::ValidationFailed => {
                "the validation said no-go: replan, or override with a reason"
            }
            StartBlocked::JobRunning => "a job is running",
        })
    }
}

impl Session {
    pub fn new(dir: PathBuf) -> Self {
        Session {
            dir,
            ..Session::default()
        }
    }

    /// The generation the next plan gets (and forgets every check of the last one).
    pub fn new_plan(
        &mut self,
        report: PlanReport,
        settings: planner::Settings,
        plan_path: PathBuf,
        gcode_path: PathBuf,
    ) {
        self.next_generation += 1;
        self.plan = Some(PlannedPart {
            report,
            settings,
            plan_path,
            gcode_path,
            generation: self.next_generation,
        });
        self.validation = None;
        self.simulation = None;
        self.override_reason = None;
    }

    /// A new block or map makes the plan on the old one meaningless.
    pub fn forget_plan(&mut self) {
        self.plan = None;
        self.validation = None;
        self.simulation = None;
        self.override_reason = None;
    }

    pub fn generation(&self) -> Option<u64> {
        self.plan.as_ref().map(|p| p.generation)
    }

    /// The simulation of the current plan, if there is one.
    pub fn current_simulation(&self) -> Option<&SimulateReport> {
        self.simulation
            .as_ref()
            .filter(|(g, _)| Some(*g) == self.generation())
            .map(|(_, s)| s)
    }

    pub fn current_validation(&self) -> Option<&PlanRiskReport> {
        self.validation
            .as_ref()
            .filter(|(g, _)| Some(*g) == self.generation())
            .map(|(_, v)| v)
    }

    pub fn job_running(&self) -> bool {
        self.job
            .as_ref()
            .is_some_and(|j| j.summary.is_none() && j.fault.is_none())
    }

    /// What Start depends on, as it stands.
    pub fn checks(&self) -> Checks {
        Checks {
            plan: self.generation(),
            simulated: self.simulation.as_ref().map(|(g, _)| *g),
            validated: self.validation.as_ref().map(|(g, v)| (*g, v.go)),
            override_reason: self.override_reason.clone(),
            job_running: self.job_running(),
        }
    }

    pub fn start_blocked(&self) -> Option<StartBlocked> {
        self.checks().start_blocked()
    }
}

/// The facts Start depends on: which plan (generation) was simulated and validated, with
/// what verdict, and the override.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Checks {
    pub plan: Option<u64>,
    pub simulated: Option<u64>,
    pub validated: Option<(u64, bool)>,
    pub override_reason: Option<(u64, String)>,
    pub job_running: bool,
}

impl Checks {
    /// The paper's rule: Start only after a simulation of the loaded plan, and here also
    /// after a passed validation of it — or an override that gave its reason.
    pub fn start_blocked(&self) -> Option<StartBlocked> {
        let Some(g) = self.plan else {
            return Some(StartBlocked::NoPlan);
        };
        if self.job_running {
            return Some(StartBlocked::JobRunning);
        }
        if self.simulated != Some(g) {
            return Some(StartBlocked::NotSimulated);
        }
        let overridden = self
            .override_reason
            .as_ref()
            .is_some_and(|(og, reason)| *og == g && !reason.trim().is_empty());
        match self.validated {
            _ if overridden => None,
            Some((vg, true)) if vg == g => None,
            Some((vg, false)) if vg == g => Some(StartBlocked::ValidationFailed),
            _ => Some(StartBlocked::NotValidated),
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn start_needs_a_plan_a_simulation_and_a_passed_validation() {
        let mut c = Checks::default();
        assert_eq!(c.start_blocked(), Some(StartBlocked::NoPlan));
        c.plan = Some(1);
        assert_eq!(c.start_blocked(), Some(StartBlocked::NotSimulated));
        c.simulated = Some(1);
        assert_eq!(c.start_blocked(), Some(StartBlocked::NotValidated));
        c.validated = Some((1, false));
        assert_eq!(c.start_blocked(), Some(StartBlocked::ValidationFailed));
        c.validated = Some((1, true));
        assert_eq!(c.start_blocked(), None);
        c.job_running = true;
        assert_eq!(c.start_blocked(), Some(StartBlocked::JobRunning));
    }

    #[test]
    fn checks_of_an_earlier_plan_do_not_count() {
        let c = Checks {
            plan: Some(2),
            simulated: Some(1),
            validated: Some((2, true)),
            ..Checks::default()
        };
        assert_eq!(c.start_blocked(), Some(StartBlocked::NotSimulated));
        let c = Checks {
            plan: Some(2),
            simulated: Some(2),
            validated: Some((1, true)),
            ..Checks::default()
        };
        assert_eq!(c.start_blocked(), Some(StartBlocked::NotValidated));
    }

    #[test]
    fn an_override_needs_a_reason_and_holds_for_its_plan_only() {
        let mut c = Checks {
            plan: Some(3),
            simulated: Some(3),
            validated: Some((3, false)),
            override_reason: Some((3, "   ".into())),
            ..Checks::default()
        };
        assert_eq!(c.start_blocked(), Some(StartBlocked::ValidationFailed));
        c.override_reason = Some((3, "scrap block, trial cut".into()));
        assert_eq!(c.start_blocked(), None);
        c.override_reason = Some((2, "scrap block, trial cut".into()));
        assert_eq!(c.start_blocked(), Some(StartBlocked::ValidationFailed));
        // An override does not stand in for the simulation.
        c.override_reason = Some((3, "scrap block".into()));
        c.simulated = None;
        assert_eq!(c.start_blocked(), Some(StartBlocked::NotSimulated));
    }

    #[test]
    fn a_new_plan_forgets_the_checks_of_the_last_one() {
        let mut s = Session::new(PathBuf::from("/tmp"));
        s.next_generation = 4;
        s.override_reason = Some((4, "x".into()));
        s.forget_plan();
        assert!(s.override_reason.is_none());
        assert_eq!(s.start_blocked(), Some(StartBlocked::NoPlan));
    }
}
