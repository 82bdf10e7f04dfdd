//! SVG through `usvg`, which resolves every shape element and path command, `transform`s,
//! `viewBox` and units. User units are CSS pixels, `1/dpi` inch (96 by the SVG rule; old
//! Inkscape files meant 90 and Illustrator 72: see [`LoadOptions::svg_dpi`]). The y axis
//! is flipped so that the part reads the same way up in the machine frame (y away from the
//! operator) as on screen.

use super::flatten;
use super::{LoadOptions, PatternError, Piece, Pieces};
use crate::geom::Vec2;
use std::path::Path;
use usvg::tiny_skia_path::PathSegment;

pub(super) fn read(bytes: &[u8], path: &Path, opts: &LoadOptions) -> Result<Pieces, PatternError> {
    if !(opts.svg_dpi.is_finite() && opts.svg_dpi > 0.0) {
        return Err(PatternError::Svg {
            path: path.to_path_buf(),
            message: format!("svg dpi {} must be positive", opts.svg_dpi),
        });
    }
    let options = usvg::Options {
        dpi: opts.svg_dpi as f32,
        ..usvg::Options::default()
    };
    let tree = usvg::Tree::from_data(bytes, &options).map_err(|e| PatternError::Svg {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let mm_per_unit = 25.4 / opts.svg_dpi;
    let mut out = Pieces {
        units: format!(
            "SVG user units at {} per inch ({mm_per_unit:.6} mm each)",
            opts.svg_dpi
        ),
        ..Pieces::default()
    };
    walk(
        tree.root(),
        mm_per_unit,
        opts.flatten_tolerance_mm,
        &mut out,
    );
    // Text is no geometry to cut; usvg drops it when no font is loaded, so count it from
    // the document itself.
    if let Ok(doc) = std::str::from_utf8(bytes)
        .map_err(|_| ())
        .and_then(|t| usvg::roxmltree::Document::parse(t).map_err(|_| ()))
    {
        let texts = doc.descendants().filter(|n| n.has_tag_name("text")).count();
        if texts > 0 {
            out.ignored.insert("text".to_string(), texts);
        }
    }
    Ok(out)
}

fn walk(group: &usvg::Group, mm: f64, tol: f64, out: &mut Pieces) {
    for node in group.children() {
        match node {
            usvg::Node::Group(g) => walk(g, mm, tol, out),
            usvg::Node::Path(p) => path_pieces(p, mm, tol, out),
            usvg::Node::Text(_) => {}
            usvg::Node::Image(_) => *out.ignored.entry("image".to_string()).or_default() += 1,
        }
    }
}

fn path_pieces(p: &usvg::Path, mm: f64, tol: f64, out: &mut Pieces) {
    let t = p.abs_transform();
    let (sx, kx, ky, sy, tx, ty) = (
        t.sx as f64,
        t.kx as f64,
        t.ky as f64,
        t.sy as f64,
        t.tx as f64,
        t.ty as f64,
    );
    let to_mm = |q: usvg::tiny_skia_path::Point| -> Vec2 {
        let (x, y) = (q.x as f64, q.y as f64);
        Vec2::new((sx * x + kx * y + tx) * mm, -(ky * x + sy * y + ty) * mm)
    };
    let origin = if p.id().is_empty() {
        "path".to_string()
    } else {
        format!("path id={:?}", p.id())
    };
    let mut current: Vec<Vec2> = Vec::new();
    let mut sub = 0usize;
    let flush = |pts: &mut Vec<Vec2>, closed: bool, sub: &mut usize, out: &mut Pieces| {
        if pts.len() >= 2 {
            let mut points = std::mem::take(pts);
            if closed && points.len() > 2 && points[0].dist(points[points.len() - 1]) < 1e-9 {
                points.pop();
            }
            out.pieces.push(Piece {
                points,
                closed,
                origin: format!("{origin} subpath {}", *sub),
            });
        }
        pts.clear();
        *sub += 1;
    };
    for seg in p.data().segments() {
        match seg {
            PathSegment::MoveTo(q) => {
                flush(&mut current, false, &mut sub, out);
                current.push(to_mm(q));
            }
            PathSegment::LineTo(q) => current.push(to_mm(q)),
            PathSegment::QuadTo(c, q) => {
                if let Some(&last) = current.last() {
                    // Flatten in mm after the transform (transforms are affine).
                    current.extend(flatten::quad(last, to_mm(c), to_mm(q), tol));
                }
            }
            PathSegment::CubicTo(c1, c2, q) => {
                if let Some(&last) = current.last() {
                    current.extend(flatten::cubic(last, to_mm(c1), to_mm(c2), to_mm(q), tol));
                }
            }
            PathSegment::Close => {
                let start = current.first().copied();
                flush(&mut current, true, &mut sub, out);
                // A path may continue from the closed subpath's start point.
                if let Some(s) = start {
                    current.push(s);
                }
            }
        }
    }
    flush(&mut current, false, &mut sub, out);
}
