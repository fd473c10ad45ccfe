//! `actemu plot`: the pictures are rendered, read back (SVG text, PNG
//! decoded) and checked for their axes, series and annotations, and the
//! annotations against `actemu model show`'s numbers.

use std::path::{Path, PathBuf};

use actemu_models::read_inp;

use crate::util::{cmd, describe, models_inp, ok, root, temp_dir, write};

const ELEVON: &str = "Shuttle Elevon Actuator (with 2nd order filter)";
const ELEVON_BARE: &str = "Shuttle Elevon Actuator (without filter)";

/// `actemu plot <args>` from `dir`, which must succeed; the picture's path.
fn plot(dir: &Path, args: &[&str], out: &str) -> PathBuf {
    let o = cmd()
        .current_dir(dir)
        .arg("plot")
        .args(args)
        .args(["-o", out])
        .output()
        .unwrap();
    assert!(o.status.success(), "plot {args:?}: {}", describe(&o));
    assert!(String::from_utf8_lossy(&o.stderr).contains(&format!("plot: wrote {out}")));
    dir.join(out)
}

/// The text lines of an SVG (plotters writes each text's content on its own line).
fn svg_texts(path: &Path) -> Vec<String> {
    let svg = std::fs::read_to_string(path).unwrap();
    assert!(svg.starts_with("<svg"), "{}", &svg[..svg.len().min(80)]);
    svg.lines()
        .map(str::trim)
        .filter(|l| !l.starts_with('<'))
        .map(str::to_string)
        .collect()
}

fn has(texts: &[String], needle: &str) -> bool {
    texts.iter().any(|t| t.contains(needle))
}

/// Width and height of a PNG, and whether it has more than one colour.
fn png_size(path: &Path) -> (u32, u32, bool) {
    let decoder = png::Decoder::new(std::fs::File::open(path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let px = &buf[..info.buffer_size()];
    let first = &px[..3];
    let varied = px.chunks(3).any(|p| p != first);
    (info.width, info.height, varied)
}

/// The number after `key` in `text` (up to the next space).
fn number_after(text: &str, key: &str) -> f64 {
    let rest = &text[text
        .find(key)
        .unwrap_or_else(|| panic!("no {key:?} in {text}"))
        + key.len()..];
    rest.trim_start()
        .split(' ')
        .next()
        .unwrap()
        .trim_end_matches(',')
        .parse()
        .unwrap_or_else(|e| panic!("{key:?} in {text}: {e}"))
}

#[test]
fn bode_of_the_elevon_with_and_without_its_notch_annotates_bandwidth_and_margins() {
    let dir = temp_dir("plot-bode");
    let inp = models_inp();
    let inp = inp.to_str().unwrap();
    let svg = plot(
        &dir,
        &["bode", inp, "-t", ELEVON_BARE, "-t", ELEVON],
        "bode.svg",
    );
    let t = svg_texts(&svg);
    for label in ["|δ/δc| (dB)", "∠δ/δc (°)", "ω (rad/s)", ELEVON, ELEVON_BARE] {
        assert!(has(&t, label), "no {label:?} in {t:?}");
    }
    // Decades on the log axis.
    for d in ["1", "10", "100"] {
        assert!(t.iter().any(|x| x == d), "no decade {d}");
    }
    // Each model's bandwidth is model show's, drawn and noted.
    for title in [ELEVON_BARE, ELEVON] {
        let show = ok(&["model", "show", inp, "-t", title]);
        let bw = number_after(&show, "Bandwidth (-3 dB of delta/delta_c):");
        let note = t
            .iter()
            .find(|x| x.starts_with(&format!("{title}:")))
            .unwrap();
        let noted = number_after(note, "bandwidth (−3 dB)");
        assert!(
            (noted - bw).abs() < 0.006,
            "{title}: noted {noted}, model show {bw}"
        );
        assert!(has(
            &t,
            &format!("−3 dB {:.1} Hz", bw / std::f64::consts::TAU)
        ));
    }
    // The margins of the unity-feedback loop are finite and noted.
    let notes = t.join(" ");
    assert_eq!(notes.matches("GM ").count(), 2, "{notes}");
    assert_eq!(notes.matches("PM ").count(), 2, "{notes}");
    // The notch lowers the bandwidth and the phase margin.
    let pm: Vec<f64> = notes
        .split("PM ")
        .skip(1)
        .map(|s| s.split('°').next().unwrap().parse().unwrap())
        .collect();
    assert!(pm[1] < pm[0] && pm[1] > 0.0, "{pm:?}");

    let png = plot(&dir, &["bode", inp, "-t", ELEVON], "bode.png");
    let (w, h, varied) = png_size(&png);
    // Two panels of 320 px, a title, two lines of notes.
    assert_eq!((w, h), (1000, 34 + 2 * 320 + 2 * 20 + 8));
    assert!(varied);
}

#[test]
fn step_of_a_rig_draws_one_curve_per_distinct_model_with_model_shows_metrics() {
    let dir = temp_dir("plot-step");
    let rig = root().join("launch-configs/shuttle-elevons.toml");
    let svg = plot(&dir, &["step", rig.to_str().unwrap()], "step.svg");
    let t = svg_texts(&svg);
    assert!(has(&t, "t (s)") && has(&t, "δ (rad) for δc = 1 rad"));
    // Four actuators of one model: one curve.
    let label = format!("elevon_lo and 3 more: {ELEVON}");
    assert!(has(&t, &label), "{t:?}");
    let svg_text = std::fs::read_to_string(&svg).unwrap();
    // The curve and its legend swatch, the ±2 % lines.
    assert!(svg_text.matches("<polyline").count() >= 2);
    let show = ok(&[
        "model",
        "show",
        models_inp().to_str().unwrap(),
        "-t",
        ELEVON,
    ]);
    let notes = t.join(" ");
    for (mine, theirs) in [
        ("rise (10-90 %)", "rise (10-90 %)"),
        ("overshoot", "overshoot"),
        ("settling (2 %)", "settling (2 %)"),
    ] {
        let a = number_after(&notes, mine);
        let b = number_after(&show, theirs);
        assert!(
            (a - b).abs() <= 1e-4 * b.abs().max(1.0),
            "{mine}: plot {a}, model show {b}"
        );
    }
    // --actuator picks one; a wrong name is refused.
    let svg = plot(
        &dir,
        &["step", rig.to_str().unwrap(), "--actuator", "elevon_ri"],
        "one.svg",
    );
    assert!(has(&svg_texts(&svg), &format!("elevon_ri: {ELEVON}")));
    let o = cmd()
        .current_dir(&dir)
        .args([
            "plot",
            "step",
            rig.to_str().unwrap(),
            "-a",
            "nope",
            "-o",
            "x.svg",
        ])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(
        describe(&o).contains("no actuator named \"nope\""),
        "{}",
        describe(&o)
    );
}

#[test]
fn pzmap_of_the_notched_elevon_shows_the_notch_zeros() {
    let dir = temp_dir("plot-pzmap");
    let inp = models_inp();
    // The notch numerator s² + 2·0.015·65 s + 65² (the data set's C(s)).
    let m = read_inp(&inp)
        .unwrap()
        .get(ELEVON)
        .unwrap()
        .build()
        .unwrap();
    let zeros = m.coupled_system().zeros(0, 0).unwrap();
    let (zeta, wn) = (0.015f64, 65.0f64);
    let want = (-zeta * wn, wn * (1.0 - zeta * zeta).sqrt());
    assert!(
        zeros
            .iter()
            .any(|z| (z.re - want.0).abs() < 1e-6 * wn && (z.im - want.1).abs() < 1e-6 * wn),
        "{zeros:?}"
    );
    let svg = plot(
        &dir,
        &["pzmap", inp.to_str().unwrap(), "-t", ELEVON],
        "pz.svg",
    );
    let t = svg_texts(&svg);
    for label in [
        "Re (rad/s)",
        "Im (rad/s)",
        &format!("{ELEVON} poles"),
        &format!("{ELEVON} zeros"),
    ] {
        assert!(has(&t, label), "no {label:?} in {t:?}");
    }
    let notes = t.join(" ");
    assert!(notes.contains("-1.0±65.0j"), "{notes}");
    let svg_text = std::fs::read_to_string(&svg).unwrap();
    // 6 poles (×: two lines each) and 3 zeros (○), plus legend marks.
    assert!(svg_text.matches("<circle").count() > 3);
    // --radius leaves the far poles out and says so.
    let svg = plot(
        &dir,
        &[
            "pzmap",
            inp.to_str().unwrap(),
            "-t",
            ELEVON,
            "--radius",
            "50",
        ],
        "near.svg",
    );
    assert!(
        svg_texts(&svg)
            .join(" ")
            .contains("beyond |s| = 50 rad/s not drawn")
    );
}

/// A rudder rig with a rate limit, so a step is rate limited for a while.
fn rudder_log(dir: &Path) -> (PathBuf, PathBuf) {
    let rig = write(
        dir,
        "rudder.toml",
        "[rig]\nname = \"plot-rudder\"\nrate_hz = 1000\n[[actuator]]\nname = \"rudder\"\nmodel = { file = \"models/actor_models.inp\", title = \"Electro-Mechanical Rudder Actuator, Type-B (feet)\" }\nrate_limit = { deg_s = 60.0 }\n[[actuator]]\nname = \"elevon\"\nmodel = { file = \"models/actor_models.inp\", title = \"Shuttle Elevon Actuator (without filter)\" }\n",
    );
    let profile = write(
        dir,
        "p.csv",
        "t,rudder.cmd,rudder.tl,elevon.cmd\n0,0.2,0,0.01\n0.3,-0.1,500,\n",
    );
    let o = cmd()
        .current_dir(dir)
        .arg("sim")
        .arg(&rig)
        .arg("--profile")
        .arg(&profile)
        .args([
            "--duration",
            "0.6",
            "--states",
            "--log",
            "run.mcap",
            "--out",
            "run.csv",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", describe(&o));
    (dir.join("run.mcap"), dir.join("run.csv"))
}

#[test]
fn plot_of_a_log_has_one_panel_per_signal_and_the_flag_bands() {
    let dir = temp_dir("plot-log");
    rudder_log(&dir);
    let svg = plot(&dir, &["run.mcap"], "run.svg");
    let t = svg_texts(&svg);
    for label in [
        "δc (rad)",
        "δ (rad)",
        "dδ/dt (rad/s)",
        "d²δ/dt² (rad/s²)",
        "TL (model torque unit)",
        "t (s)",
        "rudder",
        "elevon",
        "rudder: rate_limited",
        "run.mcap (600 ticks, dt = 0.001 s)",
    ] {
        assert!(has(&t, label), "no {label:?} in {t:?}");
    }
    // The elevon is never rate limited: no band of it.
    assert!(!has(&t, "elevon: rate_limited"));
    // 5 panels × 2 actuators, each a line and a legend swatch.
    let svg_text = std::fs::read_to_string(&svg).unwrap();
    assert!(
        svg_text.matches("<polyline").count() >= 20,
        "{}",
        svg_text.matches("<polyline").count()
    );

    // One actuator, two signals, as PNG: 2 panels of 240 px.
    let png = plot(
        &dir,
        &[
            "run.mcap",
            "-a",
            "rudder",
            "-s",
            "delta",
            "-s",
            "cmd_applied",
            "--to",
            "0.2",
        ],
        "run.png",
    );
    let (w, h, varied) = png_size(&png);
    assert_eq!((w, h), (1000, 34 + 2 * 240 + 8));
    assert!(varied);
    let svg = plot(
        &dir,
        &["run.mcap", "-a", "rudder", "-s", "delta", "--no-flags"],
        "noflags.svg",
    );
    assert!(!has(&svg_texts(&svg), "rate_limited"));
}

#[test]
fn plot_of_a_states_csv_finds_a_state_by_the_beginning_of_its_name() {
    let dir = temp_dir("plot-csv");
    rudder_log(&dir);
    let svg = plot(
        &dir,
        &[
            "run.csv",
            "-a",
            "rudder",
            "-s",
            "delta",
            "-s",
            "Motor Rot Rate",
        ],
        "states.svg",
    );
    let t = svg_texts(&svg);
    assert!(has(&t, "Motor Rot Rate (mu-dot), (radian/sec)"), "{t:?}");
    assert!(has(&t, "δ (rad)") && has(&t, "rate_limited"));
    // Mistakes name what there is.
    let fails = |args: &[&str]| {
        let o = cmd()
            .current_dir(&dir)
            .arg("plot")
            .args(args)
            .args(["-o", "x.svg"])
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{}", describe(&o));
        describe(&o)
    };
    let e = fails(&["run.csv", "-s", "Gimbal"]);
    assert!(e.contains("begins several signals"), "{e}");
    let e = fails(&["run.csv", "-s", "cmd"]);
    assert!(
        e.contains("no signal \"cmd\"") && e.contains("delta_dot"),
        "{e}"
    );
    let e = fails(&["run.csv", "-a", "aileron"]);
    assert!(
        e.contains("no actuator named \"aileron\"") && e.contains("rudder, elevon"),
        "{e}"
    );
    let o = cmd()
        .current_dir(&dir)
        .args(["plot", "run.csv", "-o", "x.jpg"])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(describe(&o).contains(".svg or .png"), "{}", describe(&o));
}
