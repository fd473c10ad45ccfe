//! Shared by the model tests: the shipped data file and a check "to the
//! printed digits".
#![allow(dead_code)]

use actemu_models::{ActuatorModel, InpFile, format_entry, read_inp};

pub fn shipped() -> InpFile {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../launch-configs/models/actor_models.inp"
    );
    read_inp(path).unwrap_or_else(|e| panic!("{e}"))
}

pub fn model(title: &str) -> ActuatorModel {
    let f = shipped();
    let d = f
        .get(title)
        .unwrap_or_else(|| panic!("no data set {title:?}"));
    d.build().unwrap_or_else(|e| panic!("{e}"))
}

/// Checks `actual` against an entry printed in the manual. A 12-digit
/// mantissa (the Flixan `.Qdr` form) must format to exactly the printed
/// text; a mantissa the scan shortened or lengthened must agree to the
/// digits printed.
pub fn assert_printed(what: &str, actual: f64, printed: &str) {
    let (mant, exp) = printed.split_once('E').expect("E form");
    let digits = mant.trim_start_matches('-').trim_start_matches("0.");
    let exp: i32 = exp.parse().unwrap();
    if digits.len() == 12 {
        assert_eq!(
            format_entry(actual).trim(),
            printed,
            "{what}: computed {actual:e}, printed {printed}"
        );
    } else {
        let value: f64 = printed.parse().unwrap();
        let tol = 0.5 * 10f64.powi(exp - digits.len() as i32);
        assert!(
            (actual - value).abs() <= tol * (1.0 + 1e-9),
            "{what}: computed {actual:e}, printed {printed} (±{tol:e})"
        );
    }
}

/// Checks every printed entry of a matrix; `None` marks an entry the scan lost.
pub fn assert_matrix(name: &str, m: &actemu_lti::DMatrix<f64>, printed: &[&[Option<&str>]]) {
    for (i, row) in printed.iter().enumerate() {
        for (j, p) in row.iter().enumerate() {
            if let Some(p) = p {
                assert_printed(&format!("{name}({},{})", i + 1, j + 1), m[(i, j)], p);
            }
        }
    }
}
