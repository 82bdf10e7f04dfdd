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
    for cmd in [
        "generate", "inspect", "render", "plan", "simulate", "shapes", "demo",
    ] {
        let (code, out, _) = honeycut(&[cmd, "--help"]);
        assert_eq!(code, 0);
        assert!(out.contains("Usage"), "{cmd}: {out}");
    }
    let (code, out, _) = honeycut(&["shapes", "--json"]);
    assert_eq!(code, 0);
    let v: Value = serde_json::from_str(&out).expect("json");
    assert_eq!(v.as_array().expect("list").len(), 7);
}

#[test]
fn plan_writes_plan_gcode_and_pictures() {
    let dir = scratch("cliplan");
    let b = dir.join("b.json");
    let b = b.to_str().expect("utf8");
    let (code, _, err) = honeycut(&[
        "generate", "--preset", "regular", "--seed", "1", "--size", "400x300", "-o", b,
    ]);
    assert_eq!(code, 0, "{err}");
    let plan = dir.join("p.json");
    let nc = dir.join("p.nc");
    let png = dir.join("p.png");
    let args = [
        "plan",
        "--block",
        b,
        "--pattern",
        "builtin:window_frame",
        "--no-rotate",
        "--allow-problems",
        "--json",
        "-o",
        plan.to_str().expect("utf8"),
        "--gcode",
        nc.to_str().expect("utf8"),
        "--picture",
        png.to_str().expect("utf8"),
    ];
    // The bundled frame (560 × 360 mm) does not fit a 400 × 300 mm block: a clear error.
    let (code, _, err) = honeycut(&args);
    assert_ne!(code, 0);
    assert!(
        err.contains("does not fit") && err.contains("560.0 × 360.0 mm"),
        "{err}"
    );
    // A smaller part from a JSON pattern file.
    let part = dir.join("part.json");
    std::fs::write(&part, r#"{"format": "honeycut-pattern", "version": 1, "contours": [{"points": [[0,0],[120,0],[120,80],[0,80]]}, {"points": [[40,40,1],[80,40,1]]}]}"#).expect("write");
    let mut args = args.to_vec();
    args[4] = part.to_str().expect("utf8");
    let (code, out, err) = honeycut(&args);
    assert_eq!(code, 0, "{err}");
    let v: Value = serde_json::from_str(&out).expect("plan --json");
    assert!(v["cuts"].as_u64().expect("cuts") > 20);
    assert!(std::fs::read_to_string(&nc)
        .expect("nc")
        .contains("G21 G90 G17"));
    assert!(std::fs::metadata(&png).expect("png").len() > 1000);
    let (code, out, err) = honeycut(&[
        "simulate",
        "--gcode",
        nc.to_str().expect("utf8"),
        "--plan",
        plan.to_str().expect("utf8"),
        "--json",
    ]);
    assert_eq!(code, 0, "{err}");
    let sim: Value = serde_json::from_str(&out).expect("simulate --json");
    assert_eq!(sim["plunges"], v["cuts"]);
    assert!(sim["worst_plunge_error_mm"].as_f64().expect("error") <= 1e-3);
    assert!(sim["cycle_time_s"].as_f64().expect("time") > 0.0);
    assert!(
        (sim["cycle_time_s"].as_f64().expect("time")
            - v["cycle_time_s"].as_f64().expect("estimate"))
        .abs()
            < 1e-6
    );
    let broken = dir.join("arc.nc");
    std::fs::write(&broken, "G21 G90\nG1 X10 F100\nG2 X20 Y10 I5 J0\n").expect("write");
    let (code, _, err) = honeycut(&["simulate", "--gcode", broken.to_str().expect("utf8")]);
    assert_ne!(code, 0);
    assert!(err.contains("arc.nc: line 3: G2 is not supported"), "{err}");
    let (code, out, err) = honeycut(&["inspect", plan.to_str().expect("utf8"), "--json"]);
    assert_eq!(code, 0, "{err}");
    let i: Value = serde_json::from_str(&out).expect("inspect plan --json");
    assert_eq!(i["cuts"], v["cuts"]);
    let svg = dir.join("r.svg");
    let (code, _, err) = honeycut(&[
        "render",
        "--block",
        b,
        "--plan",
        plan.to_str().expect("utf8"),
        "-o",
        svg.to_str().expect("utf8"),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(std::fs::read_to_string(&svg)
        .expect("svg")
        .contains("knife footprint"));
    // Without --allow-problems, remaining problem points make the command fail (the hole
    // cuts double walls here), saying so.
    let (code, _, err) = honeycut(&[
        "plan",
        "--block",
        b,
        "--pattern",
        part.to_str().expect("utf8"),
        "--no-rotate",
    ]);
    if v["problems"].as_array().is_some_and(|p| !p.is_empty()) {
        assert_ne!(code, 0);
        assert!(
            err.contains("problem point(s) remain") && err.contains("--allow-problems"),
            "{err}"
        );
    } else {
        assert_eq!(code, 0, "{err}");
    }
}

#[test]
fn plan_settings_print_parse_and_refuse_bad_values() {
    let dir = scratch("clisettings");
    let (code, out, _) = honeycut(&["plan", "--block", "x", "--pattern", "y", "--print-settings"]);
    assert_eq!(code, 0);
    assert!(
        out.contains("knife_width_mm = 5.0") && out.contains("[machine]"),
        "{out}"
    );
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[cut]\nknife_widht_mm = 4.0\n").expect("write");
    let (code, _, err) = honeycut(&[
        "plan",
        "--block",
        "x",
        "--pattern",
        "y",
        "--settings",
        bad.to_str().expect("utf8"),
    ]);
    assert_ne!(code, 0);
    assert!(
        err.contains("bad.toml") && err.contains("knife_widht_mm"),
        "{err}"
    );
    let (code, _, err) = honeycut(&[
        "plan",
        "--block",
        "x",
        "--pattern",
        "y",
        "--max-deviation=-2",
    ]);
    assert_ne!(code, 0);
    assert!(err.contains("cut.max_deviation_mm"), "{err}");
}
