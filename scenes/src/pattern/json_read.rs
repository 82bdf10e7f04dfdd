//! The simple JSON pattern form:
//!
//! ```json
//! { "format": "honeycut-pattern", "version": 1, "units": "mm",
//!   "contours": [ { "points": [[0, 0], [100, 0, 0.414], [100, 100], [0, 100]] } ] }
//! ```
//!
//! Each contour is closed; a point may carry a third number, the bulge of the arc to the
//! next point (as in DXF: tan of a quarter of the swept angle, positive counter-clockwise).
//! `units` is `mm` (default) or `in`.

use super::flatten;
use super::{LoadOptions, PatternError, Piece, Pieces};
use crate::geom::Vec2;
use serde::Deserialize;
use std::path::Path;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    format: String,
    version: u32,
    #[serde(default)]
    name: Option<String>,
    #[serde(default)]
    description: Option<String>,
    #[serde(default = "default_units")]
    units: String,
    contours: Vec<JsonContour>,
}

fn default_units() -> String {
    "mm".to_string()
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonContour {
    points: Vec<Vec<f64>>,
    #[serde(default)]
    name: Option<String>,
}

pub(super) fn read(bytes: &[u8], path: &Path, opts: &LoadOptions) -> Result<Pieces, PatternError> {
    let file: File = serde_json::from_slice(bytes).map_err(|e| PatternError::Json {
        path: path.to_path_buf(),
        line: e.line(),
        column: e.column(),
        message: crate::json::explain_json_error(&e),
    })?;
    let _ = (&file.name, &file.description);
    let element = |element: String, message: String| PatternError::Element {
        path: path.to_path_buf(),
        element,
        message,
    };
    if file.format != "honeycut-pattern" {
        return Err(element(
            "format".into(),
            format!("is {:?}, expected \"honeycut-pattern\"", file.format),
        ));
    }
    if file.version != 1 {
        return Err(element(
            "version".into(),
            format!(
                "{} is not known to this build (it reads version 1)",
                file.version
            ),
        ));
    }
    let scale = match file.units.as_str() {
        "mm" => 1.0,
        "in" | "inch" => 25.4,
        other => {
            return Err(element(
                "units".into(),
                format!("{other:?} is not a unit; use \"mm\" or \"in\""),
            ))
        }
    };
    let mut out = Pieces {
        units: file.units.clone(),
        ..Pieces::default()
    };
    for (ci, c) in file.contours.iter().enumerate() {
        let mut verts = Vec::with_capacity(c.points.len());
        for (pi, p) in c.points.iter().enumerate() {
            let here = format!("contours[{ci}].points[{pi}]");
            if p.len() != 2 && p.len() != 3 {
                return Err(element(
                    here,
                    format!(
                        "has {} numbers; a point is [x, y] or [x, y, bulge]",
                        p.len()
                    ),
                ));
            }
            if p.iter().any(|x| !x.is_finite()) {
                return Err(element(here, "is not finite".into()));
            }
            verts.push((
                Vec2::new(p[0] * scale, p[1] * scale),
                p.get(2).copied().unwrap_or(0.0),
            ));
        }
        if verts.len() < 2 {
            return Err(element(
                format!("contours[{ci}]"),
                format!("has {} point(s); a contour needs at least 3", verts.len()),
            ));
        }
        let n = verts.len();
        let mut pts = Vec::new();
        for i in 0..n {
            let (p, b) = verts[i];
            pts.push(p);
            pts.extend(flatten::bulge_points(
                p,
                verts[(i + 1) % n].0,
                b,
                opts.flatten_tolerance_mm,
            ));
        }
        out.pieces.push(Piece {
            points: pts,
            closed: true,
            origin: c.name.clone().unwrap_or_else(|| format!("contours[{ci}]")),
        });
    }
    Ok(out)
}
