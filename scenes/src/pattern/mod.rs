//! Part patterns: the shapes to cut, read from DXF, SVG or a simple JSON form.
//!
//! Every reader turns its file into *pieces* (polylines in mm, each knowing the entity it
//! came from); [`chain`] joins the pieces into closed contours within a tolerance, nests
//! them (outer boundaries and holes) and orients them (outer counter-clockwise, holes
//! clockwise). What cannot be closed is kept as an open chain with the gap that stopped it,
//! so a person can see where the drawing is broken.

pub mod chain;
mod dxf_read;
pub mod flatten;
mod json_read;
mod svg_read;

use crate::geom::{bounding_box, signed_area, Vec2};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

pub use chain::{ContourIssue, OpenChain};

/// How patterns are read.
#[derive(Clone, Debug, PartialEq)]
pub struct LoadOptions {
    /// End points closer than this are the same point when chaining, mm.
    pub chain_tolerance_mm: f64,
    /// Also bridge gaps up to this size, mm (0: do not).
    pub close_gaps_mm: f64,
    /// Largest distance between a curve and its polyline, mm.
    pub flatten_tolerance_mm: f64,
    /// SVG user units per inch (CSS: 96). Old Inkscape files use 90, Illustrator 72.
    pub svg_dpi: f64,
    /// Read a DXF in these units whatever its `$INSUNITS` says (`mm`, `cm`, `m`, `inch`,
    /// `ft`): for files whose unit header is wrong.
    pub units: Option<String>,
}

impl Default for LoadOptions {
    fn default() -> Self {
        LoadOptions {
            chain_tolerance_mm: 0.01,
            close_gaps_mm: 0.0,
            flatten_tolerance_mm: 0.005,
            svg_dpi: 96.0,
            units: None,
        }
    }
}

/// A closed contour of a part, in mm. The first point is the start, the order the
/// cutting direction: counter-clockwise for outer boundaries, clockwise for holes.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Contour {
    pub points: Vec<Vec2>,
    pub hole: bool,
    /// Nesting depth: 0 for a part's outer boundary, 1 for its holes, 2 for an island in a
    /// hole, ...
    pub depth: usize,
    /// The entities it was made of, for messages.
    pub origin: String,
}

impl Contour {
    /// Area, positive for outers and negative for holes.
    pub fn signed_area_mm2(&self) -> f64 {
        signed_area(&self.points)
    }
    pub fn area_mm2(&self) -> f64 {
        self.signed_area_mm2().abs()
    }
    pub fn perimeter_mm(&self) -> f64 {
        let n = self.points.len();
        (0..n)
            .map(|i| self.points[i].dist(self.points[(i + 1) % n]))
            .sum()
    }
    pub fn bbox(&self) -> (Vec2, Vec2) {
        bounding_box(self.points.iter().copied()).unwrap_or_default()
    }
}

/// What was read from a pattern file.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Pattern {
    /// The file it came from (or `builtin:NAME`).
    pub source: String,
    /// How the file's units were read, in words.
    pub units: String,
    pub contours: Vec<Contour>,
    /// Problems with contours: open chains, self-intersections, zero areas.
    pub issues: Vec<ContourIssue>,
    /// Entities or elements that carry no geometry to cut (text, dimensions), by kind.
    pub ignored: BTreeMap<String, usize>,
    /// Pieces dropped before chaining because an earlier piece had exactly the same points
    /// (some exporters, ODA-based ones among them, write every entity twice).
    pub duplicates_dropped: usize,
    /// What looks wrong without being an error (a drawing larger than any machine's
    /// travel, whose unit header is probably wrong), with what to do.
    pub warnings: Vec<String>,
}

/// A drawing with a side longer than this is larger than any gantry honeycut drives, mm.
pub const LARGEST_PLAUSIBLE_PART_MM: f64 = 5000.0;

impl Pattern {
    pub fn outers(&self) -> impl Iterator<Item = &Contour> {
        self.contours.iter().filter(|c| !c.hole)
    }
    pub fn holes(&self) -> impl Iterator<Item = &Contour> {
        self.contours.iter().filter(|c| c.hole)
    }
    /// Outer areas minus hole areas, mm².
    pub fn net_area_mm2(&self) -> f64 {
        self.contours.iter().map(|c| c.signed_area_mm2()).sum()
    }
    pub fn bbox(&self) -> Option<(Vec2, Vec2)> {
        bounding_box(self.contours.iter().flat_map(|c| c.points.iter().copied()))
    }
    /// The pattern as a cutting job needs it: at least one closed contour and no open or
    /// broken ones.
    pub fn require_clean(&self) -> Result<(), PatternError> {
        if !self.issues.is_empty() {
            return Err(PatternError::Contours {
                path: PathBuf::from(&self.source),
                issues: self.issues.clone(),
            });
        }
        if self.contours.is_empty() {
            return Err(PatternError::NoContour {
                path: PathBuf::from(&self.source),
            });
        }
        Ok(())
    }
    /// Moves and turns every contour.
    pub fn transformed(&self, f: impl Fn(Vec2) -> Vec2) -> Pattern {
        let mut p = self.clone();
        for c in &mut p.contours {
            for q in &mut c.points {
                *q = f(*q);
            }
        }
        p
    }
}

/// Why a pattern could not be read.
#[derive(Debug, thiserror::Error)]
pub enum PatternError {
    #[error("{path}: cannot read: {source}")]
    Read {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: unknown pattern type {ext:?}; use a .dxf, .svg or .json file")]
    UnknownType { path: PathBuf, ext: String },
    #[error("{path}: not a readable DXF file: {message}")]
    Dxf { path: PathBuf, message: String },
    #[error("{path}: not a readable SVG file: {message}")]
    Svg { path: PathBuf, message: String },
    #[error("{path}: line {line}, column {column}: not a valid pattern file: {message}")]
    Json {
        path: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
    #[error("{path}: {element}: {message}")]
    Element {
        path: PathBuf,
        element: String,
        message: String,
    },
    #[error(
        "{path}: no closed contour found: the file holds no geometry that closes into a shape"
    )]
    NoContour { path: PathBuf },
    #[error("{path}: {}", summarize(.issues))]
    Contours {
        path: PathBuf,
        issues: Vec<ContourIssue>,
    },
}

fn summarize(issues: &[ContourIssue]) -> String {
    let mut s: Vec<String> = issues.iter().take(4).map(|i| i.to_string()).collect();
    if issues.len() > 4 {
        s.push(format!("and {} more", issues.len() - 4));
    }
    let hint = if issues.iter().any(|i| matches!(i, ContourIssue::Open(_))) {
        " (to bridge small gaps, load it again closing gaps up to a size, e.g. 1 mm: close gaps in the console, --close-gaps 1.0 on the command line)"
    } else {
        ""
    };
    format!("{}{hint}", s.join("; "))
}

/// A polyline read from a file, before chaining.
#[derive(Clone, Debug, PartialEq)]
pub struct Piece {
    pub points: Vec<Vec2>,
    /// Already closed by the file (circle, closed polyline, `z` in a path).
    pub closed: bool,
    /// The entity or element it came from, for messages.
    pub origin: String,
}

/// Raw result of a reader: pieces and what it skipped.
#[derive(Clone, Debug, Default)]
pub struct Pieces {
    pub pieces: Vec<Piece>,
    pub units: String,
    pub ignored: BTreeMap<String, usize>,
}

/// Reads a pattern file, choosing the reader by extension.
pub fn load(path: &Path, opts: &LoadOptions) -> Result<Pattern, PatternError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or("")
        .to_ascii_lowercase();
    let bytes = std::fs::read(path).map_err(|source| PatternError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let pieces = match ext.as_str() {
        "dxf" => dxf_read::read(&bytes, path, opts)?,
        "svg" => svg_read::read(&bytes, path, opts)?,
        "json" => json_read::read(&bytes, path, opts)?,
        _ => {
            return Err(PatternError::UnknownType {
                path: path.to_path_buf(),
                ext,
            })
        }
    };
    let mut p = chain::assemble(pieces, &path.display().to_string(), opts);
    if let Some((lo, hi)) = p.bbox() {
        let (w, h) = (hi.x - lo.x, hi.y - lo.y);
        if w.max(h) > LARGEST_PLAUSIBLE_PART_MM {
            p.warnings.push(format!(
                "the drawing is {w:.0} × {h:.0} mm (units read: {}), larger than any machine's travel: its unit header is probably wrong; read it in the units it was drawn in with --units mm (or inch, cm, m)",
                p.units
            ));
        }
    }
    Ok(p)
}

/// Reads a pattern in the JSON form from text (bundled shapes use this).
pub fn from_json_str(
    text: &str,
    origin: &str,
    opts: &LoadOptions,
) -> Result<Pattern, PatternError> {
    let pieces = json_read::read(text.as_bytes(), Path::new(origin), opts)?;
    Ok(chain::assemble(pieces, origin, opts))
}

impl fmt::Display for Contour {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (lo, hi) = self.bbox();
        write!(
            f,
            "{} {:.2} mm² ({:.2} × {:.2} mm at {:.3}, {:.3})",
            if self.hole { "hole " } else { "outer" },
            self.area_mm2(),
            hi.x - lo.x,
            hi.y - lo.y,
            lo.x,
            lo.y
        )
    }
}
