//! The block view in the middle of the window: the block (or the scanned map), the part,
//! the cuts, the head from the playback or the machine's reports, the selection.

use super::*;

impl Console {
    pub(super) fn view_panel(&mut self, ui: &mut egui::Ui) {
        let show_map = self.show_map && self.session.map.is_some();
        let block = if show_map {
            self.session.map.as_ref()
        } else {
            self.session.block.as_ref()
        }
        .map(|b| &*b.block);
        if self.fit_pending && ui.available_width() > 10.0 {
            if let Some((lo, hi)) =
                block.and_then(|b| scenes::geom::bounding_box(b.outline.iter().copied()))
            {
                let rect = ui.available_rect_before_wrap();
                self.cam.fit(rect, lo, hi);
                self.fit_pending = false;
            }
        }
        let severed = if show_map {
            BTreeSet::new()
        } else {
            self.severed_walls()
        };
        let mut cam = self.cam;
        let (rect, response, mut shapes) =
            view::block_layer(ui, &mut cam, block, &|w| severed.contains(&w));
        self.cam = cam;
        if response.double_clicked() {
            self.fit_pending = true;
        }
        let mut lines = Lines::default();
        // The pattern before a plan: where the drawing's own frame puts it.
        if self.session.plan.is_none() {
            if let Some((_, p)) = &self.session.pattern {
                for c in &p.contours {
                    lines.polyline(
                        c.points.iter().map(|q| cam.to_screen(rect, *q)),
                        true,
                        1.5,
                        colour::CONTOUR.gamma_multiply(0.6),
                    );
                }
            }
        }
        if let Some(p) = &self.session.plan {
            let plan = &p.report.plan;
            for c in &plan.contours_mm {
                lines.polyline(
                    c.points.iter().map(|q| cam.to_screen(rect, *q)),
                    true,
                    1.5,
                    colour::CONTOUR,
                );
            }
            for o in &plan.as_cut.outlines {
                lines.polyline(
                    o.iter().map(|q| cam.to_screen(rect, *q)),
                    true,
                    1.0,
                    colour::AS_CUT,
                );
            }
            let knife = p.settings.knife();
            let sim = self.session.current_simulation();
            let damage: Vec<f64> = sim
                .and_then(|s| s.physics.as_ref())
                .map(|ph| ph.per_plunge.iter().map(|x| x.1).collect())
                .unwrap_or_default();
            let worst = damage
                .iter()
                .copied()
                .filter(|d| d.is_finite())
                .fold(0.0, f64::max);
            let done = self.cuts_done();
            for (i, c) in plan.cuts.iter().enumerate() {
                let at = Vec2::new(c.x_mm, c.y_mm);
                let corners = knife.footprint(at, c.knife_deg.to_radians());
                let col = if !c.problems.is_empty() {
                    colour::PROBLEM
                } else if let Some(d) = damage.get(i) {
                    view::damage_colour(*d, worst)
                } else {
                    colour::CUT
                };
                let width = if i < done { 3.0 } else { 1.5 };
                // The footprint is 0.3 mm thick: at low zoom a marker the blade's length.
                let pts: Vec<Pos2> = corners.iter().map(|q| cam.to_screen(rect, *q)).collect();
                lines.polyline(pts, true, width, col);
            }
        }
        // The head: from the playback, or the machine's reported position during a job.
        let m = self.machine();
        let mut head: Option<(Vec2, f64, Color32)> = None;
        if let Some(j) = &self.session.job {
            let trail: Vec<Pos2> = j
                .trail
                .iter()
                .map(|q| cam.to_screen(rect, Vec2::new(q[0], q[1])))
                .collect();
            lines.polyline(trail, false, 1.0, colour::TRAIL.gamma_multiply(0.6));
            if let Some(s) = &j.summary {
                for k in &s.twin_plunges {
                    let p = cam.to_screen(rect, k.knife_in_block);
                    shapes.push(Shape::circle_stroke(
                        p,
                        4.0,
                        Stroke::new(1.5, colour::REPORTED),
                    ));
                }
            }
            if let Some(live) = &self.live {
                // The plunges where the controller reported the knife at the bottom.
                for k in &live.plunges {
                    let p = cam.to_screen(rect, *k);
                    shapes.push(Shape::circle_filled(p, 2.5, colour::REPORTED));
                }
            }
            if let Some((_, work_mm)) = j.position {
                let k = m.knife_for_head(Vec2::new(work_mm[0], work_mm[1]), work_mm[3])
                    - m.machine_from_block();
                head = Some((k, work_mm[3], colour::REPORTED));
            }
        }
        if let (Some(pb), Some(sim)) = (&self.playback, self.session.current_simulation()) {
            let s = sim.run.state_at(pb.t_s);
            let k = m.knife_for_head(Vec2::new(s[0], s[1]), s[3]) - m.machine_from_block();
            head = Some((k, s[3], colour::HEAD));
        }
        // The scan's latest frame: what the camera covers on the block.
        if let Some(f) = self.live_frame.as_ref().filter(|_| self.running.is_some()) {
            let c = Vec2::new(f.info.axis_at_mm[0], f.info.axis_at_mm[1]) - m.machine_from_block();
            let h = Vec2::new(f.info.view_mm[0], f.info.view_mm[1]) * 0.5;
            let corners = [
                c + Vec2::new(-h.x, -h.y),
                c + Vec2::new(h.x, -h.y),
                c + Vec2::new(h.x, h.y),
                c + Vec2::new(-h.x, h.y),
            ];
            lines.polyline(
                corners.iter().map(|q| cam.to_screen(rect, *q)),
                true,
                2.0,
                colour::HEAD,
            );
        }
        shapes.push(lines.into_shape());
        if let Some((k, a, col)) = head {
            let p = cam.to_screen(rect, k);
            let dir = Vec2::from_angle(a.to_radians());
            let half = 12.0_f32;
            let d = egui::vec2(dir.x as f32, -dir.y as f32) * half;
            shapes.push(Shape::line_segment([p - d, p + d], Stroke::new(3.0, col)));
            shapes.push(Shape::circle_stroke(p, 7.0, Stroke::new(2.0, col)));
        }
        if let Some(s) = &self.selected {
            let p = cam.to_screen(rect, s.at);
            shapes.push(Shape::circle_stroke(
                p,
                14.0,
                Stroke::new(2.0, Color32::WHITE),
            ));
        }
        ui.painter().extend(shapes);
        // Overlays: the selection's reason, the pointer's place.
        let mut y = rect.top() + 8.0;
        if let Some(s) = &self.selected {
            ui.painter().text(
                Pos2::new(rect.left() + 8.0, y),
                egui::Align2::LEFT_TOP,
                &s.what,
                egui::FontId::proportional(14.0),
                Color32::WHITE,
            );
            y += 20.0;
        }
        if let Some(p) = response.hover_pos() {
            let b = cam.to_block(rect, p);
            ui.painter().text(
                Pos2::new(rect.left() + 8.0, y),
                egui::Align2::LEFT_TOP,
                format!(
                    "block ({:.2}, {:.2}) mm   drag: pan, wheel: zoom, double-click: fit",
                    b.x, b.y
                ),
                egui::FontId::monospace(12.0),
                Color32::from_gray(180),
            );
        }
    }

    /// Cuts done: by the playback's clock, or by the job's count.
    fn cuts_done(&self) -> usize {
        if let Some(j) = &self.session.job {
            return j.cuts_done as usize;
        }
        match (&self.playback, self.session.current_simulation()) {
            (Some(p), Some(sim)) => sim.run.plunges.iter().filter(|k| k.time_s <= p.t_s).count(),
            _ => 0,
        }
    }

    /// Walls of the true block severed so far: by the simulation's plunges up to the
    /// playback's clock, or by the twin's plunges of a finished job.
    fn severed_walls(&self) -> BTreeSet<usize> {
        let mut out = BTreeSet::new();
        if let Some(s) = self.session.job.as_ref().and_then(|j| j.summary.as_ref()) {
            for k in &s.twin_plunges {
                out.extend(k.severed_walls.iter().copied());
            }
            return out;
        }
        if let (Some(p), Some(sim)) = (&self.playback, self.session.current_simulation()) {
            if let Some(ph) = &sim.physics {
                for (k, (walls, _)) in sim.run.plunges.iter().zip(&ph.per_plunge) {
                    if k.time_s <= p.t_s {
                        out.extend(walls.iter().copied());
                    }
                }
            }
        }
        out
    }
}
