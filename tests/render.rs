//! Pictures: the SVG carries every layer, the PNG is a real image of it.

use crate::util::scratch;
use scenes::generate::{generate, Preset};

#[test]
fn block_and_pattern_picture_has_every_layer() {
    let g = generate(&Preset::Typical.params(), 200.0, 150.0, 3).expect("generate");
    let p = scenes::shapes::builtin("flange")
        .expect("shape")
        .transformed(|q| q * 0.2 + scenes::Vec2::new(100.0, 75.0));
    let mut pic = render::Picture::new("test");
    pic.block(&g.block).pattern(&p);
    let svg = pic.to_svg(2.0).expect("svg");
    for layer in [
        "double wall (bond line)",
        "single wall",
        "clean straight edge",
        "part hole",
        render::palette::DOUBLE_WALL,
    ] {
        assert!(svg.contains(layer), "missing {layer}");
    }
    // Every wall is drawn: one subpath per wall.
    let subpaths = svg.matches('M').count();
    assert!(
        subpaths >= g.block.walls.len(),
        "{subpaths} subpaths for {} walls",
        g.block.walls.len()
    );
    let dir = scratch("render");
    let png = dir.join("pic.png");
    pic.save(&png, 2.0).expect("png");
    let bytes = std::fs::read(&png).expect("read png");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    // Width and height from the IHDR chunk: the 200 mm block at 2 px/mm plus margins and legend.
    let w = u32::from_be_bytes([bytes[16], bytes[17], bytes[18], bytes[19]]);
    assert!(w > 400 && w < 1000, "width {w}");
}

#[test]
fn empty_picture_is_an_error() {
    assert!(render::Picture::new("nothing").to_svg(1.0).is_err());
}
