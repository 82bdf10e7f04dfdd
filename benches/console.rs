//! The console's drawing of a full block: a 1 m × 0.8 m generated block (about 10,000
//! walls) with a plan of the default part on it, the window 1600 × 1000.
//!
//! - `console_frame_full_block`: one whole frame — the UI pass, the view's meshes, egui's
//!   tessellation, wgpu's render on the machine's adapter (lavapipe, software Vulkan,
//!   where there is no GPU) and the read-back of the image (which a window does not pay);
//! - `console_ui_pass_full_block`: the CPU side of a frame: the UI pass with the view's
//!   meshes and egui's tessellation, no rendering;
//! - `console_view_mesh_full_block`: the walls alone as one mesh.
//!
//! Run: `cargo bench --bench console`.

use console::session::LoadedBlock;
use console::{Console, ConsoleOptions};
use criterion::{criterion_group, criterion_main, Criterion};
use egui_kittest::Harness;
use workflows::Quiet;

fn planned_console(dir: &std::path::Path) -> Console {
    std::fs::create_dir_all(dir).expect("dir");
    let block_path = dir.join("block.json");
    let q = Quiet::default();
    workflows::generate::generate(
        &workflows::generate::GenerateRequest {
            preset: scenes::generate::Preset::Typical,
            params: None,
            seed: 7,
            size_mm: [1000.0, 800.0],
            output: block_path.clone(),
        },
        &q,
    )
    .expect("generate");
    let req = workflows::plan::PlanRequest {
        block: block_path.clone().into(),
        output: Some(dir.join("plan.json")),
        gcode: Some(dir.join("plan.nc")),
        ..Default::default()
    };
    let report = workflows::plan::plan(&req, &q).expect("plan");
    let settings = workflows::plan::settings_of(&req).expect("settings");
    let mut c = Console::new(ConsoleOptions {
        dir: dir.to_path_buf(),
        ..ConsoleOptions::default()
    });
    c.session.block = Some(LoadedBlock {
        block: std::sync::Arc::new(scenes::Block::load(&block_path).expect("block")),
        path: block_path,
        source: "bench".into(),
    });
    c.session
        .new_plan(report, settings, dir.join("plan.json"), dir.join("plan.nc"));
    c
}

fn bench(c: &mut Criterion) {
    let dir = std::env::temp_dir().join(format!("honeycut-bench-console-{}", std::process::id()));
    let console = planned_console(&dir);
    let walls = console
        .session
        .block
        .as_ref()
        .map_or(0, |b| b.block.walls.len());
    let cuts = console
        .session
        .plan
        .as_ref()
        .map_or(0, |p| p.report.plan.cuts.len());
    eprintln!("console bench: {walls} walls, {cuts} cuts, 1600 × 1000 px");
    let mut h = Harness::builder()
        .with_size([1600.0, 1000.0])
        .wgpu()
        .build_ui_state(|ui, c: &mut Console| c.ui(ui), console);
    h.step();
    h.step();
    let mut g = c.benchmark_group("console");
    g.sample_size(20);
    g.bench_function("console_ui_pass_full_block", |b| b.iter(|| h.step()));
    g.bench_function("console_frame_full_block", |b| {
        b.iter(|| {
            h.step();
            h.render().expect("render")
        })
    });
    let block = scenes::Block::load(&dir.join("block.json")).expect("block");
    let rect = eframe::egui::Rect::from_min_size(
        eframe::egui::Pos2::ZERO,
        eframe::egui::vec2(1270.0, 850.0),
    );
    let mut cam = console::view::Camera2::default();
    let (lo, hi) = scenes::geom::bounding_box(block.outline.iter().copied()).expect("outline");
    cam.fit(rect, lo, hi);
    g.bench_function("console_view_mesh_full_block", |b| {
        b.iter(|| console::view::walls_mesh(&cam, rect, &block, &|_| false).segments)
    });
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

criterion_group!(benches, bench);
criterion_main!(benches);
