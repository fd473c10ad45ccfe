//! Test support (feature `testing`): the data sets shipped in
//! `launch-configs/models/*.inp`, built, for the suites of every crate that
//! checks something against all of them.

use crate::{ActuatorModel, read_inp};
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
