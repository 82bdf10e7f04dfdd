//! The block view: the block's walls, the part, the cuts and the machine drawn in the
//! block frame (mm, y up) with pan and zoom. Everything is batched into a few meshes per
//! frame (one quad per wall segment, culled to the view) that egui's wgpu renderer draws
//! on the GPU; no shape is tessellated per wall.

use eframe::egui::{self, epaint, Color32, Pos2, Rect, Sense, Shape};
use scenes::geom::Vec2;
use scenes::Block;

/// Where the view looks: the block-frame point at the centre and the scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera2 {
    pub center_mm: Vec2,
    pub px_per_mm: f64,
}

impl Default for Camera2 {
    fn default() -> Self {
        Camera2 {
            center_mm: Vec2::new(0.0, 0.0),
            px_per_mm: 1.0,
        }
    }
}

impl Camera2 {
    pub fn to_screen(&self, rect: Rect, p: Vec2) -> Pos2 {
        let c = rect.center();
        Pos2::new(
            c.x + ((p.x - self.center_mm.x) * self.px_per_mm) as f32,
            c.y - ((p.y - self.center_mm.y) * self.px_per_mm) as f32,
        )
    }

    pub fn to_block(&self, rect: Rect, p: Pos2) -> Vec2 {
        let c = rect.center();
        Vec2::new(
            self.center_mm.x + (p.x - c.x) as f64 / self.px_per_mm,
            self.center_mm.y - (p.y - c.y) as f64 / self.px_per_mm,
        )
    }

    /// Shows the box `lo`–`hi` (block frame) whole, with a margin.
    pub fn fit(&mut self, rect: Rect, lo: Vec2, hi: Vec2) {
        let w = (hi.x - lo.x).max(1.0);
        let h = (hi.y - lo.y).max(1.0);
        self.center_mm = Vec2::new(0.5 * (lo.x + hi.x), 0.5 * (lo.y + hi.y));
        self.px_per_mm = (0.92 * (rect.width() as f64 / w).min(rect.height() as f64 / h)).max(1e-3);
    }

    /// The block-frame box the view shows.
    pub fn visible(&self, rect: Rect) -> (Vec2, Vec2) {
        let a = self.to_block(rect, rect.left_bottom());
        let b = self.to_block(rect, rect.right_top());
        (a, b)
    }

    /// Drag pans; the wheel (or a pinch) zooms about the pointer.
    pub fn interact(&mut self, ui: &egui::Ui, response: &egui::Response, rect: Rect) {
        if response.dragged() {
            let d = response.drag_delta();
            self.center_mm = self.center_mm
                - Vec2::new(d.x as f64 / self.px_per_mm, -d.y as f64 / self.px_per_mm);
        }
        if response.hovered() {
            let (scroll, zoom) = ui.input(|i| (i.smooth_scroll_delta.y, i.zoom_delta()));
            let factor = zoom as f64 * (scroll as f64 / 400.0).exp();
            if (factor - 1.0).abs() > 1e-6 {
                if let Some(p) = response.hover_pos() {
                    let before = self.to_block(rect, p);
                    self.px_per_mm = (self.px_per_mm * factor).clamp(0.05, 400.0);
                    let after = self.to_block(rect, p);
                    self.center_mm = self.center_mm + (before - after);
                }
            }
        }
    }
}

/// Line segments as one triangle mesh (two triangles each).
#[derive(Default)]
pub struct Lines {
    mesh: epaint::Mesh,
    pub segments: usize,
}

impl Lines {
    pub fn push(&mut self, a: Pos2, b: Pos2, width_px: f32, color: Color32) {
        let d = b - a;
        let len = d.length();
        if len < 1e-3 || !len.is_finite() {
            return;
        }
        let n = egui::vec2(-d.y, d.x) * (0.5 * width_px.max(0.5) / len);
        let i = self.mesh.vertices.len() as u32;
        for p in [a + n, b + n, b - n, a - n] {
            self.mesh.colored_vertex(p, color);
        }
        self.mesh.add_triangle(i, i + 1, i + 2);
        self.mesh.add_triangle(i, i + 2, i + 3);
        self.segments += 1;
    }

    pub fn polyline(
        &mut self,
        pts: impl IntoIterator<Item = Pos2>,
        closed: bool,
        width_px: f32,
        color: Color32,
    ) {
        let pts: Vec<Pos2> = pts.into_iter().collect();
        for w in pts.windows(2) {
            self.push(w[0], w[1], width_px, color);
        }
        if closed && pts.len() > 2 {
            self.push(pts[pts.len() - 1], pts[0], width_px, color);
        }
    }

    pub fn into_shape(self) -> Shape {
        Shape::mesh(self.mesh)
    }
}

/// Colours of the view.
pub mod colour {
    use eframe::egui::Color32;
    pub const BACKGROUND: Color32 = Color32::from_rgb(18, 20, 24);
    pub const TABLE: Color32 = Color32::from_rgb(34, 38, 44);
    pub const WALL: Color32 = Color32::from_rgb(150, 156, 166);
    pub const DOUBLE_WALL: Color32 = Color32::from_rgb(214, 170, 90);
    pub const UNKNOWN: Color32 = Color32::from_rgb(120, 40, 40);
    pub const CONTOUR: Color32 = Color32::from_rgb(240, 240, 240);
    pub const AS_CUT: Color32 = Color32::from_rgb(80, 200, 230);
    pub const CUT: Color32 = Color32::from_rgb(120, 220, 120);
    pub const PROBLEM: Color32 = Color32::from_rgb(240, 70, 70);
    pub const SEVERED: Color32 = Color32::from_rgb(255, 90, 200);
    pub const HEAD: Color32 = Color32::from_rgb(255, 230, 60);
    pub const TRAIL: Color32 = Color32::from_rgb(255, 200, 40);
    pub const REPORTED: Color32 = Color32::from_rgb(70, 140, 255);
}

/// Green (no damage) through yellow to red (damage ≥ `worst`); grey for no number.
pub fn damage_colour(damage: f64, worst: f64) -> Color32 {
    if !damage.is_finite() {
        return Color32::from_gray(200);
    }
    let t = (damage / worst.max(1e-9)).clamp(0.0, 1.0) as f32;
    let (r, g) = if t < 0.5 {
        (2.0 * t, 1.0)
    } else {
        (1.0, 2.0 * (1.0 - t))
    };
    Color32::from_rgb((60.0 + 195.0 * r) as u8, (60.0 + 170.0 * g) as u8, 60)
}

/// Allocates the view's area, handles pan and zoom, and paints the block's table and
/// walls (culled to what is visible). Returns the painter's area and the response.
pub fn block_layer(
    ui: &mut egui::Ui,
    cam: &mut Camera2,
    block: Option<&Block>,
    severed: &dyn Fn(usize) -> bool,
) -> (Rect, egui::Response, Vec<Shape>) {
    let (response, painter) = ui.allocate_painter(ui.available_size(), Sense::click_and_drag());
    let rect = response.rect;
    cam.interact(ui, &response, rect);
    let mut shapes = vec![Shape::rect_filled(rect, 0.0, colour::BACKGROUND)];
    if let Some(b) = block {
        let outline: Vec<Pos2> = b.outline.iter().map(|p| cam.to_screen(rect, *p)).collect();
        shapes.push(Shape::closed_line(
            outline,
            egui::Stroke::new(1.5, colour::TABLE.gamma_multiply(3.0)),
        ));
        for u in &b.unknown {
            let pts: Vec<Pos2> = u.iter().map(|p| cam.to_screen(rect, *p)).collect();
            shapes.push(Shape::closed_line(
                pts,
                egui::Stroke::new(1.0, colour::UNKNOWN),
            ));
        }
        shapes.push(walls_mesh(cam, rect, b, severed).into_shape());
    }
    drop(painter);
    (rect, response, shapes)
}

/// The block's walls as one mesh: single walls thin and grey, double walls wider and
/// amber, severed walls pink; walls wholly outside the view skipped.
pub fn walls_mesh(cam: &Camera2, rect: Rect, b: &Block, severed: &dyn Fn(usize) -> bool) -> Lines {
    let (lo, hi) = cam.visible(rect);
    let mut lines = Lines::default();
    // Walls are drawn at their true thickness once that is wider than a pixel.
    let px = cam.px_per_mm as f32;
    for (i, w) in b.walls.iter().enumerate() {
        let outside = w.points.iter().all(|p| p.x < lo.x) as u8
            | (w.points.iter().all(|p| p.x > hi.x) as u8)
            | (w.points.iter().all(|p| p.y < lo.y) as u8)
            | (w.points.iter().all(|p| p.y > hi.y) as u8);
        if outside != 0 {
            continue;
        }
        let (colour, width) = if severed(i) {
            (colour::SEVERED, (w.thickness_mm as f32 * px).max(2.0))
        } else if w.double {
            (colour::DOUBLE_WALL, (w.thickness_mm as f32 * px).max(1.6))
        } else {
            (colour::WALL, (w.thickness_mm as f32 * px).max(1.0))
        };
        lines.polyline(
            w.points.iter().map(|p| cam.to_screen(rect, *p)),
            false,
            width,
            colour,
        );
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn screen_and_block_frames_are_inverse_and_y_points_up() {
        let rect = Rect::from_min_size(Pos2::new(10.0, 20.0), egui::vec2(800.0, 600.0));
        let mut cam = Camera2::default();
        cam.fit(rect, Vec2::new(0.0, 0.0), Vec2::new(400.0, 300.0));
        let p = Vec2::new(123.0, 45.0);
        let back = cam.to_block(rect, cam.to_screen(rect, p));
        assert!(back.dist(p) < 1e-3, "{back:?}");
        // Up in the block is up on the screen (smaller y).
        assert!(
            cam.to_screen(rect, Vec2::new(0.0, 10.0)).y
                < cam.to_screen(rect, Vec2::new(0.0, 0.0)).y
        );
        // The whole box fits inside the view.
        for c in [Vec2::new(0.0, 0.0), Vec2::new(400.0, 300.0)] {
            assert!(rect.contains(cam.to_screen(rect, c)));
        }
    }

    #[test]
    fn damage_runs_from_green_to_red() {
        let g = damage_colour(0.0, 1.0);
        let r = damage_colour(1.0, 1.0);
        assert!(g.g() > g.r() && r.r() > r.g());
        assert_eq!(damage_colour(f64::NAN, 1.0), Color32::from_gray(200));
    }

    #[test]
    fn lines_make_two_triangles_a_segment_and_skip_empty_ones() {
        let mut l = Lines::default();
        l.push(
            Pos2::new(0.0, 0.0),
            Pos2::new(10.0, 0.0),
            2.0,
            Color32::WHITE,
        );
        l.push(
            Pos2::new(5.0, 5.0),
            Pos2::new(5.0, 5.0),
            2.0,
            Color32::WHITE,
        );
        assert_eq!(l.segments, 1);
        assert_eq!(l.mesh.indices.len(), 6);
    }
}
