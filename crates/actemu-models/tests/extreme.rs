//! Robustness of the reader and builders against bad and extreme input
//! (issue 11): extreme but finite parameters never panic and never build a
//! model with non-finite or absurd numbers; the error names the data set,
//! the parameter and its row. Titles are bounded; BOMs, directories,
//! devices and FIFOs are handled.

mod common;

use actemu_models::{
    ActuatorData, ActuatorParams, Compensator, InpErrorKind, MAX_MATRIX_ENTRY, MAX_TITLE_CHARS,
    QdrSystem, Rule, parse_inp, read_inp,
};

/// `d` with parameter `i` set to `v` (its source lines kept).
fn with_param(d: &ActuatorData, i: usize, v: f64) -> ActuatorData {
    let mut values = d.params.values();
    values[i] = v;
    let mut d = d.clone();
    d.params = ActuatorParams::from_values(d.kind(), &values).unwrap();
    d
}

fn line_of(d: &ActuatorData, i: usize) -> usize {
    d.source.as_ref().unwrap().param_lines[i]
}

const EXTREMES: [f64; 6] = [1e300, f64::MAX, 1e-300, 1e-320, 5e-324, 1e30];

#[test]
fn every_parameter_of_every_shipped_set_at_an_extreme_builds_or_is_refused_by_name() {
    let f = common::shipped();
    let (mut built, mut refused, mut discretized) = (0, 0, 0);
    for d in &f.data_sets {
        let specs = d.kind().specs();
        for (i, spec) in specs.iter().enumerate() {
            if spec.rule == Rule::Flag {
                continue;
            }
            for v in EXTREMES {
                let x = with_param(d, i, v);
                match x.build() {
                    Ok(m) => {
                        built += 1;
                        for sys in [&m.ss, &m.float_ss] {
                            for mat in [sys.a(), sys.b(), sys.c(), sys.d()] {
                                assert!(
                                    mat.iter()
                                        .all(|e| e.is_finite() && e.abs() <= MAX_MATRIX_ENTRY),
                                    "{} {}={v}: built with {mat}",
                                    d.title,
                                    spec.symbol
                                );
                            }
                        }
                        let eig = m.eigenvalues();
                        assert!(eig.iter().all(|e| e.re.is_finite() && e.im.is_finite()));
                        // The ZOH either fails with its error or gives
                        // finite matrices: never NaN silently.
                        match m.ss.discretize(1e-3) {
                            Ok(z) => {
                                assert!(
                                    z.phi()
                                        .iter()
                                        .chain(z.gamma().iter())
                                        .all(|e| e.is_finite()),
                                    "{} {}={v}",
                                    d.title,
                                    spec.symbol
                                );
                                discretized += 1;
                            }
                            Err(e) => assert!(e.to_string().contains("zoh"), "{e}"),
                        }
                        if let Ok(g) = m.coupled_system().dc_gain() {
                            assert!(g.iter().all(|e| e.is_finite()));
                        }
                        // The writers never panic on what was built.
                        let qdr = QdrSystem::continuous(m.title(), &[], &m.ss).to_qdr();
                        assert!(!qdr.contains("NaN") && !qdr.contains("Infinity"));
                    }
                    Err(e) => {
                        refused += 1;
                        let msg = e.to_string();
                        assert_eq!(e.title, d.title);
                        // The blamed row is a parameter or compensator row of
                        // this set, in the file.
                        let src = d.source.as_ref().unwrap();
                        assert!(
                            src.param_lines
                                .iter()
                                .chain([&src.compensator_line])
                                .any(|l| e.place.ends_with(&format!(":{l}: "))),
                            "{msg}"
                        );
                        assert!(msg.contains(&d.title), "{msg}");
                        assert!(msg.contains("(got "), "{msg}");
                    }
                }
            }
        }
    }
    println!(
        "extreme parameters: {built} built ({discretized} discretized at 1 ms), {refused} refused"
    );
    assert!(built > 0 && refused > 0, "{built} built, {refused} refused");
}

#[test]
fn an_arm_of_1e300_ft_is_refused_naming_r_and_its_row() {
    let f = common::shipped();
    let d = f.get("Shuttle Elevon Actuator (without filter)").unwrap();
    let i = d
        .kind()
        .specs()
        .iter()
        .position(|s| s.symbol == "R")
        .unwrap();
    let e = with_param(d, i, 1e300).build().unwrap_err();
    assert_eq!(e.what, "R");
    assert_eq!(e.value, 1e300);
    let line = line_of(d, i);
    assert!(
        e.place.ends_with(&format!("actor_models.inp:{line}: ")),
        "{e}"
    );
    let msg = e.to_string();
    assert!(
        msg.contains("Shuttle Elevon Actuator (without filter): R is out of range"),
        "{msg}"
    );
    assert!(!msg.contains("NaN"), "{msg}");
}

#[test]
fn a_subnormal_inertia_is_refused_naming_jl() {
    let f = common::shipped();
    let d = f.get("TVC Engine Actuator Example ...").unwrap();
    let i = d
        .kind()
        .specs()
        .iter()
        .position(|s| s.symbol == "Jl")
        .unwrap();
    let e = with_param(d, i, 1e-320).build().unwrap_err();
    assert_eq!((e.what.as_str(), e.value), ("Jl", 1e-320));
    assert!(e.place.ends_with(&format!(":{}: ", line_of(d, i))), "{e}");
    assert!(e.expectation.contains("non-finite") || e.expectation.contains("1e100"));
}

#[test]
fn an_extreme_compensator_coefficient_is_refused_naming_it_and_the_c_s_row() {
    let f = common::shipped();
    let d = f
        .get("Shuttle Elevon Actuator (with 2nd order filter)")
        .unwrap();
    let Compensator::SecondOrder {
        zeta_n,
        wn_rad_s,
        zeta_d,
        ..
    } = d.compensator
    else {
        panic!("{:?}", d.compensator)
    };
    let mut x = d.clone();
    x.compensator = Compensator::SecondOrder {
        zeta_n,
        wn_rad_s,
        zeta_d,
        wd_rad_s: 1e300,
    };
    let e = x.build().unwrap_err();
    assert_eq!((e.what.as_str(), e.value), ("C(s) wd", 1e300));
    let line = d.source.as_ref().unwrap().compensator_line;
    assert!(e.place.ends_with(&format!(":{line}: ")), "{e}");
    // And the first-order one.
    let d = f
        .get("Shuttle Main Engine Actuator (with 1st order filter)")
        .unwrap();
    let mut x = d.clone();
    x.compensator = Compensator::FirstOrder {
        tau_n_s: 1e300,
        tau_d_s: 1e-300,
    };
    let e = x.build().unwrap_err();
    assert!(e.what.starts_with("C(s) tau_"), "{e}");
}

#[test]
fn an_extreme_value_in_inp_text_is_refused_with_file_line_and_symbol() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../launch-configs/models/actor_models.inp"
    ))
    .unwrap();
    // The first R row of the Elevon set.
    let start = text
        .find("Shuttle Elevon Actuator (without filter)\n!")
        .unwrap();
    let r = start + text[start..].find("\nR ").unwrap() + 1;
    let end = r + text[r..].find('\n').unwrap();
    let line = text[..r].lines().count() + 1;
    let mut bad = text.clone();
    bad.replace_range(
        r..end,
        "R    Moment Arm of Actuator Ram from Gimbal (feet) 1.0E+300",
    );
    let f = parse_inp(&bad, "elevon.inp").unwrap();
    let e = f
        .get("Shuttle Elevon Actuator (without filter)")
        .unwrap()
        .build()
        .unwrap_err();
    assert!(
        e.to_string().starts_with(&format!(
            "elevon.inp:{line}: Shuttle Elevon Actuator (without filter): R is out of range"
        )),
        "{e}"
    );
}

#[test]
fn a_title_longer_than_the_bound_is_refused_at_parse_time() {
    let set = |title: &str| {
        format!(
            "ACTUATOR INPUT DATA ............ HYDRAULIC TYPE B\n{title}\n\
             C(s) Order (---) 0\nKav a (x) 198.329\nKact a (x) 0.09438\nKt a (x) 0.16020E+07\n\
             R a (x) 0.7226\nIe a (x) 268.67\nBe a (x) 1250.0\nKb a (x) 0.0\nKl a (x) 0.204E+07\n\
             Tc a (x) 0.12\nKdpf a (x) 0.26E-03\nKfb a (x) 1.38396\n"
        )
    };
    let ok = "x".repeat(MAX_TITLE_CHARS);
    assert_eq!(
        parse_inp(&set(&ok), "t.inp").unwrap().titles(),
        vec![ok.as_str()]
    );
    let long = "é".repeat(65_536);
    let e = parse_inp(&set(&long), "t.inp").unwrap_err();
    assert_eq!(
        (e.line, e.kind.clone()),
        (2, InpErrorKind::TitleTooLong { chars: 65_536 })
    );
    assert_eq!(
        e.to_string(),
        "t.inp:2: title of 65536 characters is longer than the 256 a title may have"
    );
}

#[test]
fn a_bom_at_the_start_of_an_inp_file_is_accepted() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../launch-configs/models/actor_models.inp"
    );
    let plain = std::fs::read(path).unwrap();
    let dir = std::env::temp_dir().join(format!("actemu-models-bom-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("bom.inp");
    let mut bytes = b"\xEF\xBB\xBF".to_vec();
    bytes.extend_from_slice(&plain);
    std::fs::write(&p, &bytes).unwrap();
    let with_bom = read_inp(&p).unwrap();
    assert_eq!(with_bom.titles(), common::shipped().titles());
    assert!(with_bom.batch.is_some());
    // parse_inp on text that kept its BOM, too.
    let text = format!("\u{feff}{}", String::from_utf8(plain).unwrap());
    assert_eq!(
        parse_inp(&text, "x.inp").unwrap().titles(),
        with_bom.titles()
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_directory_or_a_device_as_the_inp_file_is_refused_naming_it() {
    let e = read_inp("/dev/zero").unwrap_err();
    assert_eq!(
        e.to_string(),
        "/dev/zero:0: cannot read file: not a regular file (it is a character device); give the path of a text file"
    );
    let e = read_inp(env!("CARGO_MANIFEST_DIR")).unwrap_err();
    assert!(e.to_string().contains("(it is a directory)"), "{e}");
}
