//! Issue 11 (robustness) for the effects chain and the port sections:
//! every size and value a rig file sets is bounded before anything is
//! allocated, with the bound in the error (file:line:col and key, exit 2),
//! and `actemu check` refuses every limit `actemu run` would refuse, with
//! the same message.

use crate::util::{check_in, cmd, describe, temp_dir, write};

const BASE: &str = r#"[rig]
name = "chain-robust"
rate_hz = 1000

[[actuator]]
name = "a"
model = { file = "models/actor_models.inp", title = "Missile Actuator" }
"#;

/// The `error: rig.toml:<line>:<col>: <key>: …` line of `actemu <verb>` on
/// `text`, which must exit 2; line:col is where `at` last starts in `text`.
fn error_line(case: &str, verb: &str, text: &str, at: &str, key: &str) -> String {
    let dir = temp_dir(&format!("chain-{case}-{verb}"));
    write(&dir, "rig.toml", text);
    let out = if verb == "check" {
        check_in(&dir, "rig.toml")
    } else {
        cmd()
            .current_dir(&dir)
            .args(["run", "rig.toml", "--lockstep", "--duration", "0.01"])
            .output()
            .unwrap()
    };
    assert_eq!(out.status.code(), Some(2), "{case}: {}", describe(&out));
    // The last occurrence: the value under test is written last.
    let i = text
        .rfind(at)
        .unwrap_or_else(|| panic!("{at:?} not in the text"));
    let line = text[..i].matches('\n').count() + 1;
    let col = text[..i].rsplit('\n').next().unwrap().chars().count() + 1;
    let prefix = format!("error: rig.toml:{line}:{col}: {key}: ");
    String::from_utf8_lossy(&out.stderr)
        .lines()
        .find(|l| l.starts_with(&prefix))
        .unwrap_or_else(|| panic!("{case}: no line starting {prefix:?}\n{}", describe(&out)))
        .to_string()
}

#[test]
fn issue11_sizes_and_poisoning_values_are_refused_at_load_with_their_bound() {
    // (case, extra actuator lines, where the error points, key, fragment)
    let failure =
        |params: &str| format!("[[actuator.failure]]\nkind = \"{params}\nstart_s = 0.1\n");
    let cases = [
        (
            "delay",
            "delay = { ticks = 4294967295 }\n".to_string(),
            "4294967295",
            "actuator[0].delay.ticks",
            "plus delay.max_extra_ticks must be <= 65536 (got 4294967295)",
        ),
        (
            "extra",
            "delay = { ticks = 1, max_extra_ticks = 4294967295 }\n".to_string(),
            "4294967295",
            "actuator[0].delay.max_extra_ticks",
            "must be <= 65536 (got 4294967296)",
        ),
        (
            "oscillatory",
            failure("oscillatory\"\namplitude_rad = 0.01\nfrequency_hz = 1e308"),
            "1e308",
            "actuator[0].failure[0].frequency_hz",
            "must be below the Nyquist frequency 1/(2·dt) = 500 (got 1e308)",
        ),
        (
            "drift",
            failure("drift\"\nrate_rad_s = 1e308"),
            "1e308",
            "actuator[0].failure[0].rate_rad_s",
            "= 6.283185307179586 (got 1e308)",
        ),
        (
            "bias",
            "bias_deg = 1e308\n".to_string(),
            "1e308",
            "actuator[0].bias_deg",
            " deg = 1.745329251994",
        ),
        (
            "noise",
            "sensor = { delta = { noise_std = 1e308 } }\n".to_string(),
            "1e308",
            "actuator[0].sensor.delta.noise_std",
            "(got 1e308)",
        ),
        (
            "quantum",
            "sensor = { delta = { quantum = 5e-324 } }\n".to_string(),
            "5e-324",
            "actuator[0].sensor.delta.quantum",
            "= 1e-9 (got 5e-324)",
        ),
    ];
    for (case, extra, at, key, fragment) in cases {
        let text = format!("{BASE}{extra}");
        let line = error_line(case, "check", &text, at, key);
        assert!(line.contains(fragment), "{case}: {line}");
    }
}

#[test]
fn issue11_check_refuses_every_shm_limit_run_refuses_with_the_same_message() {
    // Before: `check` said ok and `run` filled /dev/shm or never ticked.
    for (case, kv, fragment) in [
        (
            "nodes",
            "max_nodes = 1000000000",
            "must be <= 256 (got 1000000000)",
        ),
        (
            "publishers",
            "max_command_publishers = 1000000000",
            "must be <= 64",
        ),
        ("loads", "max_load_torque_publishers = 65", "must be <= 64"),
        (
            "subscribers",
            "max_state_subscribers = 100000",
            "must be <= 64",
        ),
        ("input", "input_buffer_size = 1000000000", "must be <= 4096"),
        ("state", "state_buffer_size = 1000000000", "must be <= 4096"),
        (
            "budget",
            "max_state_subscribers = 64\nstate_buffer_size = 4096",
            "at most 512 MiB are allowed",
        ),
        ("zero", "max_nodes = 0", "must be >= 1 (got 0)"),
    ] {
        let text = format!("{BASE}\n[shm]\n{kv}\n");
        // The key is the last one of `kv`; the error points at its value.
        let last = kv.lines().last().unwrap();
        let (name, value) = last.split_once(" = ").unwrap();
        let key = format!("shm.{name}");
        let at = &text[text.rfind(last).unwrap() + name.len() + 3..];
        let checked = error_line(case, "check", &text, at, &key);
        assert!(checked.contains(fragment), "{case}: {checked}");
        assert!(
            checked.contains(value) || case == "budget",
            "{case}: {checked}"
        );
        let ran = error_line(case, "run", &text, at, &key);
        assert_eq!(checked, ran, "{case}: check and run disagree");
    }
}
