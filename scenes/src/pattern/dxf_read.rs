//! DXF through the `dxf` crate: LINE, ARC, CIRCLE, ELLIPSE, LWPOLYLINE (bulges), POLYLINE,
//! SPLINE, and INSERT of blocks (nested, with scale, mirror, rotation and arrays), in the
//! units `$INSUNITS` names.

use super::flatten;
use super::{LoadOptions, PatternError, Piece, Pieces};
use crate::geom::{Affine2, Vec2};
use dxf::entities::{Entity, EntityType};
use dxf::enums::Units;
use dxf::{Drawing, Point, Vector};
use std::collections::HashMap;
use std::path::Path;

/// Deepest nesting of INSERTs followed before the file is called cyclic.
const MAX_INSERT_DEPTH: usize = 32;

fn unit_scale(u: Units) -> (f64, &'static str) {
    match u {
        Units::Unitless => (1.0, "unitless ($INSUNITS=0), read as mm"),
        Units::Inches => (25.4, "inches ($INSUNITS=1)"),
        Units::Feet => (304.8, "feet ($INSUNITS=2)"),
        Units::Millimeters => (1.0, "mm ($INSUNITS=4)"),
        Units::Centimeters => (10.0, "cm ($INSUNITS=5)"),
        Units::Meters => (1000.0, "m ($INSUNITS=6)"),
        Units::Microinches => (25.4e-6, "microinches ($INSUNITS=8)"),
        Units::Mils => (0.0254, "mils ($INSUNITS=9)"),
        Units::Yards => (914.4, "yards ($INSUNITS=10)"),
        Units::Microns => (1e-3, "microns ($INSUNITS=13)"),
        Units::Decimeters => (100.0, "dm ($INSUNITS=14)"),
        Units::USSurveyFeet => (1200.0 / 3937.0 * 1000.0, "US survey feet ($INSUNITS=21)"),
        Units::USSurveyInch => (1000.0 / 39.37, "US survey inches ($INSUNITS=22)"),
        _ => (f64::NAN, "a unit too large or too small for a part"),
    }
}

/// Units given by name, overriding the header.
fn units_named(name: &str) -> Option<(f64, &'static str)> {
    Some(match name.trim().to_ascii_lowercase().as_str() {
        "mm" | "millimeter" | "millimeters" | "millimetre" | "millimetres" => {
            (1.0, "mm (as asked)")
        }
        "cm" => (10.0, "cm (as asked)"),
        "m" | "meter" | "meters" | "metre" | "metres" => (1000.0, "m (as asked)"),
        "in" | "inch" | "inches" => (25.4, "inches (as asked)"),
        "ft" | "foot" | "feet" => (304.8, "feet (as asked)"),
        _ => return None,
    })
}

fn v(p: &Point) -> Vec2 {
    Vec2::new(p.x, p.y)
}

/// The entity's object coordinate system as seen from above: mirrored in x when its
/// extrusion points down (the arbitrary-axis rule for N = (0, 0, −1)).
fn ocs(normal: &Vector) -> Affine2 {
    if normal.z < 0.0 {
        Affine2::scale(-1.0, 1.0)
    } else {
        Affine2::IDENTITY
    }
}

struct Reader<'d> {
    blocks: HashMap<&'d str, &'d dxf::Block>,
    tol: f64,
    out: Pieces,
    path: &'d Path,
}

fn kind(e: &EntityType) -> String {
    let dbg = format!("{e:?}");
    dbg.split(['(', ' ', '{'])
        .next()
        .unwrap_or("entity")
        .to_ascii_uppercase()
}

impl<'d> Reader<'d> {
    fn entity(
        &mut self,
        e: &'d Entity,
        world_from_entity: Affine2,
        context: &str,
        depth: usize,
    ) -> Result<(), PatternError> {
        let tol = self.tol / world_from_entity.mean_scale().max(1e-12);
        let name = |t: &str| format!("{t} #{:X}{context}", e.common.handle.0);
        let push =
            |this: &mut Self, pts: Vec<Vec2>, closed: bool, origin: String, local: Affine2| {
                let t = world_from_entity.then_from(local);
                let pts: Vec<Vec2> = pts.into_iter().map(|p| t.apply(p)).collect();
                if pts.iter().all(|p| p.is_finite()) && pts.len() >= 2 {
                    this.out.pieces.push(Piece {
                        points: pts,
                        closed,
                        origin,
                    });
                }
            };
        match &e.specific {
            EntityType::Line(l) => push(
                self,
                vec![v(&l.p1), v(&l.p2)],
                false,
                name("LINE"),
                Affine2::IDENTITY,
            ),
            EntityType::Arc(a) => {
                let mut sweep = (a.end_angle - a.start_angle).rem_euclid(360.0);
                if sweep == 0.0 {
                    sweep = 360.0;
                }
                let pts = flatten::arc(
                    v(&a.center),
                    a.radius,
                    a.start_angle.to_radians(),
                    sweep.to_radians(),
                    tol,
                );
                push(self, pts, false, name("ARC"), ocs(&a.normal));
            }
            EntityType::Circle(c) => {
                if c.radius.is_nan() || c.radius <= 0.0 {
                    return Err(self.element(
                        &name("CIRCLE"),
                        format!("radius {} is not positive", c.radius),
                    ));
                }
                push(
                    self,
                    flatten::circle(v(&c.center), c.radius, tol),
                    true,
                    name("CIRCLE"),
                    ocs(&c.normal),
                );
            }
            EntityType::Ellipse(el) => {
                // Centre and major axis are in world coordinates; the minor axis is the
                // major turned a quarter about the normal.
                let major = Vec2::new(el.major_axis.x, el.major_axis.y);
                let turn = if el.normal.z < 0.0 { -1.0 } else { 1.0 };
                let minor = major.perp() * (el.minor_axis_ratio * turn);
                let (t0, t1) = (el.start_parameter, el.end_parameter);
                let full = ((t1 - t0).rem_euclid(std::f64::consts::TAU)).abs() < 1e-9;
                let mut pts = flatten::ellipse(
                    v(&el.center),
                    major,
                    minor,
                    t0,
                    if full { t0 + std::f64::consts::TAU } else { t1 },
                    tol,
                );
                if full {
                    pts.pop();
                }
                push(self, pts, full, name("ELLIPSE"), Affine2::IDENTITY);
            }
            EntityType::LwPolyline(pl) => {
                let verts: Vec<(Vec2, f64)> = pl
                    .vertices
                    .iter()
                    .map(|q| (Vec2::new(q.x, q.y), q.bulge))
                    .collect();
                let closed = pl.is_closed();
                push(
                    self,
                    bulged(&verts, closed, tol),
                    closed,
                    name("LWPOLYLINE"),
                    ocs(&pl.extrusion_direction),
                );
            }
            EntityType::Polyline(pl) => {
                if pl.is_polyface_mesh() || pl.is_3d_polygon_mesh() {
                    *self
                        .out
                        .ignored
                        .entry("POLYLINE (mesh)".to_string())
                        .or_default() += 1;
                    return Ok(());
                }
                let verts: Vec<(Vec2, f64)> =
                    pl.vertices().map(|q| (v(&q.location), q.bulge)).collect();
                let closed = pl.is_closed();
                let local = if pl.is_3d_polyline() {
                    Affine2::IDENTITY
                } else {
                    ocs(&pl.normal)
                };
                push(
                    self,
                    bulged(&verts, closed, tol),
                    closed,
                    name("POLYLINE"),
                    local,
                );
            }
            EntityType::Spline(sp) => {
                let ctrl: Vec<Vec2> = sp.control_points.iter().map(v).collect();
                let pts = if ctrl.is_empty() {
                    sp.fit_points.iter().map(v).collect()
                } else {
                    flatten::bspline(
                        sp.degree_of_curve.max(0) as usize,
                        &sp.knot_values,
                        &ctrl,
                        &sp.weight_values,
                        tol,
                    )
                    .map_err(|m| self.element(&name("SPLINE"), m))?
                };
                let closed = sp.is_closed() && pts.len() > 2;
                push(self, pts, closed, name("SPLINE"), Affine2::IDENTITY);
            }
            EntityType::Insert(ins) => {
                let here = name("INSERT");
                if depth >= MAX_INSERT_DEPTH {
                    return Err(self.element(&here, format!("blocks nest deeper than {MAX_INSERT_DEPTH} levels (a block that inserts itself?)")));
                }
                let Some(block) = self.blocks.get(ins.name.as_str()).copied() else {
                    return Err(self.element(
                        &here,
                        format!(
                            "inserts block {:?}, which the file does not define",
                            ins.name
                        ),
                    ));
                };
                let (sx, sy) = (ins.x_scale_factor, ins.y_scale_factor);
                if !(sx.is_finite() && sy.is_finite()) || sx == 0.0 || sy == 0.0 {
                    return Err(self.element(&here, format!("scale ({sx}, {sy}) is degenerate")));
                }
                let cols = ins.column_count.max(1);
                let rows = ins.row_count.max(1);
                let base = Affine2::translation(-v(&block.base_point));
                let rot = Affine2::rotation(ins.rotation.to_radians());
                for c in 0..cols {
                    for r in 0..rows {
                        let cell = Affine2::translation(Vec2::new(
                            c as f64 * ins.column_spacing,
                            r as f64 * ins.row_spacing,
                        ));
                        let local = ocs(&ins.extrusion_direction)
                            .then_from(Affine2::translation(v(&ins.location)))
                            .then_from(rot)
                            .then_from(cell)
                            .then_from(Affine2::scale(sx, sy))
                            .then_from(base);
                        let t = world_from_entity.then_from(local);
                        let ctx = format!(
                            " in block {:?} (INSERT #{:X})",
                            block.name, e.common.handle.0
                        );
                        for be in &block.entities {
                            self.entity(be, t, &ctx, depth + 1)?;
                        }
                    }
                }
            }
            other => {
                *self.out.ignored.entry(kind(other)).or_default() += 1;
            }
        }
        Ok(())
    }

    fn element(&self, element: &str, message: String) -> PatternError {
        PatternError::Element {
            path: self.path.to_path_buf(),
            element: element.to_string(),
            message,
        }
    }
}

/// A polyline with bulges to points.
fn bulged(verts: &[(Vec2, f64)], closed: bool, tol: f64) -> Vec<Vec2> {
    let mut pts = Vec::with_capacity(verts.len() * 2);
    let n = verts.len();
    let segs = if closed { n } else { n.saturating_sub(1) };
    if n > 0 {
        pts.push(verts[0].0);
    }
    for i in 0..segs {
        let (p, b) = verts[i];
        let q = verts[(i + 1) % n].0;
        pts.extend(flatten::bulge_points(p, q, b, tol));
        if !(closed && i + 1 == n) {
            pts.push(q);
        }
    }
    pts
}

pub(super) fn read(bytes: &[u8], path: &Path, opts: &LoadOptions) -> Result<Pieces, PatternError> {
    let drawing =
        Drawing::load(&mut std::io::Cursor::new(bytes)).map_err(|e| PatternError::Dxf {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
    let (scale, units) = match &opts.units {
        Some(name) => units_named(name).ok_or_else(|| PatternError::Dxf {
            path: path.to_path_buf(),
            message: format!("--units {name:?}: choose mm, cm, m, inch or ft"),
        })?,
        None => unit_scale(drawing.header.default_drawing_units),
    };
    if !scale.is_finite() {
        return Err(PatternError::Dxf {
            path: path.to_path_buf(),
            message: format!("$INSUNITS says {units}; save the part in mm or inches"),
        });
    }
    let mut reader = Reader {
        blocks: drawing.blocks().map(|b| (b.name.as_str(), b)).collect(),
        tol: opts.flatten_tolerance_mm,
        out: Pieces {
            units: units.to_string(),
            ..Pieces::default()
        },
        path,
    };
    let mm_from_file = Affine2::scale(scale, scale);
    for e in drawing.entities() {
        if e.common.is_in_paper_space {
            *reader
                .out
                .ignored
                .entry("paper-space entity".to_string())
                .or_default() += 1;
            continue;
        }
        reader.entity(e, mm_from_file, "", 0)?;
    }
    Ok(reader.out)
}
