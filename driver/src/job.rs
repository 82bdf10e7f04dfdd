//! A job: a G-code program read for streaming. Comments and blank lines are dropped
//! (they would only fill the controller's buffer); every line keeps its source line
//! number, the planner blocks it makes, where it leaves the machine, and which cut it
//! belongs to. A cut is found from the motion, not from comments: a feed move straight
//! down (the plunge) and the next move that raises the knife (the retract).

use serde::Serialize;
use twin::{Interpreter, MotionSettings, TwinError};

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum JobError {
    #[error("{file}: {source}")]
    Program {
        file: String,
        #[source]
        source: TwinError,
    },
    #[error("{file}: the program has no motion")]
    Empty { file: String },
    #[error("{file}: line {line} moves {axis} to {value:.3}, outside the travel {min:.3}..{max:.3} in work coordinates ({basis}); move the part or check the settings")]
    OutOfTravel {
        file: String,
        line: usize,
        axis: char,
        value: f64,
        min: f64,
        max: f64,
        /// Where the limits come from.
        basis: String,
    },
}

/// The lines of one cut (indices into [`Job::lines`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct CutLines {
    /// First line after the previous cut's retract (the move to this cut).
    pub approach: usize,
    pub plunge: usize,
    pub retract: usize,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Job {
    /// The file (or a name) for messages.
    pub source: String,
    /// Lines to send, stripped.
    pub lines: Vec<String>,
    /// 1-based line in the source for each.
    pub source_line: Vec<usize>,
    /// Planner blocks made by lines `0..i`.
    pub blocks_prefix: Vec<usize>,
    /// Position after each line, in work coordinates (the program's own).
    pub end: Vec<[f64; 4]>,
    /// The position assumed before the first line.
    pub start: [f64; 4],
    pub cuts: Vec<CutLines>,
    /// Each cut's number in the whole program (a resumed job has only the cuts left).
    pub cut_ids: Vec<usize>,
    /// Cuts in the whole program.
    pub cuts_in_program: usize,
    /// FNV-1a of the source text: a journal belongs to one program.
    pub program_hash: String,
    /// Z the knife travels at between cuts (before the first plunge).
    pub safe_z_mm: f64,
    /// Send every line with its number (`N1`, `N2`, … for the job's lines in order), so
    /// that the controller's status reports say which line runs (`Ln:`).
    pub numbered: bool,
}

/// FNV-1a 64-bit, hex.
pub fn fnv1a(text: &str) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in text.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// A line without its comment and surrounding blanks.
fn strip(line: &str) -> String {
    let mut out = String::new();
    let mut depth = 0;
    for c in line.chars() {
        match c {
            ';' if depth == 0 => break,
            '(' => depth += 1,
            ')' if depth > 0 => depth -= 1,
            _ if depth == 0 => out.push(c),
            _ => {}
        }
    }
    out.trim().to_string()
}

impl Job {
    /// Reads `program` (from `source`) with the machine twin's interpreter, starting at
    /// `start` (the machine position before the job).
    pub fn parse(
        source: &str,
        program: &str,
        motion: &MotionSettings,
        start: [f64; 4],
    ) -> Result<Job, JobError> {
        let mut interp = Interpreter::new(start);
        let mut job = Job {
            source: source.to_string(),
            lines: Vec::new(),
            source_line: Vec::new(),
            blocks_prefix: vec![0],
            end: Vec::new(),
            start,
            cuts: Vec::new(),
            cut_ids: Vec::new(),
            cuts_in_program: 0,
            program_hash: fnv1a(program),
            safe_z_mm: start[2],
            numbered: false,
        };
        let mut approach = 0;
        let mut open_plunge: Option<usize> = None;
        let mut moved = false;
        for (i, raw) in program.split('\n').enumerate() {
            let text = strip(raw);
            if text.is_empty() || text == "%" {
                continue;
            }
            let mv = interp
                .line(raw, i + 1, motion)
                .map_err(|e| JobError::Program {
                    file: source.to_string(),
                    source: e,
                })?;
            let k = job.lines.len();
            let blocks = usize::from(mv.is_some_and(|m| !m.is_empty()));
            job.lines.push(text);
            job.source_line.push(i + 1);
            job.blocks_prefix.push(job.blocks_prefix[k] + blocks);
            job.end.push(interp.pos);
            if let Some(m) = mv.filter(|m| !m.is_empty()) {
                moved = true;
                if m.is_plunge() {
                    if open_plunge.is_none() {
                        if job.cuts.is_empty() {
                            job.safe_z_mm = m.from[2];
                        }
                        open_plunge = Some(k);
                    }
                } else if m.raises() {
                    if let Some(p) = open_plunge.take() {
                        job.cuts.push(CutLines {
                            approach,
                            plunge: p,
                            retract: k,
                        });
                        approach = k + 1;
                    }
                }
            }
        }
        if !moved {
            return Err(JobError::Empty {
                file: source.to_string(),
            });
        }
        job.cut_ids = (0..job.cuts.len()).collect();
        job.cuts_in_program = job.cuts.len();
        Ok(job)
    }

    /// Line `i` as sent: numbered `N{i+1}` when the job is [`Job::numbered`].
    pub fn wire(&self, i: usize) -> std::borrow::Cow<'_, str> {
        match self.lines.get(i) {
            Some(l) if self.numbered => format!("N{} {l}", i + 1).into(),
            Some(l) => l.as_str().into(),
            None => "".into(),
        }
    }

    /// Lines carried out when the controller reports line `ln` (1-based, as sent) running:
    /// the lines before it.
    pub fn executed_at_line_number(&self, ln: u32) -> Option<usize> {
        self.numbered
            .then(|| (ln as usize).saturating_sub(1).min(self.lines.len()))
    }

    /// Planner blocks made by the whole job.
    pub fn blocks(&self) -> usize {
        self.blocks_prefix.last().copied().unwrap_or(0)
    }

    /// Cuts whose plunge is among lines `0..lines` carried out.
    pub fn cuts_done(&self, lines: usize) -> usize {
        self.cuts.partition_point(|c| c.plunge < lines)
    }

    /// Cuts whose retract is among lines `0..lines` acknowledged.
    pub fn cuts_through(&self, lines: usize) -> usize {
        self.cuts.partition_point(|c| c.retract < lines)
    }

    /// The program's cut number of this job's `k`-th cut (the program's count past the end).
    pub fn program_cut(&self, k: usize) -> usize {
        self.cut_ids.get(k).copied().unwrap_or(self.cuts_in_program)
    }

    /// Checks every position against travel limits in work coordinates, naming the line;
    /// `basis` says where the limits come from.
    pub fn check_travel(&self, min: [f64; 4], max: [f64; 4], basis: &str) -> Result<(), JobError> {
        // An axis is checked from the line that first moves it: until then it stays
        // wherever the machine stands when the job starts (the start assumed is a guess).
        let mut moved = [false; 4];
        for (k, p) in self.end.iter().enumerate() {
            for i in 0..4 {
                moved[i] |= (p[i] - self.start[i]).abs() > 1e-9;
                if !moved[i] {
                    continue;
                }
                if p[i] < min[i] - 1e-6 || p[i] > max[i] + 1e-6 {
                    return Err(JobError::OutOfTravel {
                        file: self.source.clone(),
                        line: self.source_line[k],
                        axis: ['X', 'Y', 'Z', 'A'][i],
                        value: p[i],
                        min: min[i],
                        max: max[i],
                        basis: basis.to_string(),
                    });
                }
            }
        }
        Ok(())
    }

    /// Where the machine is after lines `0..lines` (`start` before any).
    pub fn position_after(&self, lines: usize, start: [f64; 4]) -> [f64; 4] {
        lines
            .checked_sub(1)
            .and_then(|k| self.end.get(k))
            .copied()
            .unwrap_or(start)
    }

    /// Which lines a machine standing at `pos` has carried out, looking at lines
    /// `from..to`: a count `k` such that `pos` lies on line `k`'s move (or at its end:
    /// `k + 1`). None when `pos` is on none of them (within `tol_mm`). The same point can
    /// lie on several lines — a cut's retract ends where its approach ended, and a plunge
    /// and its retract share a slot — and then the earliest reading wins: the cut is done
    /// again rather than skipped. Nothing the controller said tells them apart: it
    /// acknowledges a line when it plans it, far ahead of its motion (the real grblHAL
    /// core, stopped over a cut it had not yet plunged with every line acknowledged, was
    /// once read as having made it).
    pub fn locate(
        &self,
        pos: [f64; 4],
        from: usize,
        to: usize,
        start: [f64; 4],
        tol_mm: f64,
    ) -> Option<usize> {
        let to = to.min(self.lines.len());
        let d =
            |a: [f64; 4], b: [f64; 4]| (0..4).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt();
        // Lines done, in the order of the program.
        let mut found: Vec<usize> = Vec::new();
        if from == 0 && d(pos, start) <= tol_mm {
            found.push(0);
        }
        for k in from..to {
            let b = self.end[k];
            let a = self.position_after(k, start);
            if d(pos, b) <= tol_mm {
                found.push(k + 1);
                continue;
            }
            let ab = d(a, b);
            if ab > 0.0 {
                let t = (0..4).map(|i| (pos[i] - a[i]) * (b[i] - a[i])).sum::<f64>() / (ab * ab);
                if (0.0..=1.0).contains(&t) {
                    let q: [f64; 4] = std::array::from_fn(|i| a[i] + t * (b[i] - a[i]));
                    if d(pos, q) <= tol_mm {
                        found.push(k);
                    }
                }
            }
        }
        found.first().copied()
    }

    /// The job that finishes this one after `cuts_done` cuts, for a machine standing at
    /// `pos`: the modal preamble (with the feed), the knife to safe Z first, then every
    /// line from the next cut's approach, keeping their source line numbers. The cuts in
    /// `done_beyond` (after `cuts_done`, already carried out: a controller without an
    /// error latch ran on past a refused line) lose their plunge. Called on the whole
    /// program.
    pub fn resume_after(
        &self,
        cuts_done: usize,
        feed_mm_min: f64,
        pos: [f64; 4],
        done_beyond: &[usize],
    ) -> Job {
        let first = self
            .cuts
            .get(cuts_done)
            .map_or(self.lines.len(), |c| c.approach);
        let safe = [pos[0], pos[1], self.safe_z_mm, pos[3]];
        let skipped: Vec<usize> = done_beyond
            .iter()
            .filter(|&&c| c >= cuts_done)
            .filter_map(|&c| self.cuts.get(c).map(|l| l.plunge))
            .collect();
        let kept: Vec<usize> = (first..self.lines.len())
            .filter(|k| !skipped.contains(k))
            .collect();
        let mut lines = vec![
            format!("G21 G90 G17 G94 F{feed_mm_min:.0}"),
            format!("G0 Z{:.3}", self.safe_z_mm),
        ];
        lines.extend(kept.iter().map(|&k| self.lines[k].clone()));
        let mut end = vec![pos, safe];
        // Without its plunge a cut's retract stays where its approach ended.
        let mut last = safe;
        for &k in &kept {
            last = if skipped.contains(&k.wrapping_sub(1)) {
                last
            } else {
                self.end[k]
            };
            end.push(last);
        }
        // Blocks: a line makes one when it moves the machine (as `parse` counts them).
        let mut blocks_prefix = vec![0];
        let mut prev = pos;
        for e in &end {
            let moves = (0..4).map(|i| (e[i] - prev[i]).powi(2)).sum::<f64>().sqrt() >= 1e-9;
            blocks_prefix.push(blocks_prefix[blocks_prefix.len() - 1] + usize::from(moves));
            prev = *e;
        }
        let shift = |k: usize| kept.partition_point(|&j| j < k) + 2;
        let mut source_line = vec![0, 0];
        source_line.extend(kept.iter().map(|&k| self.source_line[k]));
        let left: Vec<usize> = (cuts_done.min(self.cuts.len())..self.cuts.len())
            .filter(|c| !skipped.contains(&self.cuts[*c].plunge))
            .collect();
        Job {
            source: format!("{} (resumed after cut {cuts_done})", self.source),
            lines,
            source_line,
            blocks_prefix,
            end,
            start: pos,
            cuts: left
                .iter()
                .map(|&c| {
                    let c = self.cuts[c];
                    CutLines {
                        approach: shift(c.approach),
                        plunge: shift(c.plunge),
                        retract: shift(c.retract),
                    }
                })
                .collect(),
            cut_ids: left.iter().map(|&c| self.cut_ids[c]).collect(),
            cuts_in_program: self.cuts_in_program,
            program_hash: self.program_hash.clone(),
            safe_z_mm: self.safe_z_mm,
            numbered: self.numbered,
        }
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use scenes::machine::MachineSettings;

    const PROGRAM: &str = "(two cuts)\nG21 G90 G17 G94\nG0 Z5.000 A0.000\n(cut 0)\nG0 X100 Y100 A0\nG1 Z-12 A0 F9000\nG0 Z5 A0\n(cut 1)\nG0 X120 Y100 A30\nG1 Z-12 A30 F9000\nG0 Z5 A30\nM2\n";

    fn job() -> Job {
        let m = MachineSettings::default();
        Job::parse("t.nc", PROGRAM, &MotionSettings::for_machine(&m), [0.0; 4]).unwrap()
    }

    #[test]
    fn cuts_are_found_from_the_motion() {
        let j = job();
        assert_eq!(j.lines.len(), 9);
        assert_eq!(j.lines[0], "G21 G90 G17 G94");
        assert_eq!(j.source_line[0], 2);
        assert_eq!(
            j.cuts,
            vec![
                CutLines {
                    approach: 0,
                    plunge: 3,
                    retract: 4
                },
                CutLines {
                    approach: 5,
                    plunge: 6,
                    retract: 7
                }
            ]
        );
        assert_eq!(j.safe_z_mm, 5.0);
        // G21…, then six moves; M2 makes none.
        assert_eq!(j.blocks(), 7);
        assert_eq!(j.cuts_done(4), 1);
        assert_eq!(j.cuts_done(3), 0);
        assert_eq!(j.cuts_through(5), 1);
    }

    #[test]
    fn the_position_tells_which_lines_ran() {
        let j = job();
        let start = [0.0; 4];
        // At the bottom of cut 1's plunge: lines 0..7 done.
        assert_eq!(
            j.locate([120.0, 100.0, -12.0, 30.0], 0, 9, start, 1e-3),
            Some(7)
        );
        // Half way down (or up) cut 0: the plunge is taken as under way.
        assert_eq!(
            j.locate([100.0, 100.0, -3.5, 0.0], 0, 9, start, 1e-3),
            Some(3)
        );
        // Over cut 1 at safe Z: the approach ended there, and so did the retract; the cut
        // is taken as not made (done again rather than skipped)...
        assert_eq!(
            j.locate([120.0, 100.0, 5.0, 30.0], 0, 9, start, 1e-3),
            Some(6)
        );
        // ...unless the lines known to have run are past its plunge: then its retract ran.
        assert_eq!(
            j.locate([120.0, 100.0, 5.0, 30.0], 7, 9, start, 1e-3),
            Some(8)
        );
        assert_eq!(j.locate([7.0, 7.0, 7.0, 7.0], 0, 9, start, 1e-3), None);
    }

    #[test]
    fn a_cut_done_past_a_refused_line_loses_its_plunge_on_resume() {
        // Cut 0 was refused, cut 1 ran on past it: the resume cuts 0 and not 1.
        let j = job();
        let r = j.resume_after(0, 9000.0, [120.0, 100.0, 5.0, 30.0], &[1]);
        assert_eq!(r.cuts.len(), 1);
        assert_eq!(r.cut_ids, vec![0]);
        assert_eq!(r.cuts_in_program, 2);
        assert_eq!(r.program_cut(1), 2);
        let plunges = r.lines.iter().filter(|l| l.starts_with("G1 Z-12")).count();
        assert_eq!(plunges, 1, "{:?}", r.lines);
        let m = MachineSettings::default();
        let again = Job::parse(
            "r.nc",
            &r.lines.join("\n"),
            &MotionSettings::for_machine(&m),
            [120.0, 100.0, 5.0, 30.0],
        )
        .unwrap();
        // From the plunge of the cut left on, the resumed job is the program it sends.
        let from = r.cuts[0].plunge;
        assert_eq!(again.end[from..], r.end[from..]);
        assert_eq!(
            (again.cuts[0].plunge, again.cuts[0].retract),
            (r.cuts[0].plunge, r.cuts[0].retract)
        );
    }

    #[test]
    fn a_resumed_job_starts_with_the_knife_up_and_skips_the_done_cuts() {
        let j = job();
        let r = j.resume_after(1, 9000.0, [100.0, 100.0, -12.0, 0.0], &[]);
        assert_eq!(r.lines[1], "G0 Z5.000");
        assert_eq!(r.lines[2], "G0 X120 Y100 A30");
        assert_eq!(r.cuts.len(), 1);
        assert_eq!(r.lines[r.cuts[0].plunge], "G1 Z-12 A30 F9000");
        assert_eq!(r.blocks(), 4);
        let m = MachineSettings::default();
        let again = Job::parse(
            "r.nc",
            &r.lines.join("\n"),
            &MotionSettings::for_machine(&m),
            [100.0, 100.0, -12.0, 0.0],
        )
        .unwrap();
        assert_eq!(again.blocks_prefix, r.blocks_prefix);
        assert_eq!(again.end, r.end);
    }

    #[test]
    fn bad_programs_name_the_file_and_line() {
        let m = MotionSettings::for_machine(&MachineSettings::default());
        let e = Job::parse("bad.nc", "G21\nG1 X10\n", &m, [0.0; 4]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "bad.nc: line 2: a feed move without a feed rate (give F)"
        );
        assert!(matches!(
            Job::parse("e.nc", "(nothing)\n", &m, [0.0; 4]),
            Err(JobError::Empty { .. })
        ));
        let j = Job::parse("t.nc", PROGRAM, &m, [0.0; 4]).unwrap();
        let e = j
            .check_travel([0.0, 0.0, -50.0, -1e9], [110.0, 1000.0, 100.0, 1e9], "test")
            .unwrap_err();
        assert!(e.to_string().contains("line 9 moves X to 120.000"), "{e}");
    }
}
