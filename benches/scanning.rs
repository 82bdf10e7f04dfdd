//! Scanning throughput: frames of the twin camera (20 px/mm, 1280 × 960) recognised on
//! every core (and registered against their neighbours), in mm² of block per second (each frame counted for the new area it adds at
//! the scan's overlap) and in mm² of frame per second.
//!
//! `cargo bench --bench scanning`

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use scenes::generate::{generate, Preset};
use scenes::geom::Vec2;
use vision::camera::CameraModel;
use vision::recognise::{recognise, recognise_evened, VisionOptions};
use vision::scan::ScanOptions;
use vision::twin::{Imaging, TwinCamera};

fn bench(c: &mut Criterion) {
    let block = generate(&Preset::Typical.params(), 300.0, 200.0, 7)
        .expect("generate")
        .block;
    let origin = Vec2::new(50.0, 50.0);
    let model = CameraModel::default();
    let cam = TwinCamera::new(&block, origin, model.clone(), Imaging::default());
    // A 4 × 3 patch of a boustrophedon scan at the default overlap.
    let view = model.view_mm();
    let overlap = ScanOptions::default().overlap;
    let centres: Vec<Vec2> = (0..12)
        .map(|i| {
            let step = view * (1.0 - overlap);
            origin + view * 0.5 + Vec2::new(step.x * (i % 4) as f64, step.y * (i / 4) as f64)
        })
        .collect();
    let frames: Vec<_> = centres
        .iter()
        .enumerate()
        .map(|(i, c)| cam.render(*c, i as u64))
        .collect();
    let opts = VisionOptions::default();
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
        "recognition, one core: {:.1} ms a frame; on {threads} cores ≈ {:.0} mm² of block/s ({:.0} mm² of frame/s)",
        1e3 * per_frame,
        threads as f64 * new_area / per_frame,
        threads as f64 * view.x * view.y / per_frame
    );
    let mut g = c.benchmark_group("scan");
    g.sample_size(10);
    g.throughput(Throughput::Elements(frames.len() as u64));
    g.bench_function("recognise_12_frames_all_cores", |b| {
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
    // Registration works on the frames as recognition evened them (no work twice).
    let evened: Vec<_> = frames
        .iter()
        .map(|f| recognise_evened(f, &model, &opts).expect("recognise").1)
        .collect();
    let refs: Vec<Option<&_>> = evened.iter().map(Some).collect();
    let ro = vision::registration::RegistrationOptions::default();
    let t = std::time::Instant::now();
    let mut rounds = 0;
    let mut pairs = 0;
    while t.elapsed().as_secs_f64() < 3.0 {
        pairs = vision::registration::register(&refs, &centres, &model, &ro)
            .expect("register")
            .pairs;
        rounds += 1;
    }
    // Registration runs on every core itself: its time is wall time.
    let register_per_frame = t.elapsed().as_secs_f64() / (rounds * frames.len()) as f64;
    let both = per_frame / threads as f64 + register_per_frame;
    eprintln!(
        "registration ({pairs} pairs among {} frames), all cores: {:.1} ms a frame; recognition and registration together ≈ {:.0} mm² of block/s",
        frames.len(),
        1e3 * register_per_frame,
        new_area / both
    );
    g.bench_function("register_12_frames_all_cores", |b| {
        b.iter(|| vision::registration::register(&refs, &centres, &model, &ro).expect("register"))
    });
    g.finish();
    eprintln!("block area per frame at overlap {overlap}: {new_area:.0} mm²");
}

criterion_group!(benches, bench);
criterion_main!(benches);
