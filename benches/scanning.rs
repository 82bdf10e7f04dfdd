//! Scanning throughput: frames of the twin camera (20 px/mm, 1280 × 960) recognised on
//! every core, in mm² of block per second (each frame counted for the new area it adds at
//! the scan's overlap) and in mm² of frame per second.
//!
//! `cargo bench --bench scanning`

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use driver::scan::camera::{CameraModel, Imaging, TwinCamera};
use driver::scan::vision::{recognise, VisionOptions};
use driver::scan::ScanOptions;
use scenes::generate::{generate, Preset};
use scenes::geom::Vec2;

fn bench(c: &mut Criterion) {
    let block = generate(&Preset::Typical.params(), 300.0, 200.0, 7)
        .expect("generate")
        .block;
    let origin = Vec2::new(50.0, 50.0);
    let model = CameraModel::default();
    let cam = TwinCamera::new(&block, origin, model.clone(), Imaging::default());
    let frames: Vec<_> = (0..8)
        .map(|i| {
            let centre = origin + Vec2::new(40.0 + 30.0 * i as f64, 100.0);
            cam.render(centre, i)
        })
        .collect();
    let opts = VisionOptions::default();
    let view = model.view_mm();
    let overlap = ScanOptions::default().overlap;
    let new_area = view.x * view.y * (1.0 - overlap).powi(2);
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    let t = std::time::Instant::now();
    let mut n = 0;
    while t.elapsed().as_secs_f64() < 3.0 {
        for f in &frames {
            let _ = recognise(f, &model, &opts).expect("recognise");
            n += 1;
        }
    }
    let per_frame = t.elapsed().as_secs_f64() / n as f64;
    eprintln!(
        "one core: {:.1} ms a frame; on {threads} cores ≈ {:.0} mm² of block/s ({:.0} mm² of frame/s)",
        1e3 * per_frame,
        threads as f64 * new_area / per_frame,
        threads as f64 * view.x * view.y / per_frame
    );
    let mut g = c.benchmark_group("scan");
    g.sample_size(10);
    g.throughput(Throughput::Elements(frames.len() as u64));
    g.bench_function("recognise_8_frames_all_cores", |b| {
        b.iter(|| {
            let next = std::sync::atomic::AtomicUsize::new(0);
            std::thread::scope(|s| {
                for _ in 0..threads {
                    s.spawn(|| loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some(f) = frames.get(i) else { break };
                        let _ = recognise(f, &model, &opts).expect("recognise");
                    });
                }
            });
        })
    });
    g.finish();
    eprintln!("block area per frame at overlap {overlap}: {new_area:.0} mm²");
}

criterion_group!(benches, bench);
criterion_main!(benches);
