//! Pattern loading: the ten real CAD files against their manifest, every entity and path
//! command against closed forms, and every rejection.

use crate::util::{real_patterns_dir, scratch};
use scenes::geom::Vec2;
use scenes::pattern::{load, ContourIssue, LoadOptions, Pattern, PatternError};
use serde_json::Value;
use std::f64::consts::PI;
use std::path::Path;

fn manifest_details() -> Vec<Value> {
    let text = std::fs::read_to_string(real_patterns_dir().join("MANIFEST.details.json"))
        .expect("details");
    serde_json::from_str(&text).expect("details json")
}

/// Our bounding box of a contour in the manifest's frame (SVG files are reported y down).
fn bbox_in_manifest_frame(c: &scenes::pattern::Contour, svg: bool) -> [f64; 4] {
    let (lo, hi) = c.bbox();
    if svg {
        [lo.x, -hi.y, hi.x, -lo.y]
    } else {
        [lo.x, lo.y, hi.x, hi.y]
    }
}

/// Every contour the manifest lists has a counterpart of the same kind, bounding box
/// (within 0.05 mm) and area (within 0.1 %).
fn check_contours(p: &Pattern, detail: &Value, svg: bool) {
    let file = detail["file"].as_str().unwrap_or("?");
    let mut used = vec![false; p.contours.len()];
    for (key, hole) in [("outer_contours", false), ("hole_contours", true)] {
        for want in detail[key].as_array().expect("contour list") {
            let area = want["area_mm2"].as_f64().expect("area");
            let bb: Vec<f64> = want["bbox_mm"]
                .as_array()
                .expect("bbox")
                .iter()
                .map(|v| v.as_f64().expect("num"))
                .collect();
            let found = p.contours.iter().enumerate().position(|(i, c)| {
                let ours = bbox_in_manifest_frame(c, svg);
                !used[i]
                    && c.hole == hole
                    && (c.area_mm2() - area).abs() <= 1e-3 * area + 0.01
                    && ours.iter().zip(&bb).all(|(a, b)| (a - b).abs() <= 0.05)
            });
            match found {
                Some(i) => used[i] = true,
                None => panic!(
                    "{file}: no {} contour of {area:.2} mm² at {bb:?}",
                    if hole { "hole" } else { "outer" }
                ),
            }
        }
    }
}

#[test]
fn real_files_agree_with_the_manifest() {
    let dir = real_patterns_dir();
    let details = manifest_details();
    assert_eq!(details.len(), 10);
    for d in &details {
        let file = d["file"].as_str().expect("file");
        let p = load(&dir.join(file), &LoadOptions::default())
            .unwrap_or_else(|e| panic!("{file}: {e}"));
        let outers = d["outers"].as_u64().expect("outers") as usize;
        let holes = d["holes"].as_u64().expect("holes") as usize;
        let net = d["net_area_mm2"].as_f64().expect("net");
        assert_eq!(p.outers().count(), outers, "{file}: outers");
        assert_eq!(p.holes().count(), holes, "{file}: holes");
        let rel = (p.net_area_mm2() - net).abs() / net;
        assert!(
            rel <= 1e-3,
            "{file}: net area {:.2} vs {net:.2} ({:.3} %)",
            p.net_area_mm2(),
            rel * 100.0
        );
        check_contours(&p, d, file.ends_with(".svg"));
        let open = d["open_chains"].as_array().map_or(0, |a| a.len());
        let ours_open = p
            .issues
            .iter()
            .filter(|i| matches!(i, ContourIssue::Open(_)))
            .count();
        // The manifest lists the LibreCAD chain; for QCAD it counts 20 in its notes.
        let expected_open = if file.starts_with("qcad") { 20 } else { open };
        assert_eq!(ours_open, expected_open, "{file}: open chains");
        // Orientation: outers counter-clockwise, holes clockwise.
        for c in &p.contours {
            assert_eq!(
                c.signed_area_mm2() > 0.0,
                !c.hole,
                "{file}: orientation of {c}"
            );
        }
    }
}

#[test]
fn librecad_open_outline_is_reported_then_closed_on_request() {
    let path = real_patterns_dir().join("librecad_adafruit_mount_plate.dxf");
    let p = load(&path, &LoadOptions::default()).expect("load");
    let open: Vec<_> = p
        .issues
        .iter()
        .filter_map(|i| match i {
            ContourIssue::Open(c) => Some(c),
            _ => None,
        })
        .collect();
    assert_eq!(open.len(), 1);
    assert!(
        (open[0].gap_mm - 1.0).abs() < 1e-6,
        "gap {}",
        open[0].gap_mm
    );
    let ends = [open[0].start, open[0].end];
    assert!(
        ends.iter().any(|e| e.dist(Vec2::new(0.0, 0.0)) < 1e-6)
            && ends.iter().any(|e| e.dist(Vec2::new(0.0, 1.0)) < 1e-6),
        "{ends:?}"
    );
    let msg = p.require_clean().expect_err("open outline").to_string();
    assert!(
        msg.contains("gap 1.0000 mm between (0.000, 1.000) and (0.000, 0.000)")
            || msg.contains("gap 1.0000 mm between (0.000, 0.000) and (0.000, 1.000)"),
        "{msg}"
    );
    assert!(
        msg.contains("--close-gaps"),
        "the message says what to do: {msg}"
    );

    let closed = load(
        &path,
        &LoadOptions {
            close_gaps_mm: 1.0,
            ..LoadOptions::default()
        },
    )
    .expect("load");
    assert!(closed.issues.is_empty(), "{:?}", closed.issues);
    assert_eq!(closed.outers().count(), 1);
    assert_eq!(closed.holes().count(), 13);
    let rel = (closed.net_area_mm2() - 32002.51).abs() / 32002.51;
    assert!(rel < 1e-3, "{}", closed.net_area_mm2());
    // A smaller gap size does not bridge a 1 mm gap.
    let still = load(
        &path,
        &LoadOptions {
            close_gaps_mm: 0.5,
            ..LoadOptions::default()
        },
    )
    .expect("load");
    assert_eq!(still.issues.len(), 1);
}

#[test]
fn annotations_are_ignored_and_counted() {
    let p = load(
        &real_patterns_dir().join("librecad_adafruit_mount_plate.dxf"),
        &LoadOptions::default(),
    )
    .expect("load");
    assert_eq!(p.ignored.get("MTEXT"), Some(&13));
    assert_eq!(p.ignored.values().sum::<usize>(), 18, "{:?}", p.ignored);
}

#[test]
fn svg_dpi_option_rescales_legacy_files() {
    // The old Inkscape file meant 90 user units per inch: read so, its outline is the
    // 254 × 125.73 mm panel of the Fusion 360 file.
    let p = load(
        &real_patterns_dir().join("inkscape-dxfimport_16n-125-top.svg"),
        &LoadOptions {
            svg_dpi: 90.0,
            ..LoadOptions::default()
        },
    )
    .expect("load");
    let outer = p.outers().next().expect("outer");
    let (lo, hi) = outer.bbox();
    assert!(
        (hi.x - lo.x - 254.0).abs() < 0.01 && (hi.y - lo.y - 125.73).abs() < 0.01,
        "{lo:?} {hi:?}"
    );
    assert!((outer.area_mm2() - 31913.26).abs() / 31913.26 < 1e-3);
}

// ---- Every DXF entity against closed forms, in a file written by the dxf crate.

fn write_dxf(
    name: &str,
    units: dxf::enums::Units,
    entities: Vec<dxf::entities::EntityType>,
    blocks: Vec<dxf::Block>,
) -> std::path::PathBuf {
    let mut d = dxf::Drawing::new();
    d.header.version = dxf::enums::AcadVersion::R2010;
    d.header.default_drawing_units = units;
    for b in blocks {
        d.add_block(b);
    }
    for e in entities {
        d.add_entity(dxf::entities::Entity::new(e));
    }
    let path = scratch("dxf").join(format!("{name}.dxf"));
    d.save_file(&path).expect("save dxf");
    path
}

fn pt(x: f64, y: f64) -> dxf::Point {
    dxf::Point::new(x, y, 0.0)
}

fn lw(points: &[(f64, f64, f64)], closed: bool) -> dxf::entities::EntityType {
    let mut pl = dxf::entities::LwPolyline::default();
    for &(x, y, bulge) in points {
        pl.vertices.push(dxf::LwPolylineVertex {
            x,
            y,
            bulge,
            ..Default::default()
        });
    }
    pl.set_is_closed(closed);
    dxf::entities::EntityType::LwPolyline(pl)
}

#[test]
fn dxf_entities_match_closed_forms() {
    use dxf::entities::*;
    let mut entities = Vec::new();
    // 1. A 40 × 20 rectangle of LINEs, with a CIRCLE r=5 hole.
    for (a, b) in [
        ((0.0, 0.0), (40.0, 0.0)),
        ((40.0, 0.0), (40.0, 20.0)),
        ((40.0, 20.0), (0.0, 20.0)),
        ((0.0, 20.0), (0.0, 0.0)),
    ] {
        entities.push(EntityType::Line(Line::new(pt(a.0, a.1), pt(b.0, b.1))));
    }
    entities.push(EntityType::Circle(Circle::new(pt(20.0, 10.0), 5.0)));
    // 2. A stadium: two LINEs and two ARCs, at x = 100.
    entities.push(EntityType::Line(Line::new(pt(100.0, 0.0), pt(130.0, 0.0))));
    entities.push(EntityType::Arc(Arc::new(
        pt(130.0, 10.0),
        10.0,
        -90.0,
        90.0,
    )));
    entities.push(EntityType::Line(Line::new(
        pt(130.0, 20.0),
        pt(100.0, 20.0),
    )));
    entities.push(EntityType::Arc(Arc::new(
        pt(100.0, 10.0),
        10.0,
        90.0,
        270.0,
    )));
    // 3. A full ELLIPSE 30 × 10 (semi-axes), rotated 30°.
    let mut el = Ellipse::default();
    el.center = pt(200.0, 50.0);
    el.major_axis = dxf::Vector::new(30.0 * (PI / 6.0).cos(), 30.0 * (PI / 6.0).sin(), 0.0);
    el.minor_axis_ratio = 1.0 / 3.0;
    el.start_parameter = 0.0;
    el.end_parameter = 2.0 * PI;
    entities.push(EntityType::Ellipse(el));
    // 4. An LWPOLYLINE with bulges: a 20 × 20 square whose right side is a half circle.
    entities.push(lw(
        &[
            (300.0, 0.0, 0.0),
            (320.0, 0.0, 1.0),
            (320.0, 20.0, 0.0),
            (300.0, 20.0, 0.0),
        ],
        true,
    ));
    // 5. A POLYLINE triangle.
    let mut pl = Polyline::default();
    for (x, y) in [(400.0, 0.0), (430.0, 0.0), (400.0, 40.0)] {
        pl.add_vertex(&mut dxf::Drawing::new(), Vertex::new(pt(x, y)));
    }
    pl.set_is_closed(true);
    entities.push(EntityType::Polyline(pl));
    // 6. A closed quadratic SPLINE that is a Bézier "lens" with a LINE across: the
    //    parabola from (500,0) to (540,0) with control (520,40) encloses 2/3·40·20.
    let mut sp = Spline::default();
    sp.degree_of_curve = 2;
    sp.control_points = vec![pt(500.0, 0.0), pt(520.0, 40.0), pt(540.0, 0.0)];
    sp.knot_values = vec![0.0, 0.0, 0.0, 1.0, 1.0, 1.0];
    entities.push(EntityType::Spline(sp));
    entities.push(EntityType::Line(Line::new(pt(540.0, 0.0), pt(500.0, 0.0))));
    // 7. INSERTs of a block holding a 10 × 5 rectangle: plain, mirrored (x scale −2),
    //    and rotated 90° in a 2 × 1 array.
    let mut blk = dxf::Block::default();
    blk.name = "RECT".into();
    blk.base_point = pt(0.0, 0.0);
    blk.entities.push(Entity::new(lw(
        &[
            (0.0, 0.0, 0.0),
            (10.0, 0.0, 0.0),
            (10.0, 5.0, 0.0),
            (0.0, 5.0, 0.0),
        ],
        true,
    )));
    let mut ins = Insert::default();
    ins.name = "RECT".into();
    ins.location = pt(600.0, 0.0);
    entities.push(EntityType::Insert(ins.clone()));
    let mut mirrored = ins.clone();
    mirrored.location = pt(700.0, 0.0);
    mirrored.x_scale_factor = -2.0;
    entities.push(EntityType::Insert(mirrored));
    let mut arr = ins;
    arr.location = pt(800.0, 0.0);
    arr.rotation = 90.0;
    arr.column_count = 2;
    arr.column_spacing = 20.0;
    entities.push(EntityType::Insert(arr));
    // Text is ignored.
    entities.push(EntityType::Text(Text::default()));

    // Written in inches: every length × 25.4.
    let path = write_dxf("entities", dxf::enums::Units::Inches, entities, vec![blk]);
    let p = load(&path, &LoadOptions::default()).expect("load");
    assert!(p.issues.is_empty(), "{:?}", p.issues);
    assert_eq!(p.ignored.get("TEXT"), Some(&1), "{:?}", p.ignored);
    let k = 25.4 * 25.4;
    let find = |x_in: f64| -> Vec<&scenes::pattern::Contour> {
        p.contours
            .iter()
            .filter(|c| (c.bbox().0.x / 25.4 - x_in).abs() < 16.0)
            .collect()
    };
    let close = |got: f64, want: f64, what: &str| {
        assert!((got - want).abs() / want < 2e-4, "{what}: {got} vs {want}");
    };
    let rect = find(0.0);
    assert_eq!(rect.len(), 2);
    close(
        rect.iter().map(|c| c.signed_area_mm2()).sum::<f64>(),
        (800.0 - 25.0 * PI) * k,
        "rectangle with hole",
    );
    close(
        find(100.0)[0].area_mm2(),
        (600.0 + 100.0 * PI) * k,
        "stadium",
    );
    let ell = p
        .contours
        .iter()
        .find(|c| (c.bbox().0.x / 25.4 - 174.0).abs() < 3.0)
        .expect("ellipse");
    close(ell.area_mm2(), PI * 30.0 * 10.0 * k, "ellipse");
    close(
        find(300.0)[0].area_mm2(),
        (400.0 + 50.0 * PI) * k,
        "bulged polyline",
    );
    close(find(400.0)[0].area_mm2(), 600.0 * k, "polyline");
    close(
        find(500.0)[0].area_mm2(),
        2.0 / 3.0 * 40.0 * 20.0 * k,
        "spline lens",
    );
    let plain = find(600.0);
    assert_eq!(plain.len(), 1);
    close(plain[0].area_mm2(), 50.0 * k, "insert");
    let (lo, hi) = find(680.0)[0].bbox();
    // Mirrored and doubled in x: spans x = 680..700 in, area 100 in².
    assert!(
        (lo.x / 25.4 - 680.0).abs() < 1e-6 && (hi.x / 25.4 - 700.0).abs() < 1e-6,
        "{lo:?} {hi:?}"
    );
    close(find(680.0)[0].area_mm2(), 100.0 * k, "mirrored insert");
    // Rotated 90°: the array's second copy steps along the rotated x axis (i.e. +y).
    let rotated: Vec<_> = p
        .contours
        .iter()
        .filter(|c| (c.bbox().0.x / 25.4 - 795.0).abs() < 1.0)
        .collect();
    assert_eq!(rotated.len(), 2, "array copies");
    let ys: Vec<f64> = rotated.iter().map(|c| c.bbox().0.y / 25.4).collect();
    assert!(
        ys.iter().any(|y| y.abs() < 1e-6) && ys.iter().any(|y| (y - 20.0).abs() < 1e-6),
        "{ys:?}"
    );
    for c in &p.contours {
        assert_eq!(c.signed_area_mm2() > 0.0, !c.hole);
    }
}

// ---- SVG: every path command, transforms, viewBox and units.

fn write(name: &str, text: &str) -> std::path::PathBuf {
    let path = scratch("svg").join(name);
    std::fs::write(&path, text).expect("write");
    path
}

#[test]
fn svg_commands_transforms_and_units_match_closed_forms() {
    // viewBox 0 0 100 100 on a 200 mm square page: 1 user unit = 2 mm.
    let svg = r#"<svg xmlns="http://www.w3.org/2000/svg" width="200mm" height="200mm" viewBox="0 0 100 100">
      <path d="M 10 10 H 30 V 20 h -20 z"/>
      <path d="m 40 10 l 10 0 l 0 10 L 40 20 Z"/>
      <circle cx="80" cy="20" r="5"/>
      <ellipse cx="20" cy="50" rx="8" ry="4"/>
      <rect x="40" y="40" width="10" height="6" transform="rotate(30 45 43)"/>
      <g transform="translate(60 40) scale(2 1)"><rect width="5" height="5"/></g>
      <path d="M 10 70 C 10 70 30 70 30 70 S 30 90 30 90 Q 20 90 10 90 T 10 70 Z"/>
      <path d="M 50 70 A 5 5 0 0 1 60 70 A 5 5 0 0 1 50 70 Z"/>
      <polygon points="70,70 90,70 80,90"/>
      <text x="5" y="5">label</text>
    </svg>"#;
    let p = load(&write("all.svg", svg), &LoadOptions::default()).expect("load");
    assert!(p.issues.is_empty(), "{:?}", p.issues);
    assert_eq!(p.ignored.get("text"), Some(&1));
    let k = 4.0; // mm² per user unit²
    let at = |x: f64, y: f64| -> f64 {
        // The contour whose bbox contains the user-space point (y flipped, × 2 mm).
        let q = Vec2::new(2.0 * x, -2.0 * y);
        p.contours
            .iter()
            .find(|c| {
                let (lo, hi) = c.bbox();
                q.x >= lo.x && q.x <= hi.x && q.y >= lo.y && q.y <= hi.y
            })
            .unwrap_or_else(|| panic!("no contour at ({x}, {y})"))
            .area_mm2()
    };
    let close = |got: f64, want: f64, what: &str| {
        assert!((got - want).abs() / want < 5e-4, "{what}: {got} vs {want}")
    };
    close(at(20.0, 15.0), 200.0 * k, "H V h z");
    close(at(45.0, 15.0), 100.0 * k, "relative m l Z");
    close(at(80.0, 20.0), PI * 25.0 * k, "circle");
    close(at(20.0, 50.0), PI * 32.0 * k, "ellipse");
    close(at(45.0, 43.0), 60.0 * k, "rotated rect");
    close(at(65.0, 42.0), 50.0 * k, "translate+scale group");
    // C and S and Q run straight along three sides of a 20 × 20 square; T reflects Q's
    // control to (0, 90), so the last side bulges out: a parabolic segment of 2/3 of the
    // triangle (10,90) (0,90) (10,70), i.e. 2/3 · 100.
    close(at(20.0, 80.0), (400.0 + 200.0 / 3.0) * k, "C S Q T");
    close(at(55.0, 70.0), PI * 25.0 * k, "two arcs");
    close(at(80.0, 75.0), 200.0 * k, "polygon");
    assert_eq!(p.contours.len(), 9);
}

#[test]
fn svg_units_in_inches_and_pixels() {
    let svg = r#"<svg xmlns="http://www.w3.org/2000/svg" width="2in" height="1in" viewBox="0 0 2 1"><rect width="2" height="1"/></svg>"#;
    let p = load(&write("inch.svg", svg), &LoadOptions::default()).expect("load");
    assert!(
        (p.net_area_mm2() - 2.0 * 25.4 * 25.4).abs() < 0.01,
        "{}",
        p.net_area_mm2()
    );
    let svg = r#"<svg xmlns="http://www.w3.org/2000/svg" width="96" height="96"><rect width="96" height="96"/></svg>"#;
    let p = load(&write("px.svg", svg), &LoadOptions::default()).expect("load");
    assert!(
        (p.net_area_mm2() - 25.4 * 25.4).abs() < 0.01,
        "{}",
        p.net_area_mm2()
    );
}

// ---- Rejections, each saying where.

#[test]
fn open_contour_says_where_and_how_big_the_gap_is() {
    use dxf::entities::*;
    let e = vec![
        EntityType::Line(Line::new(pt(0.0, 0.0), pt(10.0, 0.0))),
        EntityType::Line(Line::new(pt(10.0, 0.0), pt(10.0, 10.0))),
        EntityType::Line(Line::new(pt(10.0, 10.0), pt(0.0, 10.0))),
        EntityType::Line(Line::new(pt(0.0, 10.0), pt(0.0, 0.3))),
    ];
    let p = load(
        &write_dxf("open", dxf::enums::Units::Millimeters, e, vec![]),
        &LoadOptions::default(),
    )
    .expect("load");
    let msg = p.require_clean().expect_err("open").to_string();
    assert!(
        msg.contains("open.dxf") && msg.contains("gap 0.3000 mm") && msg.contains("(0.000, 0.300)"),
        "{msg}"
    );
    let fixed = load(
        &write_dxf(
            "open2",
            dxf::enums::Units::Millimeters,
            vec![
                EntityType::Line(Line::new(pt(0.0, 0.0), pt(10.0, 0.0))),
                EntityType::Line(Line::new(pt(10.0, 0.0), pt(10.0, 10.0))),
                EntityType::Line(Line::new(pt(10.0, 10.0), pt(0.0, 10.0))),
                EntityType::Line(Line::new(pt(0.0, 10.0), pt(0.0, 0.3))),
            ],
            vec![],
        ),
        &LoadOptions {
            close_gaps_mm: 0.5,
            ..LoadOptions::default()
        },
    )
    .expect("load");
    fixed.require_clean().expect("closed");
    assert!((fixed.net_area_mm2() - 100.0).abs() < 1e-9);
}

#[test]
fn self_intersection_says_where() {
    let json = r#"{"format": "honeycut-pattern", "version": 1, "contours": [{"points": [[0,0],[10,10],[10,0],[0,10]]}]}"#;
    let p = load(&write("bowtie.json", json), &LoadOptions::default()).expect("load");
    let msg = p
        .require_clean()
        .expect_err("self-intersection")
        .to_string();
    assert!(msg.contains("crosses itself at (5.000, 5.000)"), "{msg}");
}

#[test]
fn zero_area_contour_says_where() {
    let json = r#"{"format": "honeycut-pattern", "version": 1, "contours": [{"points": [[3,4],[10,4],[20,4]]}]}"#;
    let p = load(&write("flat.json", json), &LoadOptions::default()).expect("load");
    let msg = p.require_clean().expect_err("zero area").to_string();
    assert!(msg.contains("(3.000, 4.000) encloses no area"), "{msg}");
}

#[test]
fn no_closed_contour() {
    let p = load(
        &write_dxf("empty", dxf::enums::Units::Millimeters, vec![], vec![]),
        &LoadOptions::default(),
    )
    .expect("load");
    let msg = p.require_clean().expect_err("empty").to_string();
    assert!(msg.contains("empty.dxf: no closed contour"), "{msg}");
}

#[test]
fn broken_files_are_refused_with_the_file_named() {
    let cases: Vec<(&str, &str, &str)> = vec![
        (
            "broken.dxf",
            "0\nSECTION\n2\nENTITIES\n0\nLINE\n10\nnot-a-number\n",
            "broken.dxf: not a readable DXF file",
        ),
        (
            "broken.svg",
            "<svg><path d=",
            "broken.svg: not a readable SVG file",
        ),
        (
            "broken.json",
            "{\"format\": \"honeycut-pattern\", \"version\": 1, \"contours\": [",
            "broken.json: line 1, column",
        ),
        (
            "version.json",
            r#"{"format": "honeycut-pattern", "version": 2, "contours": []}"#,
            "version: 2 is not known",
        ),
        (
            "point.json",
            r#"{"format": "honeycut-pattern", "version": 1, "contours": [{"points": [[0,0],[1],[2,2]]}]}"#,
            "contours[0].points[1]: has 1 numbers",
        ),
        (
            "units.json",
            r#"{"format": "honeycut-pattern", "version": 1, "units": "furlong", "contours": []}"#,
            "units: \"furlong\" is not a unit",
        ),
        ("shape.stl", "solid", "unknown pattern type \"stl\""),
    ];
    for (name, text, want) in cases {
        let err = load(&write(name, text), &LoadOptions::default()).expect_err(name);
        assert!(err.to_string().contains(want), "{name}: {err}");
    }
    let err =
        load(Path::new("/nonexistent/part.dxf"), &LoadOptions::default()).expect_err("missing");
    assert!(
        matches!(err, PatternError::Read { .. })
            && err.to_string().contains("/nonexistent/part.dxf")
    );
}

#[test]
fn insert_of_a_missing_block_names_the_insert() {
    use dxf::entities::*;
    let mut ins = Insert::default();
    ins.name = "NOPE".into();
    let path = write_dxf(
        "missing_block",
        dxf::enums::Units::Millimeters,
        vec![EntityType::Insert(ins)],
        vec![],
    );
    let err = load(&path, &LoadOptions::default()).expect_err("missing block");
    assert!(
        err.to_string().contains("INSERT") && err.to_string().contains("\"NOPE\""),
        "{err}"
    );
}

#[test]
fn bundled_shapes_are_the_papers_seven() {
    let names: Vec<_> = scenes::shapes::names().collect();
    assert_eq!(names.len(), 7);
    let mut total = 0.0;
    let mut fastener_holes = 0;
    for n in names {
        let p = scenes::shapes::builtin(n).expect("bundled shape");
        p.require_clean().expect("clean");
        assert_eq!(p.outers().count(), 1, "{n}");
        total += p.net_area_mm2();
        // Ø40 mm fastener holes: area π·20².
        fastener_holes += p
            .holes()
            .filter(|h| (h.area_mm2() - PI * 400.0).abs() < 1.0)
            .count();
    }
    let mean = total / 7.0;
    assert!((mean - 0.17e6).abs() < 0.01e6, "mean area {mean}");
    assert!(fastener_holes >= 14, "{fastener_holes}");
    assert!(scenes::shapes::builtin("nope").is_err());
}

/// Some exporters (ODA-based ones among them) write every entity twice. A real file with
/// each of its entities written twice gives the same contours as the file itself, and
/// says how many pieces it dropped; `inspect` says so too.
#[test]
fn a_file_with_every_entity_written_twice_gives_the_same_contours() {
    let src = real_patterns_dir().join("freecad_spotistation_edge-cuts.dxf");
    let once = load(&src, &LoadOptions::default()).expect("load");
    assert_eq!(once.duplicates_dropped, 0);
    let mut d = dxf::Drawing::load_file(&src).expect("read with the dxf crate");
    let entities: Vec<dxf::entities::Entity> = d.entities().cloned().collect();
    for e in &entities {
        d.add_entity(e.clone());
    }
    let twice_path = scratch("twice").join("edge-cuts-twice.dxf");
    d.save_file(&twice_path).expect("write");
    let twice = load(&twice_path, &LoadOptions::default()).expect("load twice");
    assert_eq!(twice.duplicates_dropped, entities.len());
    assert_eq!(twice.contours.len(), once.contours.len());
    assert!(twice.issues.is_empty(), "{:?}", twice.issues);
    assert!((twice.net_area_mm2() - once.net_area_mm2()).abs() < 1e-6);
    let (code, out, _) = crate::util::honeycut(&["inspect", &twice_path.to_string_lossy()]);
    assert_eq!(code, 0);
    assert!(
        out.contains(&format!(
            "{} exact duplicate piece(s) dropped",
            entities.len()
        )),
        "{out}"
    );
}

/// A drawing whose unit header is wrong (a 254 mm panel whose `$INSUNITS` says metres)
/// is read as what it says, warned as larger than any machine's travel with the way out,
/// and read right with the units given.
#[test]
fn a_wrong_unit_header_is_warned_and_overridden() {
    let src = real_patterns_dir().join("fusion360_16n-134-top.dxf");
    let mut d = dxf::Drawing::load_file(&src).expect("read with the dxf crate");
    d.header.version = dxf::enums::AcadVersion::R2010; // R14 files carry no $INSUNITS
    d.header.default_drawing_units = dxf::enums::Units::Meters;
    let path = scratch("units").join("panel-in-metres.dxf");
    d.save_file(&path).expect("write");
    let wrong = load(&path, &LoadOptions::default()).expect("load");
    let (lo, hi) = wrong.bbox().expect("bbox");
    assert!((hi.x - lo.x - 254_000.0).abs() < 1.0, "{}", hi.x - lo.x);
    assert_eq!(wrong.warnings.len(), 1, "{:?}", wrong.warnings);
    assert!(
        wrong.warnings[0].contains("--units mm"),
        "{}",
        wrong.warnings[0]
    );
    let right = load(
        &path,
        &LoadOptions {
            units: Some("mm".into()),
            ..LoadOptions::default()
        },
    )
    .expect("load in mm");
    let (lo, hi) = right.bbox().expect("bbox");
    assert!((hi.x - lo.x - 254.0).abs() < 1e-6 && right.warnings.is_empty());
    let (code, out, _) = crate::util::honeycut(&["inspect", &path.to_string_lossy()]);
    assert_eq!(code, 0);
    assert!(
        out.contains("warning: the drawing is 254000 × 125730 mm"),
        "{out}"
    );
    let (code, _, err) =
        crate::util::honeycut(&["inspect", &path.to_string_lossy(), "--units", "furlong"]);
    assert!(code != 0 && err.contains("--units \"furlong\""), "{err}");
}
