//! ns per channel-step: the core's plant stepper for every model size against
//! a hand-written fixed-size matvec of the same size measured in the same
//! run, the full effects chain on top, the scaling of a rig from 1 to 256
//! channels, and plants batched across channels ([`PlantBatch`]) against
//! the one-by-one step and the FLOP floor. Prints tables;
//! `cargo bench --bench plant_step` (`-- --quick` for shorter runs,
//! `-- --batch` for the batch table only, `-- --rig` for the rig scaling
//! table only, `-- --nonlinear` for the
//! non-linear physical mode beside the linear step, every shipped model).
//!
//! Method: each figure is the minimum over 7 repetitions of the mean over a
//! batch of steps (the minimum is the least disturbed by other processes on
//! a shared machine). Inputs go through `black_box` so nothing is folded.

#![allow(clippy::needless_range_loop)] // the baseline is written the plain way on purpose

use actemu_core::testing::random_model;
use actemu_core::*;
use std::hint::black_box;
use std::time::Instant;

#[path = "common.rs"]
mod common;
use common::{full_chain, full_chain_quiet};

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

/// Which effects chain the rig's channels have.
#[derive(Clone, Copy)]
enum Chain {
    /// Default configuration: every stage off.
    Bare,
    /// [`full_chain`].
    Full,
    /// [`full_chain_quiet`].
    FullQuiet,
}

fn rig_ns(specs: &[PlantSpec], chain: Chain, ticks: usize) -> f64 {
    rig_ns_with(specs, chain, ticks, true)
}

/// [`rig_ns`] with `RigBuilder::batching` on or off.
fn rig_ns_with(specs: &[PlantSpec], chain: Chain, ticks: usize, batching: bool) -> f64 {
    let mut b = RigBuilder::new(DT).seed(1).batching(batching);
    for (i, s) in specs.iter().enumerate() {
        let cfg = match chain {
            Chain::Bare => ChannelConfig::default(),
            Chain::Full => full_chain(i),
            Chain::FullQuiet => full_chain_quiet(i),
        };
        b = b.channel(cfg, s.clone());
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

/// Peak f64 multiply-add rate of this core in this run, FLOP/ns: 32
/// independent `a·x + b` chains (the compiler vectorises them across
/// registers), so neither latency nor memory limits it. The better of the
/// baseline (SSE2) build and an AVX build, since `PlantBatch` uses AVX
/// where the CPU has it.
fn peak_flops_per_ns() -> f64 {
    #[inline(always)]
    fn chains(iters: usize) -> f64 {
        const W: usize = 32;
        let mut best = f64::INFINITY;
        for _ in 0..REPS {
            let mut acc = black_box([1.0f64; W]);
            let (a, b) = (black_box(0.999_999), black_box(1e-9));
            let t = Instant::now();
            for _ in 0..iters {
                for v in acc.iter_mut() {
                    *v = *v * a + b;
                }
            }
            black_box(acc);
            best = best.min(t.elapsed().as_nanos() as f64);
        }
        (2 * W * iters) as f64 / best
    }
    #[target_feature(enable = "avx")]
    fn chains_avx(iters: usize) -> f64 {
        chains(iters)
    }
    let sse2 = chains(200_000);
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU has AVX.
        sse2.max(unsafe { chains_avx(200_000) })
    } else {
        sse2
    }
}

/// FLOPs of one channel-step of an n-state plant: `Γu` (3n), `Φx` (2n²),
/// `Du` (9) and `Cx` (6n).
fn step_flops(n: usize) -> usize {
    2 * n * n + 9 * n + 9
}

/// ns per channel-step for `nch` plants of `n` states, one by one
/// (`Plant::step` each) and batched (`PlantBatch::step`), in alternation;
/// checks the two agree bit for bit on the last step.
fn one_by_one_and_batched_ns(n: usize, nch: usize, steps: usize) -> (f64, f64) {
    let specs: Vec<PlantSpec> = (0..nch)
        .map(|i| random_model(n, DT, (n * 1000 + i) as u64))
        .collect();
    let mut alone: Vec<Plant> = specs.iter().map(|s| Plant::new(s).unwrap()).collect();
    let mut batch = PlantBatch::new(&alone).unwrap();
    let ticks = (steps / nch).max(500);
    let mut u = vec![[0.0, 0.5]; nch];
    let float = vec![false; nch];
    let mut y = vec![[0.0; 3]; nch];
    let (mut b1, mut bb) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..REPS {
        let t = Instant::now();
        for k in 0..ticks {
            let u0 = black_box(k as f64 * 1e-6);
            for (p, y) in alone.iter_mut().zip(y.iter_mut()) {
                *y = p.step(false, [u0, 0.5]);
            }
            black_box(&mut y);
        }
        b1 = b1.min(t.elapsed().as_nanos() as f64 / (ticks * nch) as f64);
        let t = Instant::now();
        for k in 0..ticks {
            let u0 = black_box(k as f64 * 1e-6);
            for v in u.iter_mut() {
                v[0] = u0;
            }
            batch.step(&u, &float, &mut y);
            black_box(&mut y);
        }
        bb = bb.min(t.elapsed().as_nanos() as f64 / (ticks * nch) as f64);
    }
    let want: Vec<[f64; 3]> = alone
        .iter_mut()
        .map(|p| p.step(false, [1.0, 0.5]))
        .collect();
    u.iter_mut().for_each(|v| v[0] = 1.0);
    batch.step(&u, &float, &mut y);
    assert_eq!(want, y, "batched and one-by-one steps differ");
    (b1, bb)
}

/// ns per call of the sensor noise's Gaussian draw (`Rng::gaussian`,
/// Box–Muller: one `ln`, one `sqrt` and one `sincos` per two calls) and of
/// the libm functions it calls, each on its own; min over `REPS`.
fn noise_ns(calls: usize) -> [f64; 3] {
    let mut best = [f64::INFINITY; 3];
    for _ in 0..REPS {
        let mut r = Rng::seed_from(1);
        let t = Instant::now();
        for _ in 0..calls {
            black_box(r.gaussian());
        }
        best[0] = best[0].min(t.elapsed().as_nanos() as f64 / calls as f64);
        let t = Instant::now();
        for i in 0..calls {
            black_box(black_box(0.1 + i as f64 * 1e-7).ln());
        }
        best[1] = best[1].min(t.elapsed().as_nanos() as f64 / calls as f64);
        let t = Instant::now();
        for i in 0..calls {
            black_box(black_box(i as f64 * 3e-6).sin_cos());
        }
        best[2] = best[2].min(t.elapsed().as_nanos() as f64 / calls as f64);
    }
    best
}

/// ns per step of the linear [`Plant`] and of the physical mode's
/// [`NonlinearPlant`] (built by `physical_plant`) with each of `configs`,
/// for one model, each the min over `REPS` of the mean over `steps` steps.
fn linear_and_nonlinear_ns(
    m: &actemu_models::ActuatorModel,
    configs: &[Nonlinearities],
    steps: usize,
) -> (f64, Vec<(f64, usize)>) {
    let mut lin = Plant::new(&PlantSpec {
        nominal: m.ss.discretize(DT).unwrap(),
        float: None,
        delta_state: m.delta_state,
        delta_dot_state: m.delta_dot_state,
    })
    .unwrap();
    let mut plants: Vec<NonlinearPlant> = configs
        .iter()
        .map(|nl| actemu_runtime::rig::physical_plant(m, false, DT, nl).unwrap())
        .collect();
    let mut best_lin = f64::INFINITY;
    let mut best = vec![f64::INFINITY; plants.len()];
    for _ in 0..REPS {
        let t = Instant::now();
        for k in 0..steps {
            black_box(lin.step(false, [black_box(k as f64 * 1e-6), 0.5]));
        }
        best_lin = best_lin.min(t.elapsed().as_nanos() as f64 / steps as f64);
        for (b, p) in best.iter_mut().zip(&mut plants) {
            let t = Instant::now();
            for k in 0..steps {
                black_box(p.step([black_box(k as f64 * 1e-6), 0.5]));
            }
            *b = b.min(t.elapsed().as_nanos() as f64 / steps as f64);
        }
    }
    let out = best
        .into_iter()
        .zip(plants.iter().map(|p| p.substeps()))
        .collect();
    (best_lin, out)
}

/// Every non-linearity the model's type offers, switched on: the hinge
/// Coulomb friction at 200 ft-lb in ±1e-3 rad/s (its band sets the
/// sub-steps), 50 ft-lb of gimbal stiction, the motor friction at 0.02
/// ft-lb in ±0.01 rad/s, and every limit, relief and backlash at values
/// the step does not reach (they cost the same evaluated either way).
fn every_nonlinearity(m: &actemu_models::ActuatorModel) -> Nonlinearities {
    let mut nl = Nonlinearities::from_pairs(&[
        ("hinge_coulomb", 200.0),
        ("hinge_coulomb_band", 1e-3),
        ("gimbal_static_friction_ft_lb", 50.0),
        ("amp_gain_a_per_v", 5.0),
        ("motor_coulomb_band_rad_s", 0.01),
    ])
    .unwrap();
    for (k, v) in [
        ("current_limit_a", 1e6),
        ("voltage_limit_v", 1e6),
        ("motor_coulomb_ft_lb", 0.02),
        ("screw_static_friction_ft_lb", 1e-6),
        ("gear_backlash_rad", 1e-9),
        ("valve_max_flow_ft3_s", 1e6),
        ("relief_pressure_lb_ft2", 1e12),
        ("ram_max_rate_ft_s", 1e6),
        ("relief_force_lb", 1e12),
        ("piston_max_rate_ft_s", 1e6),
    ] {
        if actemu_runtime::rig::offers(m, k) {
            nl.set(k, v).unwrap();
        }
    }
    nl
}

/// The non-linear table: every data set shipped in launch-configs/models,
/// and the Stage-1 EMA with the seed's Simulink non-linearities.
fn nonlinear_table(steps: usize) {
    println!(
        "## Physical mode beside the linear step, ns per channel-step at dt = {DT} s (min of {REPS} runs of {steps} steps)\n"
    );
    println!(
        "| model | states | linear Plant::step | all off: sub-steps | ns | / linear | every non-linearity of its type: sites | sub-steps | ns | / linear |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    let mut stage1 = None;
    for m in actemu_models::testing::shipped_models() {
        let every = every_nonlinearity(&m);
        let sites = actemu_runtime::rig::physical_plant(&m, false, DT, &every)
            .unwrap()
            .site_names()
            .len();
        let (lin, r) = linear_and_nonlinear_ns(&m, &[Nonlinearities::default(), every], steps);
        let [(off, n_off), (on, n_on)] = [r[0], r[1]];
        println!(
            "| {} | {} | {lin:.1} | {n_off} | {off:.1} | {:.2} | {sites} | {n_on} | {on:.1} | {:.2} |",
            m.title(),
            m.ss.n_states(),
            off / lin,
            on / lin
        );
        if m.title() == "Electro-Mechanical Stage-1 Actuator" {
            stage1 = Some(m);
        }
    }
    if let Some(m) = stage1 {
        let nl = Nonlinearities::from_pairs(&[
            ("current_limit_a", 2.0),
            ("amp_gain_a_per_v", 5.0),
            ("gimbal_static_friction_ft_lb", 200.0),
            ("screw_static_friction_ft_lb", 2.0),
            ("motor_coulomb_ft_lb", 0.02),
            ("motor_coulomb_band_rad_s", 0.01),
        ])
        .unwrap();
        let (lin, r) = linear_and_nonlinear_ns(&m, &[nl], steps);
        println!(
            "\nStage-1 with the seed's Simulink set (±2 A, 200/2 ft-lb stiction, 0.02 ft-lb motor Coulomb): {} sub-steps, {:.1} ns per step, {:.2} × linear ({lin:.1} ns)",
            r[0].1,
            r[0].0,
            r[0].0 / lin
        );
    }
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    let only_batch = std::env::args().any(|a| a == "--batch");
    let only_rig = std::env::args().any(|a| a == "--rig");
    let steps = if quick { 20_000 } else { 200_000 };
    if std::env::args().any(|a| a == "--nonlinear") {
        nonlinear_table(steps);
        return;
    }
    if only_rig {
        rig_scaling(steps);
        return;
    }
    let peak = peak_flops_per_ns();
    println!(
        "## Batched across channels: ns per channel-step (min of {REPS} runs), peak {peak:.2} FLOP/ns measured in this run\n"
    );
    println!(
        "| states | channels | one by one | batched | batched / one by one | FLOP floor | batched / floor |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---:|");
    for n in [4usize, 8, 12] {
        let floor = step_flops(n) as f64 / peak;
        for nch in [1usize, 4, 16, 64, 256] {
            let (one, bat) = one_by_one_and_batched_ns(n, nch, steps);
            println!(
                "| {n} | {nch} | {one:.1} | {bat:.1} | {:.2} | {floor:.2} | {:.1} |",
                bat / one,
                bat / floor
            );
        }
    }
    if only_batch {
        return;
    }
    println!("\n## ns per channel-step by model size (min of {REPS} runs of {steps} steps)\n");
    println!(
        "| states | hand, row-major | hand, column-major | Plant::step | ratio to row-major | ratio to column-major | Rig, bare channel | Rig, full chain | full chain / Plant::step | Rig, full chain without noise | that / Plant::step |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for n in (3..=12).chain([14]) {
        let spec = random_model(n, DT, n as u64);
        let (hand, hand_t, core) = hand_and_core_ns(&spec, steps);
        let one = std::slice::from_ref(&spec);
        let bare = rig_ns(one, Chain::Bare, steps);
        let full = rig_ns(one, Chain::Full, steps);
        let quiet = rig_ns(one, Chain::FullQuiet, steps);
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
            "| {n} | {} | {} | {core:.1} | {} | {} | {bare:.1} | {full:.1} | {:.2} | {quiet:.1} | {:.2} |",
            f(hand),
            f(hand_t),
            r(hand),
            r(hand_t),
            full / core,
            quiet / core
        );
    }
    let [g, ln, sc] = noise_ns(steps);
    println!(
        "\nSensor noise: `Rng::gaussian` {g:.1} ns per call (every other call runs `ln` {ln:.1} ns, `sqrt` and `sincos` {sc:.1} ns, i.e. {:.1} ns per call in libm alone)",
        (ln + sc) / 2.0
    );
    rig_scaling(steps);
}

/// The "Rig scaling" table: mixed models, each rig stepped with batching
/// off and on.
fn rig_scaling(steps: usize) {
    println!(
        "\n## Rig scaling, mixed models (3, 4, 6, 8, 12 states in turn), ns per channel-step\n"
    );
    println!(
        "| channels | bare, alone | bare, batched | full chain, alone | full chain, batched | batched / alone (full) | full chain batched, µs per tick |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---:|");
    let sizes = [3usize, 4, 6, 8, 12];
    let mixed = |nch: usize| -> Vec<PlantSpec> {
        (0..nch)
            .map(|i| random_model(sizes[i % sizes.len()], DT, i as u64))
            .collect()
    };
    for nch in [1usize, 2, 4, 8, 16, 32, 64, 256] {
        rig_row(&nch.to_string(), &mixed(nch), steps);
    }
    println!("\n## Rig scaling, one model size for every channel, ns per channel-step\n");
    println!(
        "| states × channels | bare, alone | bare, batched | full chain, alone | full chain, batched | batched / alone (full) | full chain batched, µs per tick |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---:|");
    for n in [4usize, 8, 12] {
        for nch in [4usize, 16, 64, 256] {
            let specs: Vec<PlantSpec> = (0..nch).map(|i| random_model(n, DT, i as u64)).collect();
            rig_row(&format!("{n} × {nch}"), &specs, steps);
        }
    }
}

/// One row of a rig scaling table: `specs` with the bare and the full
/// chain, each stepped alone and batched.
fn rig_row(label: &str, specs: &[PlantSpec], steps: usize) {
    let nch = specs.len();
    let ticks = (steps / nch).max(2000);
    // Alone and batched in alternation, min over 3 rounds, so a burst
    // of load from other processes hits both alike.
    let inf = f64::INFINITY;
    let (mut bare, mut bare_b, mut full, mut full_b) = (inf, inf, inf, inf);
    for _ in 0..3 {
        bare = f64::min(bare, rig_ns_with(specs, Chain::Bare, ticks, false));
        bare_b = f64::min(bare_b, rig_ns_with(specs, Chain::Bare, ticks, true));
        full = f64::min(full, rig_ns_with(specs, Chain::Full, ticks, false));
        full_b = f64::min(full_b, rig_ns_with(specs, Chain::Full, ticks, true));
    }
    println!(
        "| {label} | {bare:.1} | {bare_b:.1} | {full:.1} | {full_b:.1} | {:.2} | {:.2} |",
        full_b / full,
        full_b * nch as f64 / 1000.0
    );
}
