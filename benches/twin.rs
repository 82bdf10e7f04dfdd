//! Machine-twin figure (issue 4, part B): a 300-cut program runs far faster than real time.
//! Run with `make bench`.

use criterion::{criterion_group, criterion_main, Criterion};
use scenes::machine::MachineSettings;
use std::fmt::Write as _;
use std::hint::black_box;
use twin::{run, MotionSettings};

/// A 300-cut program in the planner's form: travel with the knife turned, plunge, retract.
fn program(cuts: usize) -> String {
    let mut p = String::from("G21 G90 G17 G94\nG0 Z5.000 A0.000\n");
    for i in 0..cuts {
        let (x, y) = (
            100.0 + (i % 20) as f64 * 17.3,
            100.0 + (i / 20) as f64 * 15.1,
        );
        let a = (i as f64 * 37.0) % 180.0;
        let _ = writeln!(
            p,
            "(cut {i})\nG0 X{x:.4} Y{y:.4} A{a:.3}\nG1 Z-42.000 A{a:.3} F90000\nG0 Z5.000 A{a:.3}"
        );
    }
    p.push_str("M2\n");
    p
}

fn bench_twin(c: &mut Criterion) {
    let m = MachineSettings::default();
    let s = MotionSettings::for_machine(&m);
    let text = program(300);
    let r = run(&text, &s, &m).expect("run");
    eprintln!("300-cut program: {:.1} s of machine time", r.cycle_time_s);
    c.bench_function("twin/run_300_cuts", |b| {
        b.iter(|| black_box(run(&text, &s, &m).expect("run")))
    });
}

criterion_group!(benches, bench_twin);
criterion_main!(benches);
