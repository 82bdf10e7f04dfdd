//! The live view of a running job: each position the controller reports, set against
//! the machine twin's run of the same program, and the plunges as the controller carried
//! them out (where it reported the knife at the bottom, not where they were planned).
//! `run` streams it to Rerun; the console draws it.
//!
//! The comparison follows the job's progress, not the wall clock: each report is matched
//! to the nearest point (X, Y, Z) of the twin's run a little ahead of the last match, so a
//! feed hold, a late start or a slower controller does not read as the head being off its
//! path; how far the machine is behind the twin is reported apart (`behind_s`). A machine
//! faster than the twin (a higher speed factor or rates) is found further on, where it is
//! on the twin's path. Until the head first reaches the program's first X/Y target it
//! comes from wherever it stood when the job started (after a scan or a jog), not from
//! the twin's origin: that approach is measured against the straight line from there.

use scenes::geom::Vec2;
use scenes::machine::MachineSettings;
use twin::Run;

/// How near the twin's path a head further on than the report's interval allows must be
/// for it to be matched there, mm: twice the 0.1 mm within which [`LiveView::track`]
/// takes the earliest passage (a head just past a plunge is matched to the plunge).
const ON_PATH_MM: f64 = 0.2;

/// What one reported position means.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Observation {
    /// The job's clock: seconds since its first report.
    pub job_time_s: f64,
    /// Where the twin has the head at the matched point of its run (X, Y, Z, A).
    pub expected: [f64; 4],
    /// Distance in X/Y from the reported head to the twin's path there, mm.
    pub deviation_mm: f64,
    /// How far the machine is behind the twin: the job's clock less the twin's time at
    /// the matched point, s (holds included).
    pub behind_s: f64,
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
    /// The controller's clock at the last report.
    last_s: Option<f64>,
    /// The twin's time matched to the last report.
    cursor_s: f64,
    /// Where the head stood at the first report, and whether it has reached the
    /// program's first X/Y target since.
    start: Option<[f64; 4]>,
    arrived: bool,
    /// The approach's nearest X/Y distance to the first target so far, mm, and the
    /// controller's clock when the head was first that near.
    approach_nearest: (f64, f64),
    /// The end of the twin's first X/Y move, s (none when the program makes none).
    approach_end_s: Option<f64>,
    /// Below this Z the knife is in the block (half way between safe Z and the program's
    /// shallowest plunge).
    z_down_mm: f64,
    down: bool,
    deepest: Option<(f64, Vec2)>,
    pub plunges: Vec<Vec2>,
    pub worst_deviation_mm: f64,
}

impl LiveView {
    /// `twin`: the twin's run of the same program (`twin::run`).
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
        let approach_end_s = twin
            .moves
            .iter()
            .find(|m| (m.to[0] - m.from[0]).hypot(m.to[1] - m.from[1]) > 1e-9)
            .map(|m| m.start_s + m.duration_s);
        LiveView {
            z_down_mm: 0.5 * (machine.safe_z_mm + bottom),
            twin,
            machine: machine.clone(),
            t0: None,
            last_s: None,
            cursor_s: 0.0,
            start: None,
            arrived: false,
            approach_nearest: (f64::INFINITY, 0.0),
            approach_end_s,
            down: false,
            deepest: None,
            plunges: Vec::new(),
            worst_deviation_mm: 0.0,
        }
    }

    pub fn cycle_time_s(&self) -> f64 {
        self.twin.cycle_time_s
    }

    /// The twin's time nearest (X, Y, Z) to `work_mm` from the last match up to `ahead_s`
    /// past it: sampled, then narrowed by ternary search about the best sample; the
    /// earliest of equal distances.
    fn track(&self, work_mm: [f64; 4], ahead_s: f64) -> f64 {
        self.track_from(self.cursor_s, work_mm, ahead_s)
    }

    /// [`track`](Self::track) from `from_s` of the twin's run.
    fn track_from(&self, from_s: f64, work_mm: [f64; 4], ahead_s: f64) -> f64 {
        let end = (from_s + ahead_s).min(self.twin.cycle_time_s.max(from_s));
        let gap = |t: f64| {
            let e = self.twin.state_at(t);
            (0..3).map(|i| (e[i] - work_mm[i]).powi(2)).sum::<f64>()
        };
        let span = end - from_s;
        let samples = ((span / 0.002).ceil() as usize).clamp(1, 4000);
        let step = span / samples as f64;
        let gaps: Vec<(f64, f64)> = (0..=samples)
            .map(|k| {
                let t = from_s + step * k as f64;
                (gap(t), t)
            })
            .collect();
        // The earliest sample as near as the nearest (within 0.1 mm): the run passes the
        // same point more than once (a plunge starts and ends at it), and the head is at the
        // first of them until it has gone on.
        // That sample is followed down to its own nearest (the local minimum it leads to).
        let nearest = gaps.iter().map(|g| g.0).fold(f64::INFINITY, f64::min);
        let mut k = gaps
            .iter()
            .position(|g| g.0.sqrt() <= nearest.sqrt() + 0.1)
            .unwrap_or(0);
        while k + 1 < gaps.len() && gaps[k + 1].0 <= gaps[k].0 {
            k += 1;
        }
        let mut best = gaps[k];
        if step > 0.0 {
            let (mut lo, mut hi) = ((best.1 - step).max(from_s), (best.1 + step).min(end));
            for _ in 0..60 {
                let (a, b) = (lo + (hi - lo) / 3.0, hi - (hi - lo) / 3.0);
                if gap(a) <= gap(b) {
                    hi = b;
                } else {
                    lo = a;
                }
            }
            let t = 0.5 * (lo + hi);
            if gap(t) < best.0 {
                best = (gap(t), t);
            }
        }
        best.1
    }

    /// The nearest the twin's run past `from_s` comes to the head (X/Y): its time and the
    /// distance, looking four times further each time from `ahead_s` until within
    /// [`ON_PATH_MM`] or to the end of the run.
    fn nearest_ahead(&self, from_s: f64, work_mm: [f64; 4], ahead_s: f64) -> (f64, f64) {
        let mut ahead_s = ahead_s.max(0.1);
        let mut best = (from_s, f64::INFINITY);
        loop {
            ahead_s *= 4.0;
            let t = self.track_from(from_s, work_mm, ahead_s);
            let e = self.twin.state_at(t);
            let d = Vec2::new(e[0], e[1]).dist(Vec2::new(work_mm[0], work_mm[1]));
            if d < best.1 {
                best = (t, d);
            }
            if d <= ON_PATH_MM || from_s + ahead_s >= self.twin.cycle_time_s {
                return best;
            }
        }
    }

    /// Takes in a report: the controller's time and position in work coordinates (the program's frame).
    pub fn observe(&mut self, time_s: f64, work_mm: [f64; 4]) -> Observation {
        /// How far past the last report's interval a match may look, s (a report's jitter).
        const SLACK_S: f64 = 0.5;
        /// How near the first X/Y target the head counts as arrived, mm.
        const ARRIVED_MM: f64 = 0.05;
        /// How far from its nearest point to the target the head has gone on, mm.
        const LEFT_MM: f64 = 0.1;
        let t0 = *self.t0.get_or_insert(time_s);
        let job_time_s = time_s - t0;
        let interval = self.last_s.map_or(0.0, |l| (time_s - l).max(0.0));
        self.last_s = Some(time_s);
        let start = *self.start.get_or_insert(work_mm);
        let xy = |a: [f64; 4]| Vec2::new(a[0], a[1]);
        // The approach: from where the head stood to the first target, until it arrives.
        let mut since_s = interval;
        let approach = match self.approach_end_s {
            Some(end) if !self.arrived => {
                let target = self.twin.state_at(end);
                let gap = xy(work_mm).dist(xy(target));
                if gap < self.approach_nearest.0 {
                    self.approach_nearest = (gap, time_s);
                }
                // Arrived: at the target, or gone on from its nearest point to the target (a
                // head off its path never reaches the target itself); the match then looks
                // ahead over the time since it was nearest.
                if gap <= ARRIVED_MM || gap > self.approach_nearest.0 + LEFT_MM {
                    self.arrived = true;
                    self.cursor_s = end;
                    since_s = time_s - self.approach_nearest.1;
                    None
                } else {
                    let d =
                        scenes::geom::point_segment_distance(xy(work_mm), xy(start), xy(target)).0;
                    Some((target, d))
                }
            }
            _ => None,
        };
        // Still on the approach by its own test, but on the twin's path past it: a machine
        // faster than the twin has arrived and gone on between two reports.
        let approach = match (approach, self.approach_end_s) {
            (Some((_, d)), Some(end)) if d > ON_PATH_MM => {
                match self.nearest_ahead(end, work_mm, since_s + SLACK_S) {
                    (t, d) if d <= ON_PATH_MM => {
                        self.arrived = true;
                        self.cursor_s = t;
                        since_s = 0.0;
                        None
                    }
                    _ => approach,
                }
            }
            _ => approach,
        };
        let (expected, deviation_mm) = approach.unwrap_or_else(|| {
            let ahead_s = since_s + SLACK_S;
            let t = self.track(work_mm, ahead_s);
            let near = self.twin.state_at(t);
            let d = xy(near).dist(xy(work_mm));
            // Off the path within the report's interval: a machine faster than the twin
            // (`twin-serve --speed 8`, a controller with higher rates) may be further on,
            // where it is on the path. Only there: a nearer point off the path further on
            // would carry the match past where a head knocked off its path still is.
            let t = match d > ON_PATH_MM {
                true => match self.nearest_ahead(self.cursor_s, work_mm, ahead_s) {
                    (further, on) if on <= ON_PATH_MM => further,
                    _ => t,
                },
                false => t,
            };
            self.cursor_s = t;
            let e = self.twin.state_at(t);
            (e, xy(e).dist(xy(work_mm)))
        });
        let behind_s = job_time_s - self.cursor_s;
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
            behind_s,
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

    /// The twin's run of [`program`].
    fn twin_run() -> (Run, MachineSettings) {
        let (text, m) = program();
        let motion = twin::MotionSettings::for_machine(&m);
        (twin::run(&text, &motion, &m).unwrap(), m)
    }

    #[test]
    fn the_twin_run_reported_back_has_no_deviation_and_its_plunges_where_it_made_them() {
        let (run, m) = twin_run();
        let mut live = LiveView::new(run.clone(), &m);
        // Reports every 20 ms of the twin's own motion, its clock starting at 5 s.
        let mut t = 0.0;
        let mut last = None;
        while t <= run.cycle_time_s + 0.1 {
            let o = live.observe(5.0 + t, run.state_at(t));
            assert!(o.deviation_mm < 1e-6, "{o:?}");
            last = Some(o);
            t += 0.02;
        }
        // Done when the twin is done (the last report lands after the end of its run).
        let o = last.unwrap();
        assert!(o.behind_s.abs() < 0.11, "{o:?}");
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
    fn a_machine_that_lags_is_behind_but_on_its_path() {
        let (run, m) = twin_run();
        let mut live = LiveView::new(run.clone(), &m);
        let mut t = 0.0;
        let mut last = None;
        while t <= run.cycle_time_s {
            // The machine runs 0.1 s behind the twin, on the same path.
            last = Some(live.observe(t, run.state_at((t - 0.1).max(0.0))));
            t += 0.01;
        }
        assert!(
            live.worst_deviation_mm < 1e-3,
            "{}",
            live.worst_deviation_mm
        );
        let o = last.unwrap();
        assert!((o.behind_s - 0.1).abs() < 0.01, "{o:?}");
    }

    #[test]
    fn a_hold_a_late_start_and_another_start_position_are_no_deviation() {
        let (run, m) = twin_run();
        let mut live = LiveView::new(run.clone(), &m);
        // The head stands at (30, 60) (after a jog) for 2 s, then goes straight to the
        // first target at the twin's rapid speed, then follows the program, held for 5 s
        // in the middle of the second rapid.
        let first = run
            .moves
            .iter()
            .find(|mv| (mv.to[0] - mv.from[0]).hypot(mv.to[1] - mv.from[1]) > 0.0)
            .unwrap()
            .clone();
        let first_end = first.start_s + first.duration_s;
        let jogged = [30.0, 60.0, m.safe_z_mm, 0.0];
        let mut clock = 0.0;
        for _ in 0..100 {
            live.observe(clock, jogged);
            clock += 0.02;
        }
        for k in 0..=50 {
            let f = k as f64 / 50.0;
            let p: [f64; 4] = std::array::from_fn(|i| jogged[i] + (first.to[i] - jogged[i]) * f);
            live.observe(clock, p);
            clock += 0.02;
        }
        let hold_at = first_end + 0.6 * (run.cycle_time_s - first_end);
        let mut t = first_end;
        while t <= run.cycle_time_s {
            live.observe(clock, run.state_at(t));
            if (t - hold_at).abs() < 0.005 {
                for _ in 0..250 {
                    clock += 0.02;
                    live.observe(clock, run.state_at(t));
                }
            }
            t += 0.01;
            clock += 0.01;
        }
        assert!(
            live.worst_deviation_mm < 1e-3,
            "{}",
            live.worst_deviation_mm
        );
        assert_eq!(live.plunges.len(), 2);
        // A head 1 mm off its path shows 1 mm.
        let mut off = LiveView::new(run.clone(), &m);
        let mut t = 0.0;
        while t <= run.cycle_time_s {
            let mut p = run.state_at(t);
            if t > first_end {
                p[1] += 1.0;
            }
            off.observe(t, p);
            t += 0.01;
        }
        assert!(
            (off.worst_deviation_mm - 1.0).abs() < 0.05,
            "{}",
            off.worst_deviation_mm
        );
    }
}
