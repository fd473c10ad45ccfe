//! The seed's non-linear Simulink runs reproduced through
//! [`physical_plant`]: the Stage-1 EMA TVC's 2° step (Flixan ch. 4, "EM
//! Actuator of a Launch Vehicle", figures 3a–3c) and the EMA rudder's 25°
//! step (§4.5.6, figure 4.5.6.2), both from the shipped data set
//! `launch-configs/models/actor_models.inp` (the Stage-1 set read as feet,
//! see SEED-NOTES). Each figure is checked with the tolerance stated at
//! its assertion; frequencies are read from the spectrum of a window of
//! the run (a Hann-windowed DFT), never from wall time.

use actemu_core::{NonlinearPlant, Nonlinearities};
use actemu_models::testing::shipped_model;
use actemu_models::{ActuatorModel, PhysicalPoint};
use actemu_runtime::rig::physical_plant;
use std::path::PathBuf;

/// 5 kHz: the gear mode (~1135 rad/s, 180 Hz) has ~28 samples a period.
const DT: f64 = 2e-4;

fn nonlinearities(pairs: &[(&str, f64)]) -> Nonlinearities {
    Nonlinearities::from_pairs(pairs).unwrap()
}

/// The seed's Simulink script for the Stage-1 run: `Alim = 2.0` A,
/// `Kamp = 5.0` A/V, 200 ft-lb gimbal and 2 ft-lb screw static friction,
/// `KcImp = 0.02` ft-lb motor Coulomb friction (made linear inside
/// ±0.01 rad/s of motor rate).
fn stage1_nonlinearities() -> Nonlinearities {
    nonlinearities(&[
        ("current_limit_a", 2.0),
        ("amp_gain_a_per_v", 5.0),
        ("gimbal_static_friction_ft_lb", 200.0),
        ("screw_static_friction_ft_lb", 2.0),
        ("motor_coulomb_ft_lb", 0.02),
        ("motor_coulomb_band_rad_s", 0.01),
    ])
}

/// One run's samples: `[δc, δ, δ̇, δ̈]` and the states, per rig step.
struct Run {
    y: Vec<[f64; 4]>,
    x: Vec<Vec<f64>>,
    substeps: usize,
}

fn step_response(m: &ActuatorModel, nl: &Nonlinearities, cmd_rad: f64, t_s: f64) -> Run {
    let mut p: NonlinearPlant = physical_plant(m, false, DT, nl).unwrap();
    let steps = (t_s / DT).round() as usize;
    let (mut y, mut x) = (Vec::with_capacity(steps), Vec::with_capacity(steps));
    for _ in 0..steps {
        let o = p.step([cmd_rad, 0.0]);
        y.push([cmd_rad, o[0], o[1], o[2]]);
        x.push(p.state().to_vec());
    }
    Run {
        y,
        x,
        substeps: p.substeps(),
    }
}

/// The frequency (rad/s) of the largest Hann-windowed DFT magnitude of
/// `v` (sampled at DT) between `lo` and `hi` rad/s, on a 1 rad/s grid,
/// and that peak over the band's median (how clearly it stands out).
fn spectral_peak(v: &[f64], lo: f64, hi: f64) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let mut mags = Vec::new();
    let mut w = lo;
    while w <= hi {
        let (mut re, mut im) = (0.0, 0.0);
        for (k, s) in v.iter().enumerate() {
            let hann = 0.5 - 0.5 * (2.0 * std::f64::consts::PI * k as f64 / (n - 1.0)).cos();
            let t = k as f64 * DT;
            re += hann * (s - mean) * (w * t).cos();
            im -= hann * (s - mean) * (w * t).sin();
        }
        mags.push((w, re.hypot(im)));
        w += 1.0;
    }
    let (w_peak, peak) = mags
        .iter()
        .fold((0.0, 0.0), |a, &(w, m)| if m > a.1 { (w, m) } else { a });
    let mut sorted: Vec<f64> = mags.iter().map(|m| m.1).collect();
    sorted.sort_by(f64::total_cmp);
    (w_peak, peak / sorted[sorted.len() / 2])
}

fn window(v: &[f64], t0: f64, t1: f64) -> &[f64] {
    &v[(t0 / DT) as usize..(t1 / DT) as usize]
}

const IN_PER_FT: f64 = 12.0;

#[test]
fn stage1_two_degree_step_reproduces_the_seed_figures_3a_to_3c() {
    let m = shipped_model("Electro-Mechanical Stage-1 Actuator");
    let p = match &m.data.params {
        actemu_models::ActuatorParams::EmaB(p) => *p,
        _ => panic!("Stage-1 is EMA-B"),
    };
    let run = step_response(&m, &stage1_nonlinearities(), 2f64.to_radians(), 1.0);
    let lin = step_response(&m, &Nonlinearities::default(), 2f64.to_radians(), 1.0);
    // States [θ, θ̇, δ, δ̇, μ, μ̇, ∫e, comp]: the shaft extension is
    // Nscr·θ (ft), its velocity Nscr·θ̇, the motor speed μ̇.
    let shaft_in: Vec<f64> = run.x.iter().map(|x| p.nscr * x[0] * IN_PER_FT).collect();
    let shaft_vel: Vec<f64> = run.x.iter().map(|x| p.nscr * x[1] * IN_PER_FT).collect();
    let motor: Vec<f64> = run.x.iter().map(|x| x[5]).collect();
    let lin_vel = lin
        .x
        .iter()
        .map(|x| p.nscr * x[1] * IN_PER_FT)
        .fold(0.0, f64::max);
    let max = |v: &[f64]| v.iter().cloned().fold(f64::MIN, f64::max);
    let (ext, vel, mu) = (shaft_in[shaft_in.len() - 1], max(&shaft_vel), max(&motor));
    let gimbal: Vec<f64> = run.y.iter().map(|y| y[3]).collect();
    let (w_gimbal, q_gimbal) = spectral_peak(window(&gimbal, 0.0, 0.25), 30.0, 400.0);
    let (w_gear, q_gear) = spectral_peak(window(&shaft_vel, 0.0, 0.25), 600.0, 2000.0);
    // The time the motor spends within 2 % of its limit: a plateau.
    let plateau = motor.iter().filter(|&&w| w > 0.98 * mu).count() as f64 * DT;
    eprintln!(
        "Stage-1, {} sub-steps: shaft extension {ext:.4} in, peak shaft velocity {vel:.3} in/s (linear {lin_vel:.3}), peak motor speed {mu:.1} rad/s ({plateau:.3} s within 2 %), gimbal mode {w_gimbal} rad/s (×{q_gimbal:.1} the band median), gear mode {w_gear} rad/s (×{q_gear:.1})",
        run.substeps
    );
    // Figure 3b: "the shaft extends 0.35 (inch)": within 5 % (0.35 in is
    // R·2° = 0.349 in; the rest is the structural compliance).
    assert!((ext - 0.35).abs() < 0.05 * 0.35, "shaft extension {ext} in");
    // "The shaft velocity saturates at 2.9 (in/sec)": within 5 %, and it
    // is the limit (the linear model's peak is > 30 % higher).
    assert!((vel - 2.9).abs() < 0.05 * 2.9, "shaft velocity {vel} in/s");
    assert!(lin_vel > 1.3 * vel, "linear {lin_vel} vs {vel}");
    // Figure 3c: "the motor spin rate is limited to 670 (rad/sec)": within
    // 3 %, held for at least 20 ms (a plateau, not a peak).
    assert!((mu - 670.0).abs() < 0.03 * 670.0, "motor speed {mu} rad/s");
    assert!(plateau >= 0.02, "motor at its limit for {plateau} s");
    // Figure 3a: "the 20 Hz oscillation" (the gimbal TWD mode, ~120 rad/s)
    // in δ̈: the peak between 30 and 400 rad/s within 20 % of 2π·20.
    let w20 = 2.0 * std::f64::consts::PI * 20.0;
    assert!(
        (w_gimbal - w20).abs() < 0.2 * w20,
        "gimbal mode {w_gimbal} rad/s"
    );
    assert!(q_gimbal > 3.0, "gimbal peak ×{q_gimbal}");
    // "The gear stiffness ... causes the torque and shaft velocity to
    // oscillate at high frequency 1200 (rad/sec)": the shaft velocity's
    // peak between 600 and 2000 rad/s within 15 % of 1200.
    assert!(
        (w_gear - 1200.0).abs() < 0.15 * 1200.0,
        "gear mode {w_gear} rad/s"
    );
    assert!(q_gear > 3.0, "gear peak ×{q_gear}");
    // The gimbal static friction holds the nozzle: it comes to rest (the
    // stiction resets its rate to exactly 0) near the command.
    let end = run.y[run.y.len() - 1];
    assert_eq!(end[2], 0.0, "gimbal rate at the end");
    assert!(
        (end[1] - end[0]).abs() < 0.05 * end[0],
        "δ {} vs δc {}",
        end[1],
        end[0]
    );
}

#[test]
fn ema_rudder_25_degree_step_settles_in_about_0_15_s_at_the_50_v_limit() {
    let m = shipped_model("Electro-Mechanical Rudder Actuator, Type-B (feet)");
    let nl = nonlinearities(&[("voltage_limit_v", 50.0)]);
    let cmd = 25f64.to_radians();
    let run = step_response(&m, &nl, cmd, 0.6);
    let vi_site = m
        .physical
        .iter()
        .find(|s| s.point == PhysicalPoint::ControllerOutput)
        .unwrap();
    let vi: Vec<f64> = run
        .x
        .iter()
        .map(|x| {
            x.iter()
                .zip(&vi_site.signal_state)
                .map(|(a, b)| a * b)
                .sum::<f64>()
                + vi_site.signal_input[0] * cmd
        })
        .collect();
    let peak_v = vi.iter().cloned().fold(f64::MIN, f64::max);
    let saturated = vi.iter().filter(|v| v.abs() >= 50.0).count() as f64 * DT;
    // Settling: the last time δ is outside ±5 % of the command.
    let settle = run
        .y
        .iter()
        .rposition(|y| (y[1] - cmd).abs() > 0.05 * cmd)
        .map_or(0.0, |k| (k + 1) as f64 * DT);
    let p = match &m.data.params {
        actemu_models::ActuatorParams::EmaB(p) => *p,
        _ => panic!("the rudder is EMA-B"),
    };
    let shaft = p.nscr * run.x[run.x.len() - 1][0];
    let accel: Vec<f64> = run.y.iter().map(|y| y[3]).collect();
    let (w_res, q_res) = spectral_peak(window(&accel, 0.0, 0.4), 60.0, 400.0);
    eprintln!(
        "rudder, {} sub-steps: controller output peaks at {peak_v:.1} V (beyond 50 V for {saturated:.3} s), settles (±5 %) at {settle:.3} s, resonance {w_res} rad/s = {:.1} Hz (×{q_res:.1}), shaft displacement {shaft:.3} ft",
        run.substeps,
        w_res / (2.0 * std::f64::consts::PI)
    );
    // "The motor voltage momentarily peaks to the 50 volts saturation
    // level": the controller output vi reaches the limit.
    assert!(saturated > 0.0, "vi never reached 50 V (peak {peak_v})");
    // "The system's response time is 0.15 (sec)": settled within ±5 % by
    // 0.15 s ± 50 %.
    assert!((0.075..=0.225).contains(&settle), "settles at {settle} s");
    // "A resonance at approx 22 Hz" (20 Hz in the linear model): the
    // acceleration's spectral peak between 18 and 25 Hz.
    let hz = w_res / (2.0 * std::f64::consts::PI);
    assert!((18.0..=25.0).contains(&hz), "resonance {hz} Hz");
    assert!(q_res > 3.0, "resonance peak ×{q_res}");
    // "The actuator shaft displacement is about 1.5 (in)": the data set is
    // in feet (R = 3.6 ft, so R·25° = 1.57 ft) and the figure's 1.5 reads
    // as feet; within 10 %.
    assert!((shaft - 1.5).abs() < 0.15, "shaft displacement {shaft} ft");
}

/// The Stage-1 step as the seed's figures 3a–3c show it, drawn with
/// actemu-plot: δc and δ, the shaft velocity, the motor speed and δ̈.
/// Rendered to SVG and PNG in the test's scratch directory and checked;
/// with `ACTEMU_UPDATE_DOCS=1` also written to `docs/` for the README.
#[test]
fn stage1_step_renders_as_svg_and_png() {
    use actemu_plot::{Corner, Figure, Marker, Panel, Series};
    let m = shipped_model("Electro-Mechanical Stage-1 Actuator");
    let actemu_models::ActuatorParams::EmaB(p) = m.data.params else {
        panic!("Stage-1 is EMA-B")
    };
    let nl = stage1_nonlinearities();
    let run = step_response(&m, &nl, 2f64.to_radians(), 0.4);
    let lin = step_response(&m, &Nonlinearities::default(), 2f64.to_radians(), 0.4);
    let t = |k: usize| (k + 1) as f64 * DT;
    let series = |label: &str, r: &Run, f: &dyn Fn(&[f64; 4], &[f64]) -> f64| {
        Series::line(
            label,
            r.y.iter()
                .zip(&r.x)
                .enumerate()
                .map(|(k, (y, x))| (t(k), f(y, x))),
        )
    };
    let fig = Figure::new(
        "Stage-1 EMA TVC, 2° step: physical mode (±2 A, 200 ft-lb gimbal / 2 ft-lb screw stiction) vs linear",
        "t (s)",
    )
    .panel(
        Panel::new("gimbal δ (deg)")
            .series(series("δc", &run, &|y, _| y[0].to_degrees()))
            .series(series("δ physical", &run, &|y, _| y[1].to_degrees()))
            .series(series("δ linear", &lin, &|y, _| y[1].to_degrees()))
            .legend(Corner::LowerRight),
    )
    .panel(
        Panel::new("shaft velocity (in/s)")
            .series(series("physical", &run, &|_, x| p.nscr * x[1] * IN_PER_FT))
            .series(series("linear", &lin, &|_, x| p.nscr * x[1] * IN_PER_FT))
            .hline(Marker::new(2.9, "2.9 in/s (seed)"))
            .legend(Corner::UpperRight),
    )
    .panel(
        Panel::new("motor speed (rad/s)")
            .series(series("physical", &run, &|_, x| x[5]))
            .series(series("linear", &lin, &|_, x| x[5]))
            .hline(Marker::new(670.0, "670 rad/s (seed)"))
            .legend(Corner::UpperRight),
    )
    .panel(
        Panel::new("gimbal δ̈ (rad/s²)")
            .series(series("physical", &run, &|y, _| y[3]))
            .legend(Corner::UpperRight),
    )
    .note(format!(
        "data set: actor_models.inp \"Electro-Mechanical Stage-1 Actuator\" (feet); dt = {DT} s, {} sub-step(s)",
        run.substeps
    ))
    .note("current_limit_a = 2, amp_gain_a_per_v = 5, static friction 200 ft-lb (gimbal) / 2 ft-lb (screw), motor Coulomb 0.02 ft-lb");
    let svg = actemu_plot::render_svg(&fig).unwrap();
    for label in [
        "gimbal δ (deg)",
        "shaft velocity (in/s)",
        "motor speed (rad/s)",
        "2.9 in/s (seed)",
    ] {
        assert!(svg.contains(label), "no {label:?} in the SVG");
    }
    assert!(svg.matches("<polyline").count() >= 8, "series missing");
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"));
    let png = dir.join("stage1-physical-step.png");
    actemu_plot::render(&fig, &png).unwrap();
    let bytes = std::fs::read(&png).unwrap();
    assert!(
        bytes.len() > 10_000 && bytes.starts_with(b"\x89PNG"),
        "{} bytes",
        bytes.len()
    );
    if std::env::var_os("ACTEMU_UPDATE_DOCS").is_some_and(|v| v == "1") {
        let docs = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../docs");
        std::fs::write(docs.join("stage1-physical-step.svg"), &svg).unwrap();
        std::fs::copy(&png, docs.join("stage1-physical-step.png")).unwrap();
    }
}
