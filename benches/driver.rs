//! Streaming through the pty: the twin served as grblHAL at an emulated 115200 baud, the
//! serial driver sending a 100-cut job with character counting, motion taking no time (so
//! the line, not the controller, is the bottleneck). The figure is the share of the line
//! rate the job's bytes reach; with status polling at 5 Hz and with polling all but off.
//!
//! `cargo bench --bench driver`

use criterion::{criterion_group, criterion_main, Criterion};
use driver::emulator::{Controller, ControllerConfig, Faults};
use driver::job::Job;
use driver::machine::Machine;
use driver::pty::{ServeConfig, TwinServer};
use driver::serial::{SerialConfig, SerialMachine};
use scenes::machine::MachineSettings;
use std::time::{Duration, Instant};
use twin::MotionSettings;

const BAUD: u32 = 115_200;

fn program(cuts: usize) -> String {
    let mut s = String::from("G21 G90 G17 G94\nG0 Z5.000 A0.000\n");
    for i in 0..cuts {
        let x = 100.0 + (i % 20) as f64 * 30.0 + 0.37 * (i / 20) as f64;
        let y = 100.0 + (i / 20) as f64 * 25.0;
        let a = ((i * 37) % 180) as f64 - 90.0;
        s +=
            &format!("G0 X{x:.4} Y{y:.4} A{a:.3}\nG1 Z-12.000 A{a:.3} F90000\nG0 Z5.000 A{a:.3}\n");
    }
    s
}

/// Streams the job once; returns (seconds, bytes of job lines).
fn stream_once(status_hz: f64, job: &Job, n: usize) -> (f64, usize) {
    let m = MachineSettings::default();
    let dir = std::env::temp_dir().join(format!("honeycut-bench-{}-{n}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let link = dir.join("tty");
    let mut cfg = ControllerConfig::new(&m, scenes::machine::Knife::default());
    cfg.homing_required = false;
    let server = TwinServer::start(
        ServeConfig {
            link: link.clone(),
            baud: BAUD,
            speed: f64::INFINITY,
            replug_after_s: 1.0,
        },
        Controller::new(cfg, Faults::default()),
    )
    .expect("serve");
    let mut sc = SerialConfig::new(&link.to_string_lossy());
    sc.status_hz = status_hz;
    sc.watchdog_s = 30.0;
    let mut machine = SerialMachine::new(sc);
    machine.connect().expect("connect");
    let t0 = Instant::now();
    machine
        .stream(job, &mut |_| driver::machine::Flow::Go)
        .expect("stream");
    let secs = t0.elapsed().as_secs_f64();
    drop(machine);
    let _ = server.stop();
    let _ = std::fs::remove_dir_all(&dir);
    (secs, job.lines.iter().map(|l| l.len() + 1).sum())
}

fn bench(c: &mut Criterion) {
    let m = MachineSettings::default();
    let job = Job::parse(
        "bench.nc",
        &program(100),
        &MotionSettings::for_machine(&m),
        [0.0, 0.0, 100.0, 0.0],
    )
    .expect("job");
    let line_rate = BAUD as f64 / 10.0;
    let mut n = 0;
    let mut g = c.benchmark_group("pty_stream_115200");
    g.sample_size(10).measurement_time(Duration::from_secs(20));
    for (name, hz) in [("status_5hz", 5.0), ("status_0.2hz", 0.2)] {
        let mut shares = Vec::new();
        g.bench_function(name, |b| {
            b.iter_custom(|iters| {
                let mut total = Duration::ZERO;
                for _ in 0..iters {
                    n += 1;
                    let (s, bytes) = stream_once(hz, &job, n);
                    shares.push(bytes as f64 / s / line_rate);
                    total += Duration::from_secs_f64(s);
                }
                total
            })
        });
        shares.sort_by(f64::total_cmp);
        if let Some(med) = shares.get(shares.len() / 2) {
            eprintln!(
                "{name}: {} job bytes; median {:.1} % of the {BAUD}-baud line rate over {} runs",
                job.lines.iter().map(|l| l.len() + 1).sum::<usize>(),
                100.0 * med,
                shares.len()
            );
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
