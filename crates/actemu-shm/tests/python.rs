//! The Python client (python/actemu_shm.py, iceoryx2 from PyPI) against a
//! real `ShmPort`. Needs the venv at `<repo>/.venv` (or `ACTEMU_PYTHON`):
//! `python3 -m venv .venv && .venv/bin/pip install -r python/requirements.txt`.
//! Without it every test here prints a loud SKIPPED line and passes.

mod common;

use std::collections::HashMap;
use std::mem::{align_of, offset_of, size_of};
use std::path::PathBuf;
use std::process::{Command, Stdio};

use actemu_shm::{
    COMMAND_TYPE_NAME, LOAD_TORQUE_TYPE_NAME, LoadTorque, STATE_TYPE_NAME, ShmLimits, ShmPort,
    State, StateChannel,
};
use actemu_testkit::workspace_root;
use common::*;

fn python() -> Option<PathBuf> {
    actemu_testkit::python(&["iceoryx2"], "python/requirements.txt")
}

fn step_py(py: &PathBuf, args: &[String]) -> Command {
    let mut c = Command::new(py);
    c.arg(workspace_root().join("python/examples/step.py"))
        .args(args);
    c
}

#[test]
fn python_structures_have_the_rust_layout_and_type_names() {
    let Some(py) = python() else { return };
    let out = Command::new(&py)
        .arg(workspace_root().join("python/actemu_shm.py"))
        .arg("--layout-flat")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let got: HashMap<String, String> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .filter_map(|l| l.split_once(' '))
        .map(|(k, v)| (k.to_string(), v.to_string()))
        .collect();
    let mut want: Vec<(String, String)> = Vec::new();
    macro_rules! check {
        ($py:literal, $t:ty, $name:expr, [$($f:ident),*]) => {
            want.push((concat!($py, ".type_name").into(), $name.into()));
            want.push((concat!($py, ".size").into(), size_of::<$t>().to_string()));
            want.push((concat!($py, ".align").into(), align_of::<$t>().to_string()));
            $(want.push((
                concat!($py, ".offset.", stringify!($f)).into(),
                offset_of!($t, $f).to_string(),
            ));)*
        };
    }
    check!(
        "Command",
        actemu_shm::Command,
        COMMAND_TYPE_NAME,
        [seq, t_ns, valid_mask, n_channels, _reserved, values]
    );
    check!(
        "LoadTorque",
        LoadTorque,
        LOAD_TORQUE_TYPE_NAME,
        [seq, t_ns, valid_mask, n_channels, _reserved, values]
    );
    check!(
        "StateChannel",
        StateChannel,
        "actemu.StateChannel.v1",
        [
            cmd_applied,
            load_torque,
            delta,
            delta_dot,
            delta_ddot,
            last_seq,
            flags,
            _reserved
        ]
    );
    check!(
        "State",
        State,
        STATE_TYPE_NAME,
        [tick, t_s, stamp_ns, n_channels, _reserved, channels]
    );
    for (k, v) in &want {
        assert_eq!(got.get(k), Some(v), "python layout fact {k}");
    }
    // Python describes no field Rust lacks.
    assert_eq!(got.len(), want.len(), "python: {got:?}");
}

#[test]
fn python_client_round_trip_step_and_load_torque() {
    let Some(py) = python() else { return };
    let rig = unique_rig("py");
    let mut port = ShmPort::open_or_create(&rig, 4, &ShmLimits::default()).unwrap();
    let mut child = step_py(
        &py,
        &[
            "--rig".into(),
            rig.clone(),
            "--channels".into(),
            "4".into(),
            "--channel".into(),
            "1".into(),
            "--step".into(),
            "0.125".into(),
            "--load-torque".into(),
            "7.5".into(),
            // A count of states, waited for (not a wall-clock window).
            "--states".into(),
            "3".into(),
            "--timeout".into(),
            "60".into(),
            "--expect-echo".into(),
        ],
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    let seen = drive(&mut port, Some(&mut child), |_, exited| exited);
    let out = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "step.py failed: {}\n{stdout}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Python → Rust: exactly the values sent, only the stepped channel.
    assert_eq!(seen.commands, vec![(1, 0.125, 1)]);
    assert_eq!(
        seen.load_torques,
        (0..4).map(|ch| (ch, 7.5, 1)).collect::<Vec<_>>()
    );
    assert!(!seen.totals.has_rejections(), "{:?}", seen.totals);
    // Rust → Python: the echo carried seq and values (checked by
    // --expect-echo) and the stream printed rows.
    assert!(
        stdout.contains("ECHO seq=1 ") && stdout.contains("cmd_applied=0.125 load_torque=7.5"),
        "{stdout}"
    );
    // The 3 states after the echo: one row each (every = 1).
    let rows = stdout
        .lines()
        .skip_while(|l| !l.trim_start().starts_with("tick"))
        .skip(1)
        .count();
    assert_eq!(rows, 3, "state rows printed: {stdout}");
}

#[test]
fn python_client_with_wrong_channel_count_is_refused() {
    let Some(py) = python() else { return };
    let rig = unique_rig("pycount");
    let mut port = ShmPort::open_or_create(&rig, 4, &ShmLimits::default()).unwrap();
    let out = step_py(
        &py,
        &["--rig".into(), rig.clone(), "--channels".into(), "8".into()],
    )
    .output()
    .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("has 4 channels, this client was opened for 8"),
        "{stderr}"
    );
    // The rig is unaffected.
    port.poll(|_| {});
    port.publish_state(0, 0.0, &[Default::default(); 4])
        .unwrap();
}
