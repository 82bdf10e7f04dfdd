//! The machine bar, at the top of the window and never scrolled away: the machine's state
//! (coloured, with what it asks of the operator), where the head stands in work and
//! machine coordinates, the line it runs, cut k of n and the time left, and Feed hold,
//! Resume motion and Stop (knife up), with their keys (Space, Esc).

use super::*;
use workflows::progress::MachineState;

/// Space: feed hold, or resume a held job. Esc: stop the job, knife up.
pub const KEYS_HINT: &str = "Space hold/resume · Esc stop";

impl Console {
    /// The machine's state as the bar shows it: the connected controller's (its report
    /// follows every status a job or jog reads), else a job's last report.
    pub fn machine_state(&self) -> Option<MachineState> {
        self.controller
            .as_ref()
            .map(|c| c.state)
            .or(self.reading.map(|r| r.state))
    }

    /// Where the head stands, work coordinates, and the work offset: as for the state.
    fn machine_position(&self) -> Option<([f64; 4], [f64; 4])> {
        self.controller
            .as_ref()
            .map(|c| (c.work_mm, c.work_offset_mm))
            .or(self.reading.map(|r| (r.work_mm, r.work_offset_mm)))
    }

    /// Whether the operator has held the running job (Feed hold).
    pub fn job_held(&self) -> bool {
        self.running.as_ref().is_some_and(|r| r.hold.is_set())
    }

    /// Feed hold: the motion decelerates to a stop and waits, the buffer kept (nothing
    /// more is sent).
    pub fn feed_hold(&mut self) {
        if !self.session.job_running() || self.job_held() {
            return;
        }
        if let Some(r) = &self.running {
            r.hold.set();
        }
        if let Some(j) = &mut self.session.job {
            j.held_since = Some(std::time::Instant::now());
        }
    }

    /// Resume motion after a feed hold: the job goes on where it was.
    pub fn resume_motion(&mut self) {
        if !self.session.job_running() || !self.job_held() {
            return;
        }
        if let Some(r) = &self.running {
            r.hold.clear();
        }
        if let Some(j) = &mut self.session.job {
            if let Some(t) = j.held_since.take() {
                j.held_s += t.elapsed().as_secs_f64();
            }
        }
    }

    /// Stop (knife up): the safe stop, the journal kept for a resume.
    pub fn stop_job(&mut self) {
        if !self.session.job_running() {
            return;
        }
        if let Some(r) = &self.running {
            r.cancel.set();
        }
    }

    /// The job's keys. Esc stops whatever has focus (a stop is never held back by a text
    /// field); Space holds or resumes only when no field is being typed in.
    pub(super) fn job_keys(&mut self, ctx: &egui::Context) {
        if !self.session.job_running() {
            return;
        }
        let typing = ctx.egui_wants_keyboard_input();
        let (space, esc) = ctx.input(|i| {
            (
                i.key_pressed(egui::Key::Space),
                i.key_pressed(egui::Key::Escape),
            )
        });
        if esc {
            self.stop_job();
        } else if space && !typing {
            if self.job_held() {
                self.resume_motion();
            } else {
                self.feed_hold();
            }
        }
    }

    pub(super) fn machine_bar(&mut self, ui: &mut egui::Ui) {
        let state = self.machine_state();
        let (word, colour) = state_word(state);
        let asks = self.state_asks(state);
        ui.horizontal(|ui| {
            ui.label(RichText::new(word).strong().size(22.0).color(colour));
            ui.separator();
            let reported_a = self
                .controller
                .as_ref()
                .is_none_or(|c| c.axes_reported >= 4);
            ui.vertical(|ui| match self.machine_position() {
                Some((w, o)) => {
                    let text = |v: [f64; 4]| {
                        let a = if reported_a {
                            format!("  A {:>8.2}", v[3])
                        } else {
                            String::new()
                        };
                        format!("X {:>9.3}  Y {:>9.3}  Z {:>8.3}{a}", v[0], v[1], v[2])
                    };
                    ui.label(
                        RichText::new(format!("work    {}", text(w)))
                            .monospace()
                            .size(16.0),
                    );
                    let m: [f64; 4] = std::array::from_fn(|i| w[i] + o[i]);
                    ui.label(
                        RichText::new(format!("machine {}", text(m)))
                            .monospace()
                            .weak(),
                    );
                }
                None => {
                    ui.label(RichText::new("position not read yet").weak());
                }
            });
            ui.separator();
            ui.vertical(|ui| {
                if let Some(j) = &self.session.job {
                    let line = self
                        .reading
                        .and_then(|r| r.line)
                        .filter(|_| self.session.job_running())
                        .map(|l| format!(" · line {l}"))
                        .unwrap_or_default();
                    let left = j
                        .eta_s()
                        .filter(|_| j.summary.is_none() && j.fault.is_none())
                        .map(|e| format!(" · about {} left", clock(e)))
                        .unwrap_or_default();
                    ui.label(format!(
                        "cut {} of {}{line}{left}",
                        j.cuts_done, j.cuts_total
                    ));
                } else {
                    ui.label(RichText::new("no job").weak());
                }
                ui.label(RichText::new(asks).color(colour));
            });
            ui.separator();
            let running = self.session.job_running();
            let held = self.job_held();
            if ui
                .add_enabled(running && !held, egui::Button::new("Feed hold"))
                .on_hover_text("Space")
                .clicked()
            {
                self.feed_hold();
            }
            if ui
                .add_enabled(running && held, egui::Button::new("Resume motion"))
                .on_hover_text("Space")
                .clicked()
            {
                self.resume_motion();
            }
            let stop =
                egui::Button::new(RichText::new("Stop (knife up)").strong()).fill(if running {
                    Color32::from_rgb(150, 30, 30)
                } else {
                    Color32::TRANSPARENT
                });
            if ui.add_enabled(running, stop).on_hover_text("Esc").clicked() {
                self.stop_job();
            }
            ui.label(RichText::new(KEYS_HINT).weak().small());
        });
    }

    /// What the state asks of the operator.
    fn state_asks(&self, state: Option<MachineState>) -> String {
        let running = self.session.job_running();
        match state {
            None => "not connected: Connect (Machine, left) reads it".into(),
            Some(MachineState::Alarm) => {
                "locked: Home it (or Unlock only when you know the position is right)".into()
            }
            Some(MachineState::Hold { .. }) => {
                "held: Resume motion (Space), or Stop, knife up (Esc)".into()
            }
            Some(MachineState::Door) => "door open: close it, then Resume motion".into(),
            Some(MachineState::Run) if running && self.job_held() => {
                "holding: the motion is slowing to a stop".into()
            }
            Some(MachineState::Run) if running => {
                "cutting: Feed hold (Space), Stop knife up (Esc)".into()
            }
            Some(MachineState::Jog) => "jogging".into(),
            Some(MachineState::Home) => "homing".into(),
            Some(MachineState::Check) => "check mode: the program is read, nothing moves".into(),
            Some(MachineState::Idle) if running => "waiting for the controller".into(),
            Some(s) => format!("{}: ready", s.format()),
        }
    }
}

/// The state's word and colour: red where it stops the operator, amber where it waits for
/// them, green where it moves.
fn state_word(state: Option<MachineState>) -> (&'static str, Color32) {
    let (red, amber, green, grey) = (
        Color32::from_rgb(235, 80, 80),
        Color32::from_rgb(235, 180, 50),
        Color32::from_rgb(90, 200, 110),
        Color32::from_gray(170),
    );
    match state {
        None => ("NOT CONNECTED", grey),
        Some(MachineState::Alarm) => ("ALARM", red),
        Some(MachineState::Door) => ("DOOR", red),
        Some(MachineState::Hold { .. }) => ("HOLD", amber),
        Some(MachineState::Run) => ("RUN", green),
        Some(MachineState::Jog) => ("JOG", green),
        Some(MachineState::Home) => ("HOMING", amber),
        Some(MachineState::Check) => ("CHECK", amber),
        Some(MachineState::Idle) => ("IDLE", grey),
        Some(_) => ("?", grey),
    }
}

/// Seconds as `1 h 02 min`, `3 min 05 s` or `12 s`.
pub(crate) fn clock(s: f64) -> String {
    let s = s.max(0.0).round() as u64;
    match s {
        0..60 => format!("{s} s"),
        60..3600 => format!("{} min {:02} s", s / 60, s % 60),
        _ => format!("{} h {:02} min", s / 3600, s / 60 % 60),
    }
}

#[cfg(test)]
mod tests {
    use super::clock;

    #[test]
    fn time_left_reads_as_a_clock() {
        assert_eq!(clock(12.4), "12 s");
        assert_eq!(clock(185.0), "3 min 05 s");
        assert_eq!(clock(3720.0), "1 h 02 min");
    }
}
