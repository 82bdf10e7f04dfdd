//! Every rejection of the block loader, each with a malformed file that names the element.

use crate::util::scratch;
use scenes::{Block, BlockError};
use serde_json::{json, Value};

/// A small valid block: a triangle of walls inside a square outline.
fn valid() -> Value {
    json!({
        "format": "honeycut-block", "version": 1, "material": "aluminium",
        "cell_mm": 10.0, "foil_mm": 0.1, "height_mm": 40.0, "ribbon_deg": 0.0,
        "nodes": [[5.0, 5.0], [15.0, 5.0], [10.0, 15.0], [10.0, 2.0]],
        "walls": [
            {"a": 0, "b": 1, "double": true, "points": [[5.0, 5.0], [15.0, 5.0]], "thickness_mm": 0.2},
            {"a": 1, "b": 2, "double": false, "points": [[15.0, 5.0], [12.0, 11.0], [10.0, 15.0]], "thickness_mm": 0.1},
            {"a": 2, "b": 0, "double": false, "points": [[10.0, 15.0], [5.0, 5.0]], "thickness_mm": 0.1}
        ],
        "outline": [[0.0, 0.0], [20.0, 0.0], [20.0, 20.0], [0.0, 20.0]],
        "clean_edges": [0]
    })
}

fn load_text(name: &str, text: &str) -> Result<Block, BlockError> {
    let dir = scratch("block");
    let path = dir.join(format!("{name}.json"));
    std::fs::write(&path, text).expect("write");
    Block::load(&path)
}

/// Loads the mutated block and returns the error text, which must name the file.
fn rejected(name: &str, edit: impl FnOnce(&mut Value)) -> String {
    let mut v = valid();
    edit(&mut v);
    let err = load_text(name, &v.to_string()).expect_err("the malformed block must be rejected");
    let msg = err.to_string();
    assert!(
        msg.contains(&format!("{name}.json")),
        "the message must name the file: {msg}"
    );
    msg
}

#[test]
fn the_valid_block_loads() {
    let b = load_text("valid", &valid().to_string()).expect("valid block loads");
    assert_eq!(b.walls.len(), 3);
}

#[test]
fn dangling_node_index() {
    let m = rejected("dangling", |v| v["walls"][1]["b"] = json!(9));
    assert!(m.contains("walls[1].b = 9 names no node"), "{m}");
}

#[test]
fn nan_coordinates() {
    // NaN is not JSON: the parser names the line and column.
    let text = valid().to_string().replacen("[5.0,5.0]", "[NaN,5.0]", 1);
    let m = load_text("nan", &text).expect_err("NaN").to_string();
    assert!(m.contains("line 1, column") && m.contains("NaN"), "{m}");
}

#[test]
fn infinite_coordinates() {
    let text = valid().to_string().replacen("[15.0,5.0]", "[1e999,5.0]", 1);
    let m = load_text("inf", &text).expect_err("inf").to_string();
    assert!(
        m.contains("line 1, column") && m.contains("out of range"),
        "{m}"
    );
}

#[test]
fn infinite_coordinates_built_in_code() {
    let mut b: Block = serde_json::from_value(valid()).expect("parse");
    b.nodes[2].x = f64::INFINITY;
    let p = b.problems();
    assert_eq!(
        p[0].to_string(),
        "nodes[2] has a NaN or infinite coordinate"
    );
}

#[test]
fn zero_length_wall() {
    let m = rejected("zero", |v| {
        v["walls"][2] = json!({"a": 2, "b": 2, "double": false, "points": [[10.0, 15.0], [10.0, 15.0]], "thickness_mm": 0.1});
    });
    assert!(m.contains("walls[2] has zero length"), "{m}");
}

#[test]
fn self_crossing_wall() {
    let m = rejected("selfcross", |v| {
        v["walls"][1]["points"] = json!([
            [15.0, 5.0],
            [17.0, 12.0],
            [12.0, 8.0],
            [16.0, 8.0],
            [10.0, 15.0]
        ]);
    });
    assert!(m.contains("walls[1] crosses itself"), "{m}");
}

#[test]
fn walls_crossing_each_other() {
    let m = rejected("cross", |v| {
        v["nodes"] = json!([
            [5.0, 5.0],
            [15.0, 5.0],
            [10.0, 15.0],
            [10.0, 2.0],
            [10.0, 8.0]
        ]);
        v["walls"].as_array_mut().expect("walls").push(json!({"a": 3, "b": 4, "double": false, "points": [[10.0, 2.0], [10.0, 8.0]], "thickness_mm": 0.1}));
    });
    assert!(
        m.contains("walls[0] and walls[3] cross at (10.000, 5.000)"),
        "{m}"
    );
}

#[test]
fn node_outside_outline() {
    let m = rejected("outside", |v| v["nodes"][3] = json!([25.0, 2.0]));
    assert!(
        m.contains("nodes[3] at (25.000, 2.000) lies outside the block outline"),
        "{m}"
    );
}

#[test]
fn duplicate_nodes() {
    let m = rejected("dup", |v| v["nodes"][3] = json!([15.0, 5.0]));
    assert!(
        m.contains("nodes[3] and nodes[1] are the same point"),
        "{m}"
    );
}

#[test]
fn unknown_version() {
    let m = rejected("version", |v| v["version"] = json!(7));
    assert!(m.contains("version 7 is not known"), "{m}");
}

#[test]
fn unknown_format() {
    let m = rejected("format", |v| v["format"] = json!("something-else"));
    assert!(m.contains("not a honeycut block file"), "{m}");
}

#[test]
fn wall_end_away_from_its_node() {
    let m = rejected("endgap", |v| {
        v["walls"][0]["points"][1] = json!([14.0, 5.0])
    });
    assert!(
        m.contains("walls[0] end b is 1.0000 mm from its node nodes[1]"),
        "{m}"
    );
}

#[test]
fn non_positive_thickness() {
    let m = rejected("thick", |v| v["walls"][0]["thickness_mm"] = json!(0.0));
    assert!(m.contains("walls[0].thickness_mm is 0"), "{m}");
}

#[test]
fn wall_with_one_point() {
    let m = rejected("onepoint", |v| {
        v["walls"][0]["points"] = json!([[5.0, 5.0]])
    });
    assert!(m.contains("walls[0] has 1 point(s)"), "{m}");
}

#[test]
fn outline_too_small_and_self_crossing() {
    let m = rejected("tiny", |v| v["outline"] = json!([[0.0, 0.0], [20.0, 0.0]]));
    assert!(m.contains("the outline has 2 point(s)"), "{m}");
    let m = rejected("bowtie", |v| {
        v["outline"] = json!([[0.0, 0.0], [20.0, 20.0], [20.0, 0.0], [0.0, 20.0]])
    });
    assert!(
        m.contains("the outline crosses itself at (10.000, 10.000)"),
        "{m}"
    );
}

#[test]
fn clean_edge_out_of_range() {
    let m = rejected("edge", |v| v["clean_edges"] = json!([4]));
    assert!(m.contains("clean_edges names edge 4"), "{m}");
}

#[test]
fn bad_scalar() {
    let m = rejected("scalar", |v| v["cell_mm"] = json!(-3.0));
    assert!(m.contains("cell_mm is -3"), "{m}");
}

#[test]
fn missing_field_and_wrong_type_name_the_line() {
    let mut v = valid();
    v.as_object_mut().expect("object").remove("walls");
    let m = load_text("missing", &serde_json::to_string_pretty(&v).expect("json"))
        .expect_err("missing")
        .to_string();
    assert!(m.contains("missing field `walls`"), "{m}");
    let text = serde_json::to_string_pretty(&valid())
        .expect("json")
        .replacen("\"double\": true", "\"double\": \"yes\"", 1);
    let m = load_text("wrongtype", &text).expect_err("type").to_string();
    assert!(
        m.contains("line ") && m.contains("expected a boolean"),
        "{m}"
    );
}

#[test]
fn unreadable_file() {
    let err = Block::load(std::path::Path::new("/nonexistent/block.json")).expect_err("no file");
    assert!(
        err.to_string()
            .starts_with("/nonexistent/block.json: cannot read"),
        "{err}"
    );
}

#[test]
fn not_json_at_all() {
    let m = load_text("garbage", "\u{0}\u{1}binary")
        .expect_err("garbage")
        .to_string();
    assert!(m.contains("line 1, column 1"), "{m}");
}
