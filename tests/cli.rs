//! The binary: every command, JSON output, and clear errors on bad input.

use crate::util::{honeycut, real_patterns_dir, scratch};
use serde_json::Value;

#[test]
fn generate_inspect_render_round() {
    let dir = scratch("cli");
    let block = dir.join("b.json");
    let b = block.to_str().expect("utf8");
    let (code, out, err) = honeycut(&[
        "generate", "--preset", "typical", "--seed", "7", "--size", "300x200", "-o", b, "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(&out).expect("generate --json");
    assert!(v["stats"]["cells"].as_u64().expect("cells") > 150);
    // Same seed, same bytes.
    let first = std::fs::read(&block).expect("read");
    let (code, _, _) = honeycut(&[
        "generate", "--preset", "typical", "--seed", "7", "--size", "300x200", "-o", b,
    ]);
    assert_eq!(code, 0);
    assert_eq!(first, std::fs::read(&block).expect("read"));

    let (code, out, err) = honeycut(&["inspect", b, "--json"]);
    assert_eq!(code, 0, "{err}");
    let s: Value = serde_json::from_str(&out).expect("inspect --json");
    assert_eq!(s["cells"], v["stats"]["cells"]);
    let (code, out, _) = honeycut(&["inspect", b]);
    assert_eq!(code, 0);
    assert!(
        out.contains("cell area") && out.contains("cell angle"),
        "{out}"
    );

    let svg = dir.join("b.svg");
    let png = dir.join("b.png");
    let (code, _, err) = honeycut(&[
        "render",
        "--block",
        b,
        "--pattern",
        "builtin:flange",
        "--rotate",
        "15",
        "-o",
        svg.to_str().expect("utf8"),
        "-o",
        png.to_str().expect("utf8"),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(std::fs::read_to_string(&svg)
        .expect("svg")
        .contains("part outer contour"));
    assert!(std::fs::metadata(&png).expect("png").len() > 10_000);
}

#[test]
fn inspect_a_real_pattern_as_json() {
    let f = real_patterns_dir().join("fusion360_16n-134-top.dxf");
    let (code, out, err) = honeycut(&["inspect", f.to_str().expect("utf8"), "--json"]);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(&out).expect("json");
    assert_eq!(v["outers"], 1);
    assert_eq!(v["holes"], 24);
}

#[test]
fn inspect_reports_an_open_contour_and_closes_it_on_request() {
    let f = real_patterns_dir().join("librecad_adafruit_mount_plate.dxf");
    let f = f.to_str().expect("utf8");
    let (code, out, _) = honeycut(&["inspect", f]);
    assert_eq!(code, 0);
    assert!(
        out.contains("problem: open contour") && out.contains("gap 1.0000 mm"),
        "{out}"
    );
    let (code, out, _) = honeycut(&["inspect", f, "--close-gaps", "1", "--json"]);
    assert_eq!(code, 0);
    let v: Value = serde_json::from_str(&out).expect("json");
    assert_eq!(v["outers"], 1);
    assert_eq!(v["holes"], 13);
}

#[test]
fn bad_input_fails_with_a_message_and_no_panic() {
    let dir = scratch("clibad");
    let garbage = dir.join("garbage.json");
    std::fs::write(
        &garbage,
        "{\"format\": \"honeycut-block\", \"version\": 1, \"nodes\": [[1, 2]]}",
    )
    .expect("write");
    let out = dir.join("x.json");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec![
                "generate",
                "--size",
                "100",
                "-o",
                out.to_str().expect("utf8"),
            ],
            "WIDTHxHEIGHT",
        ),
        (
            vec![
                "generate",
                "--preset",
                "weird",
                "-o",
                out.to_str().expect("utf8"),
            ],
            "unknown preset",
        ),
        (
            vec![
                "generate",
                "--size",
                "5x5",
                "-o",
                out.to_str().expect("utf8"),
            ],
            "at least two cells",
        ),
        (
            vec!["generate", "-o", "/nonexistent/dir/b.json"],
            "/nonexistent/dir/b.json: cannot write",
        ),
        (
            vec!["inspect", "/nonexistent/part.dxf"],
            "/nonexistent/part.dxf: cannot read",
        ),
        (
            vec!["inspect", garbage.to_str().expect("utf8")],
            "missing field",
        ),
        (vec!["inspect", "builtin:nope"], "no bundled shape"),
        (
            vec!["render", "-o", out.to_str().expect("utf8")],
            "nothing to draw",
        ),
        (
            vec!["render", "--pattern", "builtin:flange", "-o", "x.gif"],
            "unknown picture type",
        ),
        (
            vec![
                "render",
                "--pattern",
                "builtin:flange",
                "--at",
                "1;2",
                "-o",
                "x.svg",
            ],
            "X,Y",
        ),
    ];
    for (args, want) in cases {
        let (code, _, err) = honeycut(&args);
        assert_ne!(code, 0, "{args:?} should fail");
        assert!(
            err.contains(want),
            "{args:?}: stderr {err:?} lacks {want:?}"
        );
        assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    }
}

#[test]
fn help_on_every_command() {
    for cmd in ["generate", "inspect", "render", "shapes", "demo"] {
        let (code, out, _) = honeycut(&[cmd, "--help"]);
        assert_eq!(code, 0);
        assert!(out.contains("Usage"), "{cmd}: {out}");
    }
    let (code, out, _) = honeycut(&["shapes", "--json"]);
    assert_eq!(code, 0);
    let v: Value = serde_json::from_str(&out).expect("json");
    assert_eq!(v.as_array().expect("list").len(), 7);
}
