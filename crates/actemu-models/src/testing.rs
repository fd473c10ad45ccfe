//! Test support (feature `testing`): the data sets shipped in
//! `launch-configs/models/*.inp`, built, for the suites of every crate that
//! checks something against all of them.

use crate::{ActuatorData, ActuatorModel, ActuatorParams, Compensator, EmaAParams, read_inp};
use std::path::PathBuf;

/// The shipped models directory, `launch-configs/models`.
pub fn shipped_models_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../launch-configs/models")
}

/// Every shipped data set, built, in file-name then file order; panics on
/// a file that does not read or a data set that does not build.
pub fn shipped_models() -> Vec<ActuatorModel> {
    let dir = shipped_models_dir();
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("inp")))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no .inp in {}", dir.display());
    files
        .iter()
        .flat_map(|f| {
            let inp = read_inp(f).unwrap_or_else(|e| panic!("{e}"));
            inp.data_sets.into_iter().map(move |set| (f.clone(), set))
        })
        .map(|(f, set)| {
            set.build()
                .unwrap_or_else(|e| panic!("{}: {e}", f.display()))
        })
        .collect()
}

/// The shipped data set titled `title`, built; panics if there is none.
pub fn shipped_model(title: &str) -> ActuatorModel {
    shipped_models()
        .into_iter()
        .find(|m| m.title() == title)
        .unwrap_or_else(|| panic!("no shipped data set {title:?}"))
}

/// Made-up EMA A parameters (the seed prints no EMA A data set): a small
/// fin servo in feet and pounds, chosen only to be physical and stable,
/// with (`imd = 1`) or without (`0`) the motor and amplifier lags and the
/// gimbal bearing spring `ksp`.
pub fn made_up_ema_a(imd: f64, ksp: f64) -> ActuatorData {
    ActuatorData {
        title: format!("Made-up EMA A test actuator, Imd = {imd} (not seed data)"),
        comments: vec!["invented for tests".into()],
        params: ActuatorParams::EmaA(EmaAParams {
            imd,
            jm: 2.0e-4,
            kmd: 1.0e-3,
            gt: 1.2,
            n: 50.0,
            km: 2.0e5,
            r: 0.25,
            je: 0.8,
            fv: 5.0,
            ksp,
            gv: 0.01,
            gp: 1000.0,
            kpl: 800.0,
            bi: 0.0,
            kpm: 4.0,
            kv: 0.02,
            ka: 8.0,
            ta: 0.002,
            kt: 0.05,
            rm: 1.5,
            tm: 0.001,
            kemf: 0.05,
        }),
        compensator: Compensator::None,
        source: None,
    }
}
