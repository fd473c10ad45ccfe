//! `actemu check`: every class of rig-file mistake names file:line:col and
//! the key, says what was expected, and exits non-zero.

use crate::util::{check_in, describe, temp_dir, write};

const BASE: &str = r#"[rig]
name = "t"
rate_hz = 1000

[[actuator]]
name = "a"
model = { file = "models/actor_models.inp", title = "Missile Actuator" }
"#;

/// 1-based line and column of the first occurrence of `needle` in `text`.
fn pos(text: &str, needle: &str) -> (usize, usize) {
    let at = text
        .find(needle)
        .unwrap_or_else(|| panic!("{needle:?} not in the rig text"));
    let before = &text[..at];
    let line = before.matches('\n').count() + 1;
    let col = before[before.rfind('\n').map_or(0, |i| i + 1)..]
        .chars()
        .count()
        + 1;
    (line, col)
}

/// Checks `text` and expects, among the errors, exactly
/// `rig.toml:<line>:<col>: <key>: …<fragment>…` where line:col is where
/// `at` starts in the text.
fn expect_error(case: &str, text: &str, at: &str, key: &str, fragment: &str) {
    let dir = temp_dir(&format!("cli-{case}"));
    write(&dir, "rig.toml", text);
    let out = check_in(&dir, "rig.toml");
    let (line, col) = pos(text, at);
    let prefix = if key.is_empty() {
        format!("error: rig.toml:{line}:{col}: ")
    } else {
        format!("error: rig.toml:{line}:{col}: {key}: ")
    };
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{case}: {}", describe(&out));
    assert!(
        stderr
            .lines()
            .any(|l| l.starts_with(&prefix) && l.contains(fragment)),
        "{case}: expected a line starting {prefix:?} containing {fragment:?}\n{}",
        describe(&out)
    );
    assert!(
        stderr.contains("error: rig.toml has "),
        "{case}: {}",
        describe(&out)
    );
}

fn with_actuator_lines(extra: &str) -> String {
    format!("{BASE}{extra}")
}

#[test]
fn the_base_rig_of_these_tests_passes() {
    let dir = temp_dir("cli-base");
    write(&dir, "rig.toml", BASE);
    let out = check_in(&dir, "rig.toml");
    assert!(out.status.success(), "{}", describe(&out));
    assert!(
        String::from_utf8_lossy(&out.stdout)
            .starts_with("ok: rig.toml: rig \"t\", 1 actuator at 1000 Hz")
    );
}

#[test]
fn an_unknown_key_is_named_with_the_keys_expected() {
    let text = BASE.replace("rate_hz = 1000\n", "rate_hz = 1000\ncolour = \"red\"\n");
    expect_error(
        "unknown-key",
        &text,
        "colour",
        "rig.colour",
        "unknown key `colour`, expected one of `name`, `rate_hz`",
    );
    let text = with_actuator_lines("rate_limt = { rad_s = 1.0 }\n");
    expect_error(
        "unknown-actuator-key",
        &text,
        "rate_limt",
        "actuator[0].rate_limt",
        "unknown key `rate_limt`",
    );
}

#[test]
fn a_wrong_type_says_what_was_expected() {
    let text = BASE.replace("rate_hz = 1000", "rate_hz = \"fast\"");
    expect_error(
        "wrong-type",
        &text,
        "\"fast\"",
        "rig.rate_hz",
        "invalid type: string \"fast\", expected a number",
    );
    let text = with_actuator_lines("allow_unstable = 1\n");
    expect_error(
        "wrong-type-bool",
        &text,
        "1\n",
        "actuator[0].allow_unstable",
        "expected true or false",
    );
}

#[test]
fn a_missing_key_is_named() {
    let text = BASE.replace("name = \"t\"\n", "");
    expect_error(
        "missing-key",
        &text,
        "[rig]",
        "rig.name",
        "missing key `name`",
    );
    let text = with_actuator_lines("timeout = { action = \"hold\" }\n");
    expect_error(
        "missing-nested-key",
        &text,
        "{ action",
        "actuator[0].timeout.after_s",
        "missing key `after_s`",
    );
}

#[test]
fn an_unknown_enum_value_lists_the_choices() {
    let text = with_actuator_lines("timeout = { after_s = 0.1, action = \"explode\" }\n");
    expect_error(
        "bad-variant",
        &text,
        "\"explode\"",
        "actuator[0].timeout.action",
        "unknown variant `explode`, expected one of `hold`, `neutral`, `float`",
    );
}

#[test]
fn a_syntax_error_gives_its_place() {
    let text = BASE.replace("\", title", "\" title");
    expect_error("syntax", &text, "title = \"Missile", "", "expected `,`");
}

#[test]
fn a_model_title_not_in_the_file_lists_the_titles_there() {
    let text = BASE.replace(
        "title = \"Missile Actuator\"",
        "title = \"Missile Actuator B\"",
    );
    expect_error(
        "bad-title",
        &text,
        "\"Missile Actuator B\"",
        "actuator[0].model.title",
        "no data set titled \"Missile Actuator B\" in models/actor_models.inp; expected one of: \"TVC Engine Actuator Example ...\", \"Missile Actuator-A\"",
    );
}

#[test]
fn a_missing_model_file_is_named() {
    let text = BASE.replace("models/actor_models.inp", "models/nope.inp");
    expect_error(
        "missing-file",
        &text,
        "\"models/nope.inp\"",
        "actuator[0].model.file",
        "cannot read the model file models/nope.inp",
    );
}

#[test]
fn an_unstable_model_is_refused_unless_allowed() {
    let text = BASE.replace(
        "\"Missile Actuator\"",
        "\"TVC Engine Actuator Example ...\"",
    );
    expect_error(
        "unstable",
        &text,
        "{ file",
        "actuator[0].model",
        "is unstable: eigenvalues 10.9620-169.5568j",
    );
    expect_error(
        "unstable-hint",
        &text,
        "{ file",
        "actuator[0].model",
        "set allow_unstable = true on this actuator",
    );
    let dir = temp_dir("cli-unstable-allowed");
    write(&dir, "rig.toml", &format!("{text}allow_unstable = true\n"));
    let out = check_in(&dir, "rig.toml");
    assert!(out.status.success(), "{}", describe(&out));
    assert!(String::from_utf8_lossy(&out.stdout).contains("UNSTABLE (allow_unstable)"));
}

#[test]
fn bad_limits_point_at_the_offending_bound() {
    let text = with_actuator_lines("limits = { min_deg = 10, max_deg = -10 }\n");
    expect_error(
        "limits-order",
        &text,
        "-10 }",
        "actuator[0].limits.max_deg",
        "must be greater than actuator[0].limits.min_deg",
    );
    let text = with_actuator_lines("stops = { min_rad = -0.1 }\n");
    expect_error(
        "stops-missing",
        &text,
        "{ min_rad",
        "actuator[0].stops.max_rad",
        "missing key `max_rad` (or `max_deg`)",
    );
    let text = with_actuator_lines("limits = { min_rad = -0.1, min_deg = -5, max_rad = 0.1 }\n");
    expect_error(
        "rad-and-deg",
        &text,
        "-5,",
        "actuator[0].limits.min_deg",
        "give either min_rad or min_deg, not both",
    );
    let text = with_actuator_lines("rate_limit = { rad_s = -1.0 }\n");
    expect_error(
        "rate-negative",
        &text,
        "-1.0",
        "actuator[0].rate_limit.rad_s",
        "must be > 0 (got -1)",
    );
    let text = with_actuator_lines("deadband = { width_deg = -0.5 }\n");
    expect_error(
        "deadband-negative",
        &text,
        "-0.5",
        "actuator[0].deadband.width_deg",
        "must be >= 0",
    );
    let text = with_actuator_lines("timeout = { after_s = 0.1, action = \"neutral\" }\n");
    expect_error(
        "neutral-no-rate",
        &text,
        "\"neutral\"",
        "actuator[0].timeout.action",
        "needs a [rate_limit]",
    );
}

#[test]
fn wrong_failure_fields_are_named_with_the_kinds_own() {
    let text = with_actuator_lines(
        "[[actuator.failure]]\nkind = \"stuck\"\nstart_s = 1.0\nrate_rad_s = 3\n",
    );
    expect_error(
        "failure-extra",
        &text,
        "3\n",
        "actuator[0].failure[0].rate_rad_s",
        "is not a parameter of a stuck failure (its parameters: none)",
    );
    let text = with_actuator_lines(
        "[[actuator.failure]]\nkind = \"oscillatory\"\nstart_tick = 10\namplitude_rad = 0.01\n",
    );
    expect_error(
        "failure-missing",
        &text,
        "[[actuator.failure]]",
        "actuator[0].failure[0].frequency_hz",
        "missing key `frequency_hz` (a oscillatory failure needs: amplitude_rad, frequency_hz)",
    );
    let text = with_actuator_lines("[[actuator.failure]]\nkind = \"melted\"\nstart_s = 1.0\n");
    expect_error(
        "failure-kind",
        &text,
        "\"melted\"",
        "actuator[0].failure[0].kind",
        "unknown variant `melted`",
    );
    let text = with_actuator_lines(
        "[[actuator.failure]]\nkind = \"hardover\"\nstart_s = 1.0\ndirection = \"max\"\n",
    );
    expect_error(
        "hardover-no-stop",
        &text,
        "\"hardover\"",
        "actuator[0].failure[0].kind",
        "needs [stops] or [limits]",
    );
    let text =
        with_actuator_lines("[[actuator.failure]]\nkind = \"stuck\"\nstart_s = 2.0\nend_s = 1.0\n");
    expect_error(
        "failure-end",
        &text,
        "1.0\n",
        "actuator[0].failure[0].end",
        "must be after the start",
    );
    let text = with_actuator_lines(
        "[[actuator.failure]]\nkind = \"intermittent\"\nstart_s = 0\nstart_probability = 1.5\nmin_ticks = 1\nmax_ticks = 2\n",
    );
    expect_error(
        "failure-range",
        &text,
        "1.5",
        "actuator[0].failure[0].start_probability",
        "must be in [0, 1] (got 1.5)",
    );
}

#[test]
fn inline_parameters_are_checked_against_the_type() {
    let inline = "model = { type = \"hydraulic-b\", kav = 198.329, kact = 0.09438, kt = 1.602e6, r = 0.7226, ie = 268.67, be = 1250, kb = 0, kl = 2.04e6, tc = 0.12, kdpf = 0.26e-3, kfb = 1.38396 }";
    let base = BASE.replace(
        "model = { file = \"models/actor_models.inp\", title = \"Missile Actuator\" }",
        inline,
    );
    let dir = temp_dir("cli-inline-ok");
    write(&dir, "rig.toml", &base);
    let out = check_in(&dir, "rig.toml");
    assert!(out.status.success(), "{}", describe(&out));
    let text = base.replace("kfb = 1.38396", "kfbb = 1.38396");
    expect_error(
        "inline-unknown",
        &text,
        "kfbb",
        "actuator[0].model.kfbb",
        "unknown key `kfbb` for a hydraulic-b model, expected one of: type, title, compensator, kav",
    );
    expect_error(
        "inline-missing",
        &text,
        "{ type",
        "actuator[0].model.kfb",
        "missing key `kfb` (Kfb: Position Feedback Gain, rad/feet)",
    );
    let text = base.replace("kfb = 1.38396", "kfb = -1.38396");
    expect_error(
        "inline-nonphysical",
        &text,
        "kfb =",
        "actuator[0].model.kfb",
        "Kfb must be > 0 (got -1.38396)",
    );
    let text = base.replace("hydraulic-b", "hydraulic-c");
    expect_error(
        "inline-type",
        &text,
        "\"hydraulic-c\"",
        "actuator[0].model.type",
        "unknown model type \"hydraulic-c\", expected one of simple, hydraulic-a, hydraulic-b, ema-a, ema-b",
    );
    let text = base.replace(" }", ", compensator = [3, 1] }");
    expect_error(
        "inline-compensator",
        &text,
        "[3, 1]",
        "actuator[0].model.compensator",
        "expected [0], [1, tau_n, tau_d] or [2, zeta_n, wn, zeta_d, wd]",
    );
    let text = BASE.replace(
        "title = \"Missile Actuator\"",
        "title = \"Missile Actuator\", kav = 1",
    );
    expect_error(
        "file-and-params",
        &text,
        "kav",
        "actuator[0].model.kav",
        "unknown key `kav` for a model read from a file",
    );
}

#[test]
fn rig_level_values_are_checked() {
    let text = BASE.replace("rate_hz = 1000", "rate_hz = 3000");
    expect_error(
        "rate-ns",
        &text,
        "3000",
        "rig.rate_hz",
        "must give a whole number of nanoseconds per tick",
    );
    let text = BASE.replace("name = \"t\"", "name = \"a/b\"");
    expect_error(
        "rig-name",
        &text,
        "\"a/b\"",
        "rig.name",
        "is not a valid rig name",
    );
    let text = format!(
        "{BASE}\n[[actuator]]\nname = \"a\"\nmodel = {{ file = \"models/actor_models.inp\", title = \"Missile Actuator\" }}\n"
    );
    let second = text.rfind("\"a\"").unwrap();
    let dir = temp_dir("cli-dup");
    write(&dir, "rig.toml", &text);
    let out = check_in(&dir, "rig.toml");
    let line = text[..second].matches('\n').count() + 1;
    assert!(
        String::from_utf8_lossy(&out.stderr).contains(&format!("rig.toml:{line}:8: actuator[1].name: actuator name \"a\" is already used by actuator[0]")),
        "{}",
        describe(&out)
    );
    let text = BASE.replace(
        "rate_hz = 1000\n",
        "rate_hz = 1000\n[rig.realtime]\npriority = 120\n",
    );
    expect_error(
        "priority",
        &text,
        "120",
        "rig.realtime.priority",
        "must be a SCHED_FIFO priority in 1..=99 (got 120)",
    );
    let text = BASE.replace(
        "rate_hz = 1000\n",
        "rate_hz = 1000\n[rig.realtime]\ncpu_latency_us = -1\n",
    );
    expect_error(
        "cpu_latency_us",
        &text,
        "-1",
        "rig.realtime.cpu_latency_us",
        "must be a latency in 0..=2147483647 µs (got -1)",
    );
}

#[test]
fn transports_not_in_this_build_are_refused_by_name() {
    #[cfg(not(feature = "can"))]
    {
        let text = format!("{BASE}\n[can]\ninterface = \"vcan0\"\n");
        expect_error(
            "can",
            &text,
            "[can]",
            "can",
            "the [can] transport is not available in this build",
        );
    }
    #[cfg(not(feature = "ros2"))]
    {
        let text = format!("{BASE}\n[ros2]\ndomain_id = 3\n");
        expect_error(
            "ros2",
            &text,
            "[ros2]",
            "ros2",
            "the [ros2] transport is not available in this build",
        );
    }
    // MCAP keys are checked with their place.
    let text = format!("{BASE}\n[log]\nformat = \"mcap\"\nchunk_size_bytes = 777\n");
    expect_error(
        "mcap-chunk",
        &text,
        "777",
        "log.chunk_size_bytes",
        "must be in 4096..=268435456 (got 777)",
    );
    let text = format!("{BASE}\n[log]\ncompression = \"gzip\"\n");
    expect_error(
        "mcap-compression",
        &text,
        "\"gzip\"",
        "log.compression",
        "expected \"zstd\", \"lz4\" or \"none\", got \"gzip\"",
    );
}

#[test]
fn every_error_of_a_file_is_listed() {
    let text = with_actuator_lines(
        "limits = { min_deg = 10, max_deg = -10 }\nrate_limit = { rad_s = 0 }\n\n[[actuator]]\nname = \"b\"\nmodel = { file = \"models/actor_models.inp\", title = \"Nope\" }\n",
    );
    let dir = temp_dir("cli-many");
    write(&dir, "rig.toml", &text);
    let out = check_in(&dir, "rig.toml");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2));
    let errors = stderr
        .lines()
        .filter(|l| l.starts_with("error: rig.toml:"))
        .count();
    assert_eq!(errors, 3, "{}", describe(&out));
    assert!(stderr.contains("error: rig.toml has 3 errors"));
}

#[test]
fn a_missing_rig_file_is_an_error_not_a_panic() {
    let dir = temp_dir("cli-no-file");
    let out = check_in(&dir, "nope.toml");
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr)
            .starts_with("error: nope.toml: cannot read the rig file")
    );
}

#[test]
fn physical_mode_mistakes_name_their_line_and_key() {
    let phys =
        |table: &str| with_actuator_lines(&format!("mode = \"physical\"\nphysical = {table}\n"));
    expect_error(
        "phys-unknown",
        &phys("{ hinge_colomb = 5.0 }"),
        "hinge_colomb",
        "actuator[0].physical.hinge_colomb",
        "unknown physical-mode parameter \"hinge_colomb\" (known: hinge_coulomb, hinge_coulomb_band",
    );
    expect_error(
        "phys-type",
        &phys("{ hinge_coulomb = \"lots\" }"),
        "\"lots\"",
        "actuator[0].physical.hinge_coulomb",
        "invalid type",
    );
    expect_error(
        "phys-nan",
        &phys("{ hinge_coulomb = nan }"),
        "nan",
        "actuator[0].physical.hinge_coulomb",
        "must be a finite number",
    );
    expect_error(
        "phys-negative",
        &phys("{ hinge_coulomb = -1.0, hinge_coulomb_band = 0.01 }"),
        "hinge_coulomb = -1.0",
        "actuator[0].physical.hinge_coulomb",
        "hinge_coulomb must be finite and > 0 (0 is off) (got -1)",
    );
    // The plant cannot be built: a default left in force is named at the table.
    expect_error(
        "phys-band",
        &phys("{ hinge_coulomb = 5.0 }"),
        "{ hinge_coulomb = 5.0 }",
        "actuator[0].physical.hinge_coulomb_band",
        "must be finite and > 0 when hinge_coulomb is on",
    );
    expect_error(
        "phys-on-linear",
        &with_actuator_lines("physical = { hinge_coulomb = 5.0 }\n"),
        "{ hinge_coulomb = 5.0 }",
        "actuator[0].physical",
        "needs mode = \"physical\"",
    );
    expect_error(
        "phys-mode",
        &with_actuator_lines("mode = \"fast\"\n"),
        "\"fast\"",
        "actuator[0].mode",
        "unknown variant `fast`, expected one of `linear`, `nonlinear`, `physical`",
    );
}

#[test]
fn nonlinear_is_taken_as_the_physical_mode_and_check_prints_it() {
    let dir = temp_dir("cli-nonlinear-alias");
    write(
        &dir,
        "rig.toml",
        &with_actuator_lines(
            "mode = \"nonlinear\"\n[actuator.physical]\nhinge_coulomb = 2\nhinge_coulomb_band = 0.01\n",
        ),
    );
    let out = check_in(&dir, "rig.toml");
    assert!(out.status.success(), "{}", describe(&out));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("mode physical: ")
            && stdout.contains(" sub-step")
            && stdout.contains("hinge_coulomb=2 hinge_coulomb_band=0.01"),
        "{stdout}"
    );
}
