//! ns per channel-step: the core's plant stepper for every model size against
//! a hand-written fixed-size matvec of the same size measured in the same
//! run, the full effects chain on top, and the scaling of a rig from 1 to 64
//! channels. Prints tables; `cargo bench --bench plant_step`.
//!
//! Method: each figure is the minimum over 7 repetitions of the mean over a
//! batch of steps (the minimum is the least disturbed by other processes on
//! a shared machine). Inputs go through `black_box` so nothing is folded.

#![allow(clippy::needless_range_loop)] // the baseline is written the plain way on purpose

use actemu_core::testing::random_model;
use actemu_core::*;
use std::hint::black_box;
use std::time::Instant;

const DT: f64 = 1e-3;
const REPS: usize = 15;

/// The baseline: what one would write by hand for one N-state model.
struct Hand<const N: usize> {
    phi: [[f64; N]; N],
    gamma: [[f64; 2]; N],
    c: [[f64; N]; 3],
    d: [[f64; 2]; 3],
    x: [f64; N],
}

impl<const N: usize> Hand<N> {
    fn new(spec: &PlantSpec) -> Self {
        let m = &spec.nominal;
        let mut h = Hand {
            phi: [[0.0; N]; N],
            gamma: [[0.0; 2]; N],
            c: [[0.0; N]; 3],
            d: [[0.0; 2]; 3],
            x: [0.0; N],
        };
        for i in 0..N {
            for j in 0..N {
                h.phi[i][j] = m.phi()[(i, j)];
            }
            h.gamma[i] = [m.gamma()[(i, 0)], m.gamma()[(i, 1)]];
        }
        for r in 0..3 {
            for j in 0..N {
                h.c[r][j] = m.c()[(r, j)];
            }
            h.d[r] = [m.d()[(r, 0)], m.d()[(r, 1)]];
        }
        h
    }
    #[inline(never)]
    fn step(&mut self, u: [f64; 2]) -> [f64; 3] {
        let mut nx = [0.0; N];
        for i in 0..N {
            let mut acc = self.gamma[i][0] * u[0] + self.gamma[i][1] * u[1];
            for j in 0..N {
                acc += self.phi[i][j] * self.x[j];
            }
            nx[i] = acc;
        }
        self.x = nx;
        let mut y = [0.0; 3];
        for r in 0..3 {
            let mut acc = self.d[r][0] * u[0] + self.d[r][1] * u[1];
            for j in 0..N {
                acc += self.c[r][j] * self.x[j];
            }
            y[r] = acc;
        }
        y
    }
}

/// A second baseline: the same by hand with column-major matrices
/// (broadcast one state entry against a column), the layout the core uses.
struct HandT<const N: usize> {
    phi_t: [[f64; N]; N],
    gamma_t: [[f64; N]; 2],
    c_t: [[f64; 3]; N],
    d_t: [[f64; 3]; 2],
    x: [f64; N],
}

impl<const N: usize> HandT<N> {
    fn new(h: &Hand<N>) -> Self {
        let mut t = HandT {
            phi_t: [[0.0; N]; N],
            gamma_t: [[0.0; N]; 2],
            c_t: [[0.0; 3]; N],
            d_t: [[0.0; 3]; 2],
            x: [0.0; N],
        };
        for i in 0..N {
            for j in 0..N {
                t.phi_t[j][i] = h.phi[i][j];
            }
            t.gamma_t[0][i] = h.gamma[i][0];
            t.gamma_t[1][i] = h.gamma[i][1];
        }
        for r in 0..3 {
            for j in 0..N {
                t.c_t[j][r] = h.c[r][j];
            }
            t.d_t[0][r] = h.d[r][0];
            t.d_t[1][r] = h.d[r][1];
        }
        t
    }
    #[inline(never)]
    fn step(&mut self, u: [f64; 2]) -> [f64; 3] {
        let mut nx = [0.0; N];
        for i in 0..N {
            nx[i] = self.gamma_t[0][i] * u[0] + self.gamma_t[1][i] * u[1];
        }
        for j in 0..N {
            let xj = self.x[j];
            for i in 0..N {
                nx[i] += self.phi_t[j][i] * xj;
            }
        }
        self.x = nx;
        let mut y = [0.0; 3];
        for r in 0..3 {
            y[r] = self.d_t[0][r] * u[0] + self.d_t[1][r] * u[1];
        }
        for j in 0..N {
            for r in 0..3 {
                y[r] += self.c_t[j][r] * self.x[j];
            }
        }
        y
    }
}

fn best_ns_per_step(steps: usize, mut f: impl FnMut(usize)) -> f64 {
    let mut best = f64::INFINITY;
    for _ in 0..REPS {
        let t = Instant::now();
        for k in 0..steps {
            f(k);
        }
        best = best.min(t.elapsed().as_nanos() as f64 / steps as f64);
    }
    best
}

/// Baseline and core stepper measured in alternation, batch by batch, so a
/// burst of load from other processes hits both alike; min over `REPS`.
fn hand_and_core_ns(spec: &PlantSpec, steps: usize) -> (f64, f64, f64) {
    // On the heap, like a rig's channels (and away from the stack slots of the
    // returned outputs, which could 4K-alias with the state).
    let mut p = Box::new(Plant::new(spec).unwrap());
    let mut core = || {
        let t = Instant::now();
        for k in 0..steps {
            black_box(plant_step(&mut p, black_box([k as f64 * 1e-6, 0.5])));
        }
        t.elapsed().as_nanos() as f64 / steps as f64
    };
    macro_rules! go {
        ($($n:literal),*) => {
            match spec.nominal.n_states() {
                $($n => {
                    let mut h = Hand::<$n>::new(spec);
                    let mut ht = HandT::<$n>::new(&h);
                    let (mut bh, mut bt, mut bc) = (f64::INFINITY, f64::INFINITY, f64::INFINITY);
                    for _ in 0..REPS {
                        let t = Instant::now();
                        for k in 0..steps {
                            black_box(h.step(black_box([k as f64 * 1e-6, 0.5])));
                        }
                        bh = bh.min(t.elapsed().as_nanos() as f64 / steps as f64);
                        let t = Instant::now();
                        for k in 0..steps {
                            black_box(ht.step(black_box([k as f64 * 1e-6, 0.5])));
                        }
                        bt = bt.min(t.elapsed().as_nanos() as f64 / steps as f64);
                        bc = bc.min(core());
                    }
                    (bh, bt, bc)
                })*
                _ => (f64::NAN, f64::NAN, (0..REPS).map(|_| core()).fold(f64::INFINITY, f64::min)),
            }
        };
    }
    go!(3, 4, 5, 6, 7, 8, 9, 10, 11, 12)
}

#[inline(never)]
fn plant_step(p: &mut Plant, u: [f64; 2]) -> [f64; 3] {
    p.step(false, u)
}

fn full_chain(i: usize) -> ChannelConfig {
    ChannelConfig {
        deadband: Some(Deadband { width_rad: 1e-4 }),
        bias_rad: 1e-3,
        position_limits: Some(PositionLimits {
            min_rad: -0.3,
            max_rad: 0.3,
        }),
        rate_limit: Some(RateLimit {
            up_rad_s: 2.0,
            down_rad_s: 1.5,
        }),
        delay: TransportDelay {
            ticks: 2,
            max_extra_ticks: 2,
        },
        stops: Some(Stops {
            min_rad: -0.25,
            max_rad: 0.25,
        }),
        sensor: Sensor {
            delta: SensorStage {
                bias: 0.0,
                noise_std: 1e-4,
                quantum: 1e-5,
            },
            ..Default::default()
        },
        timeout: Some(CommandTimeout {
            after_s: 0.05,
            action: TimeoutAction::Hold,
        }),
        name: format!("ch{i}"),
        ..Default::default()
    }
}

fn rig_ns(specs: &[PlantSpec], chain: bool, ticks: usize) -> f64 {
    let mut b = RigBuilder::new(DT).seed(1);
    for (i, s) in specs.iter().enumerate() {
        b = b.channel(
            if chain {
                full_chain(i)
            } else {
                ChannelConfig::default()
            },
            s.clone(),
        );
    }
    let mut rig = b.build().unwrap();
    let mut f = InputFrame::new(specs.len());
    let per_tick = best_ns_per_step(ticks, |k| {
        for ch in 0..specs.len() {
            f.set_cmd(ch, 0.2 * ((k % 1000) as f64 * 1e-3), k as u64 + 1, k as u64);
        }
        black_box(rig.step(black_box(&f)));
    });
    per_tick / specs.len() as f64
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let steps = if quick { 20_000 } else { 200_000 };
    println!("## ns per channel-step by model size (min of {REPS} runs of {steps} steps)\n");
    println!(
        "| states | hand, row-major | hand, column-major | Plant::step | ratio to row-major | ratio to column-major | Rig, bare channel | Rig, full chain |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|");
    for n in (3..=12).chain([14]) {
        let spec = random_model(n, DT, n as u64);
        let (hand, hand_t, core) = hand_and_core_ns(&spec, steps);
        let bare = rig_ns(std::slice::from_ref(&spec), false, steps);
        let full = rig_ns(std::slice::from_ref(&spec), true, steps);
        let f = |v: f64| {
            if v.is_nan() {
                "—".to_string()
            } else {
                format!("{v:.1}")
            }
        };
        let r = |v: f64| {
            if v.is_nan() {
                "flat".to_string()
            } else {
                format!("{:.2}", core / v)
            }
        };
        println!(
            "| {n} | {} | {} | {core:.1} | {} | {} | {bare:.1} | {full:.1} |",
            f(hand),
            f(hand_t),
            r(hand),
            r(hand_t)
        );
    }
    println!(
        "\n## Rig scaling, mixed models (3, 4, 6, 8, 12 states in turn), ns per channel-step\n"
    );
    println!("| channels | bare channel | full chain | full chain, µs per tick |");
    println!("|---:|---:|---:|---:|");
    let sizes = [3usize, 4, 6, 8, 12];
    for nch in [1usize, 2, 4, 8, 16, 32, 64] {
        let specs: Vec<PlantSpec> = (0..nch)
            .map(|i| random_model(sizes[i % sizes.len()], DT, i as u64))
            .collect();
        let ticks = (steps / nch).max(2000);
        let bare = rig_ns(&specs, false, ticks);
        let full = rig_ns(&specs, true, ticks);
        println!(
            "| {nch} | {bare:.1} | {full:.1} | {:.2} |",
            full * nch as f64 / 1000.0
        );
    }
}
