//! The steps panel down the left of the window: Machine, Load, Scan, Plan, Validate,
//! Simulate and Start, each a request handed to the worker.

use super::*;
use crate::session::StartBlocked;

impl Console {
    pub(super) fn steps_panel(&mut self, ui: &mut egui::Ui) {
        let idle = !self.busy();
        ui.heading("honeycut");
        // ---- Machine
        ui.separator();
        ui.strong("Machine");
        ui.horizontal(|ui| {
            ui.radio_value(&mut self.target, TargetChoice::Twin, "Twin (in process)");
            ui.radio_value(&mut self.target, TargetChoice::Port, "Serial port");
        });
        match self.target {
            TargetChoice::Twin => {
                ui.add(
                    egui::Slider::new(&mut self.twin_speed, 1.0..=200.0)
                        .logarithmic(true)
                        .text("twin speed ×"),
                );
            }
            TargetChoice::Port => {
                ui.horizontal(|ui| {
                    let l = ui.label("port");
                    ui.text_edit_singleline(&mut self.port).labelled_by(l.id);
                });
                ui.horizontal(|ui| {
                    let l = ui.label("baud");
                    ui.add(egui::DragValue::new(&mut self.baud).range(1200..=2_000_000))
                        .labelled_by(l.id);
                });
            }
        }
        ui.horizontal(|ui| {
            use workflows::controller::MachineAction;
            for (label, action) in [
                ("Connect", None),
                ("Unlock", Some(MachineAction::Unlock)),
                ("Home", Some(MachineAction::Home)),
                ("Reset", Some(MachineAction::Reset)),
            ] {
                if ui.add_enabled(idle, egui::Button::new(label)).clicked() {
                    let task = self.connect_task(action);
                    self.submit(task);
                }
            }
            if ui
                .add_enabled(idle, egui::Button::new("Disconnect"))
                .on_hover_text(
                    "close the link the console holds: the port is free for another program",
                )
                .clicked()
            {
                self.submit(Task::Disconnect);
            }
        });
        self.jog_ui(ui, idle);
        if let Some(c) = &self.controller {
            let xyz = |v: &[f64; 4]| c.position_text(v, 3);
            ui.label(format!(
                "{:?} {} · axes {} · {}",
                c.flavour,
                c.version,
                c.axes_said(),
                c.state.format()
            ));
            if let Some(a) = &c.advice {
                ui.colored_label(egui::Color32::from_rgb(200, 120, 0), a);
            }
            ui.label(format!("machine {}", xyz(&c.machine_mm)));
            ui.label(format!("work    {}", xyz(&c.work_mm)));
        }
        ui.checkbox(&mut self.home_first, "Home before Start");
        ui.checkbox(&mut self.check_first, "Check in the controller ($C) first");
        ui.horizontal(|ui| {
            let l = ui.label("warn when the machine is off the twin by");
            ui.add(
                egui::DragValue::new(&mut self.deviation_warn_mm)
                    .range(0.01..=50.0)
                    .speed(0.05)
                    .suffix(" mm"),
            )
            .labelled_by(l.id);
        });
        ui.checkbox(&mut self.record_rerun, "Record the run for Rerun (.rrd)");
        // ---- Load
        ui.separator();
        ui.strong("Load");
        egui::ComboBox::from_label("preset")
            .selected_text(format!("{:?}", self.preset))
            .show_ui(ui, |ui| {
                for p in [Preset::Regular, Preset::Typical, Preset::Harsh] {
                    ui.selectable_value(&mut self.preset, p, format!("{p:?}"));
                }
            });
        ui.horizontal(|ui| {
            let l = ui.label("seed");
            ui.add(egui::DragValue::new(&mut self.seed))
                .labelled_by(l.id);
            let l = ui.label("size");
            ui.add(
                egui::DragValue::new(&mut self.size_mm[0])
                    .range(100.0..=3000.0)
                    .suffix(" mm"),
            )
            .labelled_by(l.id);
            ui.add(
                egui::DragValue::new(&mut self.size_mm[1])
                    .range(100.0..=3000.0)
                    .suffix(" mm"),
            )
            .labelled_by(l.id);
        });
        if ui
            .add_enabled(idle, egui::Button::new("Generate block"))
            .clicked()
        {
            self.submit(self.generate_task());
        }
        ui.horizontal(|ui| {
            let l = ui.label("map");
            ui.text_edit_singleline(&mut self.block_path)
                .labelled_by(l.id);
        });
        if ui
            .add_enabled(
                idle && !self.block_path.trim().is_empty(),
                egui::Button::new("Load block"),
            )
            .clicked()
        {
            self.submit(Task::LoadBlock(PathBuf::from(self.block_path.trim())));
        }
        let shown = self
            .pattern_spec
            .strip_prefix("builtin:")
            .unwrap_or("(a file)")
            .to_string();
        egui::ComboBox::from_label("bundled shape")
            .width(160.0)
            .selected_text(shown)
            .show_ui(ui, |ui| {
                for n in scenes::shapes::names() {
                    ui.selectable_value(&mut self.pattern_spec, format!("builtin:{n}"), n);
                }
            });
        ui.horizontal(|ui| {
            let l = ui.label("pattern");
            ui.text_edit_singleline(&mut self.pattern_spec)
                .labelled_by(l.id);
        });
        ui.horizontal(|ui| {
            let l = ui.label("close gaps up to");
            ui.add(
                egui::DragValue::new(&mut self.close_gaps_mm)
                    .range(0.0..=10.0)
                    .speed(0.05)
                    .suffix(" mm"),
            )
            .labelled_by(l.id)
            .on_hover_text("bridges gaps this small between the ends of a drawing's lines, so an open contour closes (0: none)");
        });
        if ui
            .add_enabled(idle, egui::Button::new("Load pattern"))
            .clicked()
        {
            self.submit(Task::LoadPattern(
                self.pattern_spec.clone(),
                self.close_gaps_mm,
            ));
        }
        if let Some(b) = &self.session.block {
            ui.label(format!("block: {}", b.source));
        }
        if let Some((spec, p)) = &self.session.pattern {
            ui.label(format!("pattern: {spec}"));
            pattern_preview(ui, p);
        }
        // ---- Scan
        ui.separator();
        ui.strong("Scan");
        use crate::app::CameraChoice;
        {
            ui.horizontal(|ui| {
                ui.radio_value(&mut self.camera, CameraChoice::Twin, "twin camera");
                ui.radio_value(&mut self.camera, CameraChoice::Device, "real camera");
                ui.radio_value(&mut self.camera, CameraChoice::Frames, "saved frames");
            });
            match self.camera {
                CameraChoice::Twin => {
                    use workflows::scan::{Light, Surface};
                    ui.horizontal(|ui| {
                        ui.radio_value(&mut self.scan_light, Light::Ring, "ring light");
                        ui.radio_value(&mut self.scan_light, Light::Diffuse, "dome light");
                    });
                    ui.horizontal(|ui| {
                        ui.radio_value(
                            &mut self.scan_surface,
                            Surface::Aluminium,
                            "aluminium foil",
                        );
                        ui.radio_value(&mut self.scan_surface, Surface::Aramid, "aramid foil");
                    });
                }
                CameraChoice::Device => {
                    ui.horizontal(|ui| {
                        ui.label("device");
                        ui.text_edit_singleline(&mut self.camera_device)
                            .on_hover_text("a V4L2 camera (/dev/video0, or its number), carried by the controller on the port link: connect it in Machine first");
                    });
                }
                CameraChoice::Frames => {
                    ui.horizontal(|ui| {
                        ui.label("folder");
                        ui.text_edit_singleline(&mut self.frames_dir)
                            .on_hover_text("frames saved by a scan (PNG files and manifest.json), here or on a real machine; the twin camera's last scan is kept in the session's scan-frames");
                    });
                }
            }
            ui.checkbox(&mut self.matte_recognition, "matte-foil recognition")
                .on_hover_text("narrower top-hats, for matte aramid under the dome: the scan then takes nodes only near each frame's centre, where the walls' feet stay within what it handles (more frames)");
        }
        let can_scan =
            idle && (self.session.block.is_some() || self.camera == CameraChoice::Frames);
        let label = match self.camera {
            CameraChoice::Twin => "Scan (twin camera)".to_string(),
            CameraChoice::Device => format!("Scan (camera {})", self.camera_device.trim()),
            CameraChoice::Frames => "Scan (saved frames)".to_string(),
        };
        if ui
            .add_enabled(can_scan, egui::Button::new(label))
            .on_hover_text("the camera over the region the part needs; the plan is then made on the recognised map, the twin cuts the true block")
            .clicked()
        {
            if let Some(t) = self.scan_task() {
                self.frames_seen = 0;
                self.live_frame = None;
                self.submit(t);
            }
        }
        self.live_frame_ui(ui);
        if let Some(m) = &self.session.map {
            ui.label(format!(
                "planning on: {} ({} walls)",
                m.source,
                m.block.walls.len()
            ));
            ui.checkbox(
                &mut self.show_map,
                "draw the scanned map (else the true block)",
            );
        }
        // ---- Plan
        ui.separator();
        ui.strong("Plan");
        let limit = ui.add(
            egui::Slider::new(&mut self.knife_angle_limit_deg, 0.0..=90.0)
                .text("knife-angle limit °"),
        );
        ui.add(egui::Slider::new(&mut self.node_clearance_mm, 0.1..=2.0).text("node clearance mm"));
        ui.add(egui::Slider::new(&mut self.max_deviation_mm, 0.5..=10.0).text("max deviation mm"));
        ui.checkbox(&mut self.physics_scorer, "physics scorer (fast model)");
        let can_plan = idle && self.session.pattern.is_some() && self.session.block.is_some();
        let replan = limit.drag_stopped() || (limit.changed() && !limit.dragged());
        if ui
            .add_enabled(can_plan, egui::Button::new("Plan"))
            .clicked()
            || (replan && can_plan && self.session.plan.is_some())
        {
            if let Some(t) = self.plan_task() {
                self.submit(t);
            }
        }
        let mut goto = None;
        if let Some(p) = &self.session.plan {
            let r = &p.report;
            ui.label(format!(
                "{} cuts, {} problem point(s), largest deviation {:.2} mm{}",
                r.cuts,
                r.problems.len(),
                r.max_deviation_mm,
                r.cycle_time_s
                    .map(|c| format!(", cycle {c:.0} s"))
                    .unwrap_or_default()
            ));
            if !r.problems.is_empty() {
                egui::CollapsingHeader::new(format!("problem points ({})", r.problems.len()))
                    .default_open(r.problems.len() <= 8)
                    .show(ui, |ui| {
                        for (i, pr) in r.problems.iter().enumerate().take(200) {
                            let label = format!(
                                "{}: ({:.1}, {:.1}) {:?}",
                                i + 1,
                                pr.x_mm,
                                pr.y_mm,
                                pr.reason
                            );
                            if ui.link(label).on_hover_text(&pr.message).clicked() {
                                goto = Some(Selected {
                                    at: Vec2::new(pr.x_mm, pr.y_mm),
                                    what: pr.message.clone(),
                                });
                            }
                        }
                    });
            }
        }
        // ---- Validate
        ui.separator();
        ui.strong("Validate");
        let has_plan = self.session.plan.is_some();
        if ui
            .add_enabled(idle && has_plan, egui::Button::new("Validate"))
            .clicked()
        {
            if let Some(t) = self.validate_task() {
                self.submit(t);
            }
        }
        if let Some(v) = self.session.current_validation() {
            let (text, c) = if v.go {
                ("GO", Color32::from_rgb(90, 210, 90))
            } else {
                ("NO-GO", Color32::from_rgb(240, 90, 90))
            };
            ui.label(RichText::new(text).color(c).strong());
            ui.label(&v.verdict);
            egui::CollapsingHeader::new(format!("cuts at risk ({})", v.at_risk.len())).show(ui, |ui| {
                for c in v.at_risk.iter().take(100) {
                    let label = format!("cut {}: {:.1} % (wall {})", c.cut, 100.0 * c.any, c.wall);
                    if ui.link(label).clicked() {
                        goto = Some(Selected {
                            at: Vec2::new(c.x_mm, c.y_mm),
                            what: format!(
                                "cut {}: node zone {:.1} %, misses its wall {:.1} %, touches a neighbour {:.1} %",
                                c.cut,
                                100.0 * c.node_zone,
                                100.0 * c.misses_wall,
                                100.0 * c.touches_neighbour
                            ),
                        });
                    }
                }
            });
        }
        // ---- Simulate
        ui.separator();
        ui.strong("Simulate");
        if ui
            .add_enabled(idle && has_plan, egui::Button::new("Simulate"))
            .clicked()
        {
            if let Some(t) = self.simulate_task() {
                self.submit(t);
            }
        }
        if let (Some(sim), Some(p)) = (self.session.current_simulation(), &mut self.playback) {
            ui.horizontal(|ui| {
                let label = if p.playing { "Pause" } else { "Play" };
                if ui.button(label).clicked() {
                    if !p.playing && p.t_s >= sim.run.cycle_time_s {
                        p.t_s = 0.0;
                    }
                    p.playing = !p.playing;
                }
                ui.add(
                    egui::Slider::new(&mut p.speed, 0.5..=200.0)
                        .logarithmic(true)
                        .text("×"),
                );
            });
            ui.add(
                egui::Slider::new(&mut p.t_s, 0.0..=sim.run.cycle_time_s)
                    .text("s")
                    .show_value(true),
            );
            let done = sim.run.plunges.iter().filter(|k| k.time_s <= p.t_s).count();
            ui.label(format!(
                "t = {:.1} s of {:.1} s, plunge {} of {}",
                p.t_s,
                sim.run.cycle_time_s,
                done,
                sim.run.plunges.len()
            ));
            if let Some(ph) = &sim.physics {
                ui.label(format!(
                    "damage (fast model): mean {:.3}, worst {:.3}; {} unconverged",
                    ph.mean_damage, ph.max_damage, ph.unconverged
                ));
            }
        }
        // ---- Start
        ui.separator();
        ui.strong("Start");
        let blocked = self.session.start_blocked();
        if let Some(why) = &blocked {
            ui.label(RichText::new(format!("Start is off: {why}")).italics());
        }
        // Homing moves the machine: only the operator asks for it (the runner refuses a
        // locked controller without it).
        let locked = self.locked_without_home();
        if locked && blocked.is_none() {
            ui.label(RichText::new(format!("Start is off: {LOCKED}")).italics());
        }
        let overridable = matches!(
            blocked,
            Some(StartBlocked::NotValidated | StartBlocked::ValidationFailed)
        );
        if overridable {
            ui.horizontal(|ui| {
                let l = ui.label("reason");
                ui.text_edit_singleline(&mut self.override_text)
                    .labelled_by(l.id);
            });
            if ui
                .add_enabled(
                    !self.override_text.trim().is_empty(),
                    egui::Button::new("Override validation"),
                )
                .clicked()
            {
                self.override_validation();
            }
        }
        ui.horizontal(|ui| {
            if ui
                .add_enabled(
                    idle && blocked.is_none() && !locked,
                    egui::Button::new("Start"),
                )
                .clicked()
            {
                self.start();
            }
            // Feed hold, Resume motion and Stop are in the machine bar (always in view).
            let can_resume = idle
                && self
                    .session
                    .job
                    .as_ref()
                    .is_some_and(|j| j.fault.is_some() && j.journal.exists());
            if ui
                .add_enabled(can_resume, egui::Button::new("Resume from journal"))
                .clicked()
            {
                self.resume();
            }
        });
        if let Some(j) = &self.session.job {
            // Cut k of n, the time left and where the head stands: the machine bar.
            if let Some(&(_, d)) = self.deviation.last() {
                let worst = self.deviation.iter().map(|x| x.1).fold(0.0, f64::max);
                let text = format!("deviation from the twin: now {d:.3} mm, worst {worst:.3} mm");
                if worst > self.deviation_warn_mm {
                    ui.label(
                        RichText::new(text + " — above the warning")
                            .color(Color32::from_rgb(240, 150, 60)),
                    );
                } else {
                    ui.label(text);
                }
                deviation_plot(ui, &self.deviation, self.deviation_warn_mm);
            }
            if let Some(s) = &j.summary {
                ui.label(format!(
                    "finished: {} of {} cuts",
                    s.report.cuts_done, s.report.cuts_total
                ));
            }
            if let Some(f) = &j.fault {
                ui.label(
                    RichText::new(format!("stopped: {f}")).color(Color32::from_rgb(240, 90, 90)),
                );
            }
        }
        if let Some(s) = goto {
            self.cam.center_mm = s.at;
            self.cam.px_per_mm = self.cam.px_per_mm.max(12.0);
            self.selected = Some(s);
        }
    }
}

/// The pattern's contours, each with its start (a dot) and cutting direction (an arrow).
fn pattern_preview(ui: &mut egui::Ui, p: &scenes::pattern::Pattern) {
    let (response, painter) = ui.allocate_painter(
        egui::vec2(ui.available_width().min(300.0), 90.0),
        egui::Sense::hover(),
    );
    let rect = response.rect;
    painter.rect_filled(rect, 2.0, colour::BACKGROUND);
    let Some((lo, hi)) =
        scenes::geom::bounding_box(p.contours.iter().flat_map(|c| c.points.iter().copied()))
    else {
        return;
    };
    let mut cam = Camera2::default();
    cam.fit(rect, lo, hi);
    for c in &p.contours {
        let pts: Vec<Pos2> = c.points.iter().map(|q| cam.to_screen(rect, *q)).collect();
        let col = if c.hole {
            colour::AS_CUT
        } else {
            colour::CONTOUR
        };
        painter.add(Shape::closed_line(pts.clone(), Stroke::new(1.2, col)));
        if pts.len() >= 2 {
            painter.circle_filled(pts[0], 3.5, colour::HEAD);
            // The arrow a fifth of the way along the first edge long enough to carry it.
            if let Some(w) = pts.windows(2).find(|w| (w[1] - w[0]).length() > 8.0) {
                let d = (w[1] - w[0]).normalized();
                let tip = w[0] + (w[1] - w[0]) * 0.5;
                let n = egui::vec2(-d.y, d.x);
                painter.add(Shape::convex_polygon(
                    vec![
                        tip + d * 7.0,
                        tip - d * 3.0 + n * 4.0,
                        tip - d * 3.0 - n * 4.0,
                    ],
                    colour::HEAD,
                    Stroke::NONE,
                ));
            }
        }
    }
}

/// A small plot of the deviation over the job's clock, with the warning level.
fn deviation_plot(ui: &mut egui::Ui, d: &[(f64, f64)], warn_mm: f64) {
    let (response, painter) = ui.allocate_painter(
        egui::vec2(ui.available_width().min(300.0), 60.0),
        egui::Sense::hover(),
    );
    let rect = response.rect;
    painter.rect_filled(rect, 2.0, colour::BACKGROUND);
    let (Some(first), Some(last)) = (d.first(), d.last()) else {
        return;
    };
    let t0 = first.0;
    let span = (last.0 - t0).max(1e-6);
    let top = d.iter().map(|x| x.1).fold(warn_mm * 1.2, f64::max);
    let at = |t: f64, v: f64| {
        Pos2::new(
            rect.left() + ((t - t0) / span) as f32 * rect.width(),
            rect.bottom() - (v / top) as f32 * rect.height(),
        )
    };
    painter.add(Shape::line_segment(
        [at(t0, warn_mm), at(last.0, warn_mm)],
        Stroke::new(1.0, Color32::from_rgb(240, 150, 60)),
    ));
    let step = (d.len() / 600).max(1);
    let pts: Vec<Pos2> = d.iter().step_by(step).map(|x| at(x.0, x.1)).collect();
    painter.add(Shape::line(pts, Stroke::new(1.0, colour::REPORTED)));
}

impl Console {
    /// The scan's latest frame as it was taken: which of how many, where, the picture.
    fn live_frame_ui(&mut self, ui: &mut egui::Ui) {
        let Some(f) = &self.live_frame else {
            return;
        };
        ui.label(format!(
            "frame {} of {} at X {:.1} Y {:.1}",
            f.info.frame, f.info.total, f.info.axis_at_mm[0], f.info.axis_at_mm[1]
        ));
        let texture = self.live_texture.get_or_insert_with(|| {
            let image = egui::ColorImage::from_gray([f.width, f.height], &f.grey);
            ui.ctx()
                .load_texture("live camera frame", image, egui::TextureOptions::LINEAR)
        });
        let w = ui.available_width().min(320.0);
        let size = egui::vec2(w, w * f.height as f32 / f.width.max(1) as f32);
        ui.add(egui::Image::new((texture.id(), size)));
    }
}

impl Console {
    /// Jog (knife up) on the connected machine: a step along one axis at a time, or
    /// (`hold`) for as long as the button is held down, stopped by a jog cancel when it
    /// is let go. The console holds its link between steps, so the twin keeps where a
    /// jog left it.
    fn jog_ui(&mut self, ui: &mut egui::Ui, idle: bool) {
        use workflows::controller::MachineAction;
        ui.horizontal(|ui| {
            let l = ui.label("jog (knife up)");
            egui::ComboBox::from_id_salt("jog step")
                .selected_text(format!("{} mm", self.jog_step_mm))
                .show_ui(ui, |ui| {
                    for step in [0.1, 1.0, 10.0, 50.0] {
                        ui.selectable_value(&mut self.jog_step_mm, step, format!("{step} mm"));
                    }
                })
                .response
                .labelled_by(l.id);
            ui.checkbox(&mut self.jog_hold, "while held");
        });
        ui.horizontal(|ui| {
            for (axis, letter) in ['X', 'Y', 'Z', 'A'].into_iter().enumerate() {
                for (sign, arrow) in [(-1.0, '−'), (1.0, '+')] {
                    let label = format!("{letter}{arrow}");
                    let held_here = self.held_jog == Some((axis, sign > 0.0));
                    let b = ui.add_enabled(
                        idle || held_here,
                        egui::Button::new(&label).sense(egui::Sense::click_and_drag()),
                    );
                    if !self.jog_hold {
                        if b.clicked() {
                            // A is turned in degrees: one step of the mm choice is as many.
                            let task = self.connect_task(Some(MachineAction::Jog {
                                axis,
                                distance: sign * self.jog_step_mm,
                            }));
                            self.submit(task);
                        }
                    } else if b.is_pointer_button_down_on() && idle && self.held_jog.is_none() {
                        let task = self.connect_task(Some(MachineAction::JogHeld {
                            axis,
                            positive: sign > 0.0,
                        }));
                        self.submit(task);
                        self.held_jog = Some((axis, sign > 0.0));
                    }
                }
            }
        });
        // Let go: the held jog stops (a jog cancel from the worker).
        if self.held_jog.is_some() && !ui.input(|i| i.pointer.any_down()) {
            if let Some(r) = &self.running {
                r.cancel.set();
            }
            self.held_jog = None;
        }
    }
}
