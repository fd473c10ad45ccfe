//! Start-up cost of every shipped data set: parse → build (continuous state
//! space + float variant) → exact ZOH of both at 1 kHz. It runs once per
//! actuator at start-up and must stay far below a millisecond.
//!
//! Baseline, measured in the same run: nalgebra's own `DMatrix::exp` of the
//! same augmented matrix `[[A, B], [0, 0]]·dt` (no balancing, no checks), so
//! the ratio says what our balancing, Padé-13 and bookkeeping cost on top of
//! a plain matrix exponential on this machine today.
//!
//! `cargo bench --bench models` prints a markdown table.

use std::hint::black_box;
use std::time::{Duration, Instant};

use actemu_lti::DMatrix;
use actemu_models::read_inp;

const DT_S: f64 = 1e-3;

/// Median wall time of `f` over enough runs to fill ~0.2 s (at least 21).
fn median(mut f: impl FnMut()) -> Duration {
    let t0 = Instant::now();
    f();
    let once = t0.elapsed().max(Duration::from_nanos(50));
    let n = ((0.2 / once.as_secs_f64()) as usize).clamp(21, 20_001);
    let mut v: Vec<Duration> = (0..n)
        .map(|_| {
            let t = Instant::now();
            f();
            t.elapsed()
        })
        .collect();
    v.sort();
    v[n / 2]
}

fn us(d: Duration) -> f64 {
    d.as_secs_f64() * 1e6
}

fn main() {
    // `cargo bench` passes `--bench`; ignore arguments.
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/launch-configs/models/actor_models.inp"
    );
    let text = std::fs::read_to_string(path).expect("shipped models");
    let parse = median(|| {
        black_box(actemu_models::parse_inp(black_box(&text), path).unwrap());
    });
    let file = read_inp(path).unwrap();
    println!(
        "parse of actor_models.inp ({} data sets): {:.1} µs\n",
        file.data_sets.len(),
        us(parse)
    );
    println!(
        "| data set | n | build µs | ZOH ×2 µs | total µs | nalgebra exp ×2 µs | total / baseline |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|");
    let mut worst: f64 = 0.0;
    for d in &file.data_sets {
        let m = d.build().unwrap();
        let build = median(|| {
            black_box(black_box(d).build().unwrap());
        });
        let zoh = median(|| {
            black_box(m.ss.discretize(DT_S).unwrap());
            black_box(m.float_ss.discretize(DT_S).unwrap());
        });
        let aug = |ss: &actemu_lti::StateSpace| {
            let (n, k) = (ss.n_states(), ss.n_inputs());
            let mut a = DMatrix::zeros(n + k, n + k);
            a.view_mut((0, 0), (n, n)).copy_from(&(ss.a() * DT_S));
            a.view_mut((0, n), (n, k)).copy_from(&(ss.b() * DT_S));
            a
        };
        let (a1, a2) = (aug(&m.ss), aug(&m.float_ss));
        let base = median(|| {
            black_box(black_box(&a1).exp());
            black_box(black_box(&a2).exp());
        });
        let total = build + zoh;
        worst = worst.max(us(total));
        println!(
            "| {} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.2} |",
            d.title,
            m.ss.n_states(),
            us(build),
            us(zoh),
            us(total),
            us(base),
            total.as_secs_f64() / base.as_secs_f64()
        );
    }
    println!("\nworst total per actuator: {worst:.1} µs (budget: far below 1000 µs)");
}
