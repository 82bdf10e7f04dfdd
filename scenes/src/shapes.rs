//! The paper's seven test shapes, bundled: sections of different curvature, right-angle
//! changes of the contour, Ø40 mm holes for embedded fasteners; about 0.17 m² each on
//! average. The files live in `scenes/shapes/` and are compiled in, so the demo needs no
//! files.

use crate::pattern::{from_json_str, LoadOptions, Pattern, PatternError};

/// `(name, JSON text)` of every bundled shape.
pub const SHAPES: [(&str, &str); 7] = [
    (
        "panel_rounded",
        include_str!("../shapes/panel_rounded.json"),
    ),
    ("wing_rib", include_str!("../shapes/wing_rib.json")),
    ("l_bracket", include_str!("../shapes/l_bracket.json")),
    ("ring_sector", include_str!("../shapes/ring_sector.json")),
    ("flange", include_str!("../shapes/flange.json")),
    ("s_panel", include_str!("../shapes/s_panel.json")),
    ("window_frame", include_str!("../shapes/window_frame.json")),
];

/// The shape the demo uses.
pub const DEFAULT_SHAPE: &str = "panel_rounded";

/// Names of the bundled shapes.
pub fn names() -> impl Iterator<Item = &'static str> {
    SHAPES.iter().map(|(n, _)| *n)
}

/// Loads a bundled shape by name.
pub fn builtin(name: &str) -> Result<Pattern, PatternError> {
    let Some((_, text)) = SHAPES.iter().find(|(n, _)| *n == name) else {
        return Err(PatternError::Element {
            path: format!("builtin:{name}").into(),
            element: "name".to_string(),
            message: format!(
                "no bundled shape is called {name:?}; the bundled shapes are {}",
                names().collect::<Vec<_>>().join(", ")
            ),
        });
    };
    from_json_str(text, &format!("builtin:{name}"), &LoadOptions::default())
}

/// A pattern from a path, or a bundled shape given as `builtin:NAME`.
pub fn load_any(spec: &str, opts: &LoadOptions) -> Result<Pattern, PatternError> {
    match spec.strip_prefix("builtin:") {
        Some(name) => builtin(name),
        None => crate::pattern::load(std::path::Path::new(spec), opts),
    }
}
