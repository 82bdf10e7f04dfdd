//! # render — pictures of blocks, patterns and (later) plans
//!
//! A [`Picture`] collects layers in the block's frame (mm, y up) and writes one SVG; PNG
//! comes from rasterising that SVG with resvg, so both always show the same thing. The
//! picture is what a person checks first, so it carries a title, a legend and a scale bar.

use scenes::geom::{bounding_box, Vec2};
use scenes::pattern::Pattern;
use scenes::Block;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

pub mod plot;

/// Colours, one place.
pub mod palette {
    pub const SINGLE_WALL: &str = "#4d4d4d";
    pub const DOUBLE_WALL: &str = "#1f5fbf";
    pub const OUTLINE: &str = "#000000";
    pub const CLEAN_EDGE: &str = "#1a9850";
    pub const PART_OUTER: &str = "#d7191c";
    pub const PART_HOLE: &str = "#e66101";
    pub const START: &str = "#7b3294";
    pub const KNIFE: &str = "#111111";
    pub const PROBLEM: &str = "#ff00aa";
    pub const UNKNOWN: &str = "#9e9e9e";
}

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("nothing to draw: the picture has no block and no pattern")]
    Empty,
    #[error("{path}: cannot write: {source}")]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot rasterise the picture: {0}")]
    Raster(String),
    #[error("{path}: unknown picture type {ext:?}; use .svg or .png")]
    UnknownType { path: PathBuf, ext: String },
}

/// A picture under construction.
#[derive(Default)]
pub struct Picture {
    title: String,
    subtitle: Vec<String>,
    /// SVG elements drawn in block coordinates (inside the y-flipping group).
    body: String,
    legend: Vec<(String, String, f64)>,
    points: Vec<Vec2>,
}

fn path_data(out: &mut String, pts: &[Vec2], close: bool) {
    for (i, p) in pts.iter().enumerate() {
        let _ = write!(
            out,
            "{}{:.3} {:.3}",
            if i == 0 { "M" } else { " L" },
            p.x,
            p.y
        );
    }
    if close {
        out.push_str(" Z");
    }
    out.push(' ');
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

impl Picture {
    pub fn new(title: impl Into<String>) -> Self {
        Picture {
            title: title.into(),
            ..Picture::default()
        }
    }

    /// A line of text under the title.
    pub fn note(&mut self, line: impl Into<String>) -> &mut Self {
        self.subtitle.push(line.into());
        self
    }

    /// The block: outline, clean edges, single and double walls.
    pub fn block(&mut self, block: &Block) -> &mut Self {
        self.points.extend(block.outline.iter().copied());
        let mut single = String::new();
        let mut double = String::new();
        for w in &block.walls {
            path_data(
                if w.double { &mut double } else { &mut single },
                &w.points,
                false,
            );
        }
        let mut outline = String::new();
        path_data(&mut outline, &block.outline, true);
        let _ = write!(
            self.body,
            "<path d=\"{outline}\" fill=\"#fbf7ee\" stroke=\"none\"/>\n\
             <path d=\"{single}\" fill=\"none\" stroke=\"{}\" stroke-width=\"0.35\" stroke-linecap=\"round\"/>\n\
             <path d=\"{double}\" fill=\"none\" stroke=\"{}\" stroke-width=\"1.1\" stroke-linecap=\"round\"/>\n\
             <path d=\"{outline}\" fill=\"none\" stroke=\"{}\" stroke-width=\"0.8\"/>\n",
            palette::SINGLE_WALL,
            palette::DOUBLE_WALL,
            palette::OUTLINE
        );
        let n = block.outline.len();
        for &e in &block.clean_edges {
            if e < n {
                let (a, b) = (block.outline[e], block.outline[(e + 1) % n]);
                let _ = writeln!(
                    self.body,
                    "<path d=\"M{:.3} {:.3} L{:.3} {:.3}\" stroke=\"{}\" stroke-width=\"3\" stroke-opacity=\"0.8\"/>",
                    a.x, a.y, b.x, b.y,
                    palette::CLEAN_EDGE
                );
            }
        }
        if !block.unknown.is_empty() {
            let mut unknown = String::new();
            for region in &block.unknown {
                path_data(&mut unknown, region, true);
            }
            let _ = writeln!(
                self.body,
                "<path d=\"{unknown}\" fill=\"{0}\" fill-opacity=\"0.55\" stroke=\"{0}\" stroke-width=\"0.6\" stroke-dasharray=\"2 1\"/>",
                palette::UNKNOWN
            );
            self.legend.push((
                "unknown (not recognised: unusable)".into(),
                palette::UNKNOWN.into(),
                5.0,
            ));
        }
        self.legend
            .push(("single wall".into(), palette::SINGLE_WALL.into(), 1.0));
        self.legend.push((
            "double wall (bond line)".into(),
            palette::DOUBLE_WALL.into(),
            3.0,
        ));
        self.legend
            .push(("block outline".into(), palette::OUTLINE.into(), 1.5));
        if !block.clean_edges.is_empty() {
            self.legend.push((
                "clean straight edge".into(),
                palette::CLEAN_EDGE.into(),
                5.0,
            ));
        }
        self
    }

    /// A part's contours as placed in the block frame, with each contour's start point
    /// and cutting direction.
    pub fn pattern(&mut self, pattern: &Pattern) -> &mut Self {
        let mut fill = String::new();
        for c in &pattern.contours {
            path_data(&mut fill, &c.points, true);
        }
        let _ = writeln!(
            self.body,
            "<path d=\"{fill}\" fill=\"{}\" fill-opacity=\"0.12\" fill-rule=\"evenodd\" stroke=\"none\"/>",
            palette::PART_OUTER
        );
        for c in &pattern.contours {
            self.points.extend(c.points.iter().copied());
            let mut d = String::new();
            path_data(&mut d, &c.points, true);
            let colour = if c.hole {
                palette::PART_HOLE
            } else {
                palette::PART_OUTER
            };
            let _ = writeln!(
                self.body,
                "<path d=\"{d}\" fill=\"none\" stroke=\"{colour}\" stroke-width=\"1.6\" stroke-linejoin=\"round\"/>"
            );
            // Start point and direction arrow.
            if c.points.len() >= 2 {
                let s = c.points[0];
                let mut k = 1;
                while k + 1 < c.points.len() && c.points[k].dist(s) < 8.0 {
                    k += 1;
                }
                let dir = (c.points[k] - s).normalized();
                let tip = s + dir * 12.0;
                let l = tip - dir * 5.0 + dir.perp() * 3.0;
                let r = tip - dir * 5.0 - dir.perp() * 3.0;
                let _ = writeln!(
                    self.body,
                    "<circle cx=\"{:.3}\" cy=\"{:.3}\" r=\"3\" fill=\"{}\"/><path d=\"M{:.3} {:.3} L{:.3} {:.3} M{:.3} {:.3} L{:.3} {:.3} L{:.3} {:.3}\" fill=\"none\" stroke=\"{}\" stroke-width=\"1.2\"/>",
                    s.x, s.y, palette::START,
                    s.x, s.y, tip.x, tip.y, l.x, l.y, tip.x, tip.y, r.x, r.y,
                    palette::START
                );
            }
        }
        self.legend
            .push(("part outer contour".into(), palette::PART_OUTER.into(), 3.0));
        if pattern.holes().next().is_some() {
            self.legend
                .push(("part hole".into(), palette::PART_HOLE.into(), 3.0));
        }
        self.legend.push((
            "contour start and direction".into(),
            palette::START.into(),
            3.0,
        ));
        self
    }

    /// Raw SVG drawn in block coordinates (mm, y up), for layers other crates add.
    pub fn raw(&mut self, svg: &str, extent: &[Vec2]) -> &mut Self {
        self.body.push_str(svg);
        self.points.extend_from_slice(extent);
        self
    }

    /// Adds a legend entry.
    pub fn legend(&mut self, label: &str, colour: &str, width: f64) -> &mut Self {
        self.legend
            .push((label.to_string(), colour.to_string(), width));
        self
    }

    /// The picture as SVG text; `px_per_mm` sets its nominal size.
    pub fn to_svg(&self, px_per_mm: f64) -> Result<String, RenderError> {
        let (lo, hi) = bounding_box(self.points.iter().copied()).ok_or(RenderError::Empty)?;
        let margin = 20.0;
        let (w_mm, h_mm) = (hi.x - lo.x + 2.0 * margin, hi.y - lo.y + 2.0 * margin);
        let s = px_per_mm;
        let header_px = 34.0 + 20.0 * self.subtitle.len() as f64;
        let legend_w = 260.0;
        let width = w_mm * s + legend_w;
        let height = (h_mm * s + header_px).max(header_px + 24.0 * self.legend.len() as f64 + 80.0);
        let mut out = String::with_capacity(self.body.len() + 4096);
        let _ = writeln!(
            out,
            "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width:.0}\" height=\"{height:.0}\" viewBox=\"0 0 {width:.1} {height:.1}\" font-family=\"DejaVu Sans, sans-serif\">"
        );
        let _ = writeln!(out, "<rect width=\"100%\" height=\"100%\" fill=\"white\"/>");
        let _ = writeln!(
            out,
            "<text x=\"12\" y=\"26\" font-size=\"20\" font-weight=\"bold\">{}</text>",
            esc(&self.title)
        );
        for (i, line) in self.subtitle.iter().enumerate() {
            let _ = writeln!(
                out,
                "<text x=\"12\" y=\"{}\" font-size=\"14\" fill=\"#333\">{}</text>",
                48.0 + 20.0 * i as f64,
                esc(line)
            );
        }
        // Block frame: x right, y up; the drawing sits below the header.
        let _ = writeln!(
            out,
            "<g transform=\"translate({:.3} {:.3}) scale({s} {})\">",
            (margin - lo.x) * s,
            header_px + (hi.y + margin) * s,
            -s
        );
        out.push_str(&self.body);
        // Scale bar: 100 mm (or 10 mm for small drawings).
        let bar = if w_mm > 300.0 { 100.0 } else { 10.0 };
        let (bx, by) = (lo.x, lo.y - margin * 0.6);
        let _ = writeln!(
            out,
            "<path d=\"M{bx:.3} {by:.3} h{bar}\" stroke=\"black\" stroke-width=\"{:.3}\"/></g>",
            3.0 / s
        );
        let _ = writeln!(
            out,
            "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"12\">{bar:.0} mm</text>",
            (bx - lo.x + margin) * s,
            header_px + (hi.y + margin - by) * s - 6.0
        );
        // Legend.
        let lx = w_mm * s + 16.0;
        for (i, (label, colour, wpx)) in self.legend.iter().enumerate() {
            let y = header_px + 24.0 + 24.0 * i as f64;
            let _ = writeln!(
                out,
                "<path d=\"M{lx:.1} {y:.1} h34\" stroke=\"{colour}\" stroke-width=\"{wpx}\"/><text x=\"{:.1}\" y=\"{:.1}\" font-size=\"13\">{}</text>",
                lx + 42.0,
                y + 4.5,
                esc(label)
            );
        }
        out.push_str("</svg>\n");
        Ok(out)
    }

    /// Writes SVG or PNG by the file's extension. PNG is rasterised at `px_per_mm`,
    /// capped so that its longer side stays under 6000 px.
    pub fn save(&self, path: &Path, px_per_mm: f64) -> Result<(), RenderError> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("")
            .to_ascii_lowercase();
        let write = |bytes: &[u8]| {
            std::fs::write(path, bytes).map_err(|source| RenderError::Write {
                path: path.to_path_buf(),
                source,
            })
        };
        match ext.as_str() {
            "svg" => write(self.to_svg(px_per_mm)?.as_bytes()),
            "png" => {
                let (lo, hi) =
                    bounding_box(self.points.iter().copied()).ok_or(RenderError::Empty)?;
                let long = (hi.x - lo.x).max(hi.y - lo.y) + 40.0;
                let s = px_per_mm.min(6000.0 / long);
                write(&svg_to_png(&self.to_svg(s)?)?)
            }
            _ => Err(RenderError::UnknownType {
                path: path.to_path_buf(),
                ext,
            }),
        }
    }
}

/// Rasterises SVG text to PNG bytes at its nominal size, with the system's fonts.
pub fn svg_to_png(svg: &str) -> Result<Vec<u8>, RenderError> {
    let mut opt = resvg::usvg::Options::default();
    opt.fontdb_mut().load_system_fonts();
    let tree =
        resvg::usvg::Tree::from_str(svg, &opt).map_err(|e| RenderError::Raster(e.to_string()))?;
    let size = tree.size().to_int_size();
    let mut pixmap =
        resvg::tiny_skia::Pixmap::new(size.width(), size.height()).ok_or_else(|| {
            RenderError::Raster(format!(
                "a {}×{} px image is too large",
                size.width(),
                size.height()
            ))
        })?;
    resvg::render(
        &tree,
        resvg::tiny_skia::Transform::default(),
        &mut pixmap.as_mut(),
    );
    pixmap
        .encode_png()
        .map_err(|e| RenderError::Raster(e.to_string()))
}

/// Draws a plan over a picture: the placed contours, every cut with its knife footprint
/// (and its number in cutting order), and the problem points.
pub fn plan_layer(pic: &mut Picture, plan: &planner::plan::Plan) {
    let mut d = String::new();
    let mut extent = Vec::new();
    for c in &plan.contours_mm {
        path_data(&mut d, &c.points, true);
        extent.extend(c.points.iter().copied());
    }
    let mut svg = format!(
        "<path d=\"{d}\" fill=\"{}\" fill-opacity=\"0.10\" fill-rule=\"evenodd\" stroke=\"{}\" stroke-width=\"0.8\"/>\n",
        palette::PART_OUTER,
        palette::PART_OUTER
    );
    let (hw, ht) = (
        0.5 * plan.settings.cut.knife_width_mm,
        0.5 * plan.settings.cut.knife_thickness_mm,
    );
    for c in &plan.cuts {
        let p = Vec2::new(c.x_mm, c.y_mm);
        let u = Vec2::from_angle(c.knife_deg.to_radians());
        let v = u.perp();
        let corners = [
            p + u * hw + v * ht,
            p - u * hw + v * ht,
            p - u * hw - v * ht,
            p + u * hw - v * ht,
        ];
        let mut q = String::new();
        path_data(&mut q, &corners, true);
        let colour = if !c.problems.is_empty() {
            palette::PROBLEM
        } else if c.double {
            palette::DOUBLE_WALL
        } else {
            palette::KNIFE
        };
        let _ = writeln!(
            svg,
            // The footprint, and a dot that keeps the cut visible at overview scales.
            "<path d=\"{q}\" fill=\"{colour}\" fill-opacity=\"0.85\" stroke=\"none\"/><circle cx=\"{:.3}\" cy=\"{:.3}\" r=\"1.3\" fill=\"{colour}\" fill-opacity=\"0.55\"/>",
            p.x,
            p.y
        );
    }
    for pr in &plan.problems {
        let _ = writeln!(
            svg,
            "<circle cx=\"{:.3}\" cy=\"{:.3}\" r=\"4\" fill=\"none\" stroke=\"{}\" stroke-width=\"1.2\"/>",
            pr.x_mm,
            pr.y_mm,
            palette::PROBLEM
        );
    }
    pic.raw(&svg, &extent);
    pic.legend("part contour (placed)", palette::PART_OUTER, 2.0);
    pic.legend("cut: knife footprint (and dot)", palette::KNIFE, 4.0);
    pic.legend("problem point", palette::PROBLEM, 4.0);
}

/// Draws a simulated plunge: the walls at rest (thin grey), displaced ×`magnify` (red),
/// and the blade's footprint (black). `segments` are (at rest, displaced) pairs.
pub fn plunge_layer(
    pic: &mut Picture,
    segments: &[([Vec2; 2], [Vec2; 2])],
    blade: [Vec2; 4],
    magnify: f64,
) {
    let (mut rest, mut moved) = (String::new(), String::new());
    let mut extent = Vec::new();
    for (r, d) in segments {
        path_data(&mut rest, r, false);
        path_data(&mut moved, d, false);
        extent.extend_from_slice(r);
    }
    let mut knife = String::new();
    path_data(&mut knife, &blade, true);
    let svg = format!(
        "<path d=\"{rest}\" fill=\"none\" stroke=\"{}\" stroke-width=\"0.12\" stroke-opacity=\"0.6\"/>\n<path d=\"{moved}\" fill=\"none\" stroke=\"{}\" stroke-width=\"0.18\"/>\n<path d=\"{knife}\" fill=\"{}\" fill-opacity=\"0.8\" stroke=\"none\"/>\n",
        palette::SINGLE_WALL,
        palette::PART_OUTER,
        palette::KNIFE
    );
    pic.raw(&svg, &extent);
    pic.legend("walls at rest", palette::SINGLE_WALL, 1.0);
    pic.legend(
        &format!("blade in (displacements × {magnify:.0})"),
        palette::PART_OUTER,
        2.0,
    );
    pic.legend("blade", palette::KNIFE, 4.0);
}
