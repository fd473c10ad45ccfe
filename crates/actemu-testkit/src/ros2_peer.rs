//! What the ROS 2 test peer (`actemu-ros2-peer`) prints.

use crate::text::f64_from_hex_bits;

/// The stdout of `actemu-ros2-peer` (crates/actemu-ros2/src/bin), line by line, parsed.
///
/// The peer prints one line per message it received or sent; every value is the hex of its
/// `f64::to_bits`, so the parsed values are bit-exact and a test can compare them with a
/// lockstep rig or `actemu sim` with `to_bits`. Lines of other kinds (`LAT`, the peer's
/// own notes) are skipped.
#[derive(Debug, Default, Clone)]
pub struct Ros2PeerLog {
    /// `JS <stamp_ns> <pos…> <vel…> <eff…>` (`/joint_states`): the header stamp and the values,
    /// positions first, then velocities, then efforts.
    pub joint_states: Vec<(i64, Vec<f64>)>,
    /// `DJS <stamp_ns> <names_ok|names_bad> <recv_ns> <7 values per joint…>`
    /// (`/dynamic_joint_states`): the stamp, whether the joint names were in config order,
    /// and the interface values joint by joint.
    pub dynamic_joint_states: Vec<(i64, bool, Vec<f64>)>,
    /// `DIAG <level> <name>` (`/diagnostics`): the status names.
    pub diagnostics: Vec<String>,
    /// `SENT <kind> <i> <values…>`: what the peer published (`cmd`, `named`, `load`), in
    /// the order it sent them.
    pub sent: Vec<(String, Vec<f64>)>,
    /// `CLOCK <ns>` (`/clock`).
    pub clock: Vec<i64>,
}

impl Ros2PeerLog {
    /// Parses the peer's `stdout` for a rig of `n` joints. Panics on a malformed line of a
    /// known kind, or a `DJS` line without 7 values per joint.
    pub fn parse(stdout: &str, n: usize) -> Self {
        let hex = |w: &[&str]| -> Vec<f64> { w.iter().map(|s| f64_from_hex_bits(s)).collect() };
        let mut log = Self::default();
        for l in stdout.lines() {
            let w: Vec<&str> = l.split_whitespace().collect();
            match w.first() {
                Some(&"JS") => log
                    .joint_states
                    .push((w[1].parse().expect("JS stamp"), hex(&w[2..]))),
                Some(&"DJS") => {
                    let v = hex(&w[4..]);
                    assert_eq!(v.len(), 7 * n, "{l}");
                    log.dynamic_joint_states.push((
                        w[1].parse().expect("DJS stamp"),
                        w[2] == "names_ok",
                        v,
                    ));
                }
                Some(&"DIAG") => log.diagnostics.push(w[2].to_string()),
                Some(&"SENT") => log.sent.push((w[1].to_string(), hex(&w[3..]))),
                Some(&"CLOCK") => log.clock.push(w[1].parse().expect("CLOCK ns")),
                _ => {}
            }
        }
        log
    }

    /// Checks the `/clock` the peer received from a lockstep rig that ran `ticks` ticks of
    /// `dt_ns`: more than 50 messages, never going backwards, every one a whole number of
    /// ticks, none past the last tick. `context` is shown with a failure.
    pub fn assert_clock_in_model_time(&self, ticks: u64, dt_ns: i64, context: &str) {
        let c = &self.clock;
        assert!(c.len() > 50, "{} /clock messages\n{context}", c.len());
        assert!(c.windows(2).all(|w| w[1] >= w[0]), "/clock went backwards");
        assert!(c.iter().all(|t| t % dt_ns == 0), "not a multiple of dt");
        let last = *c.last().unwrap();
        assert!(
            last <= ticks as i64 * dt_ns,
            "/clock {last} after tick {ticks}"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_line_kind_parses_bit_exact() {
        let h = |x: f64| format!("{:x}", x.to_bits());
        let djs: Vec<String> = (0..7).map(|i| h(i as f64 * 0.1)).collect();
        let out = format!(
            "JS 1000000 {} {} {}\nDJS 2000000 names_ok 17 {}\nDIAG 0 emu_port\nSENT cmd 0 {}\nCLOCK 3000000\nLAT 5\n",
            h(0.1),
            h(-0.2),
            h(0.0),
            djs.join(" "),
            h(0.05)
        );
        let log = Ros2PeerLog::parse(&out, 1);
        assert_eq!(log.joint_states, [(1_000_000, vec![0.1, -0.2, 0.0])]);
        let (stamp, names_ok, v) = &log.dynamic_joint_states[0];
        assert_eq!(
            (*stamp, *names_ok, v[6].to_bits()),
            (2_000_000, true, (6.0f64 * 0.1).to_bits())
        );
        assert_eq!(log.diagnostics, ["emu_port"]);
        assert_eq!(log.sent, [("cmd".to_string(), vec![0.05])]);
        assert_eq!(log.clock, [3_000_000]);
    }
}
