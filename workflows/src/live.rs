//! The live view of a running job: each position the controller reports, set against
//! where the machine twin says the head should be at that moment of the job, and the
//! plunges as the controller carried them out (where it reported the knife at the
//! bottom, not where they were planned). `run` streams it to Rerun; the console draws it.

use scenes::geom::Vec2;
use scenes::machine::MachineSettings;
use sim::machine::Run;

/// What one reported position means.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation {
    /// The job's clock: seconds since its first report.
    pub job_time_s: f64,
    /// Where the twin has the head at that time (machine frame X, Y, Z, A).
    pub expected: [f64; 4],
    /// Distance in X/Y from the reported head to the twin's, mm.
    pub deviation_mm: f64,
    /// The knife point in the block frame, as reported.
    pub knife_in_block: Vec2,
    /// A plunge that reached its bottom at this report: the knife point where the
    /// controller said it was (block frame).
    pub plunge: Option<Vec2>,
}

/// Follows a job's reports.
#[derive(Clone, Debug)]
pub struct LiveView {
    twin: Run,
    machine: MachineSettings,
    t0: Option<f64>,
    /// Below this Z the knife is in the block (half way between safe Z and the program's
    /// shallowest plunge).
    z_down_mm: f64,
    down: bool,
    deepest: Option<(f64, Vec2)>,
    pub plunges: Vec<Vec2>,
    pub worst_deviation_mm: f64,
}

impl LiveView {
    /// `twin`: the twin's run of the same program (`sim::machine::run`).
    pub fn new(twin: Run, machine: &MachineSettings) -> Self {
        // Half way down to the shallowest plunge the program makes (the machine's
        // bottom when it makes none).
        let bottom = twin
            .plunges
            .iter()
            .map(|p| p.z_mm)
            .fold(f64::NEG_INFINITY, f64::max);
        let bottom = if bottom.is_finite() {
            bottom
        } else {
            machine.z_min_mm
        };
        LiveView {
            z_down_mm: 0.5 * (machine.safe_z_mm + bottom),
            twin,
            machine: machine.clone(),
            t0: None,
            down: false,
            deepest: None,
            plunges: Vec::new(),
            worst_deviation_mm: 0.0,
        }
    }

    pub fn cycle_time_s(&self) -> f64 {
        self.twin.cycle_time_s
    }

    /// Takes in a report: the controller's time and position in work coordinates (the program's frame).
    pub fn observe(&mut self, time_s: f64, work_mm: [f64; 4]) -> Observation {
        let t0 = *self.t0.get_or_insert(time_s);
        let job_time_s = time_s - t0;
        let expected = self.twin.state_at(job_time_s);
        let deviation_mm =
            ((expected[0] - work_mm[0]).powi(2) + (expected[1] - work_mm[1]).powi(2)).sqrt();
        self.worst_deviation_mm = self.worst_deviation_mm.max(deviation_mm);
        let knife_in_block = self
            .machine
            .knife_for_head(Vec2::new(work_mm[0], work_mm[1]), work_mm[3])
            - self.machine.machine_from_block();
        let mut plunge = None;
        if work_mm[2] < self.z_down_mm {
            self.down = true;
            if self.deepest.is_none_or(|(z, _)| work_mm[2] < z) {
                self.deepest = Some((work_mm[2], knife_in_block));
            }
        } else if self.down {
            // Back up: the plunge is where the knife was deepest.
            self.down = false;
            if let Some((_, at)) = self.deepest.take() {
                self.plunges.push(at);
                plunge = Some(at);
            }
        }
        Observation {
            job_time_s,
            expected,
            deviation_mm,
            knife_in_block,
            plunge,
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn program() -> (String, MachineSettings) {
        let m = MachineSettings::default();
        let text = format!(
            "G21 G90\nG0 Z{safe}\nG0 X100 Y100 A0\nG1 Z{low} F600\nG1 Z{safe} F1200\nG0 X140 Y100 A90\nG1 Z{low} F600\nG1 Z{safe} F1200\n",
            safe = m.safe_z_mm,
            low = m.z_min_mm
        );
        (text, m)
    }

    #[test]
    fn the_twin_run_reported_back_has_no_deviation_and_its_plunges_where_it_made_them() {
        let (text, m) = program();
        let motion = sim::machine::MotionSettings::for_machine(&m);
        let run = sim::machine::run(&text, &motion, &m).unwrap();
        let mut live = LiveView::new(run.clone(), &m);
        // Reports every 20 ms of the twin's own motion, its clock starting at 5 s.
        let mut t = 0.0;
        while t <= run.cycle_time_s + 0.1 {
            let o = live.observe(5.0 + t, run.state_at(t));
            assert!(o.deviation_mm < 1e-9, "{o:?}");
            t += 0.02;
        }
        assert_eq!(live.plunges.len(), 2, "{:?}", live.plunges);
        for (got, k) in live.plunges.iter().zip(&run.plunges) {
            assert!(
                got.dist(k.knife_in_block) < 1e-6,
                "{got:?} vs {:?}",
                k.knife_in_block
            );
        }
    }

    #[test]
    fn a_machine_that_lags_shows_the_lag_as_deviation() {
        let (text, m) = program();
        let motion = sim::machine::MotionSettings::for_machine(&m);
        let run = sim::machine::run(&text, &motion, &m).unwrap();
        let mut live = LiveView::new(run.clone(), &m);
        let mut worst_true = 0.0f64;
        let mut t = 0.0;
        while t <= run.cycle_time_s {
            // The machine runs 0.1 s behind the twin.
            let late = run.state_at((t - 0.1).max(0.0));
            let now = run.state_at(t);
            worst_true =
                worst_true.max(((late[0] - now[0]).powi(2) + (late[1] - now[1]).powi(2)).sqrt());
            live.observe(t, late);
            t += 0.01;
        }
        assert!(worst_true > 1.0, "the program moves: {worst_true}");
        assert!((live.worst_deviation_mm - worst_true).abs() < 1e-6);
    }
}
