//! Applied-input profiles for `actemu sim`.

/// The inputs a run applied, as an `actemu sim --profile` CSV: a `t` column, then
/// `<actuator>.cmd` for every actuator, then `<actuator>.tl` for every actuator.
///
/// A row holds the cells that changed at time `t` (sample and hold: an empty cell keeps the
/// last value). A test that rebuilds the inputs a transport applied (from the echoed
/// sequence numbers and sampled load torques) writes them here, runs `actemu sim` on the
/// profile and compares its δ, δ̇, δ̈ with what the transport delivered, bit for bit. Values
/// are written with `{}` (Rust's shortest round-trip form), so `sim` reads back the very
/// same `f64`.
#[derive(Debug, Clone)]
pub struct Profile {
    n: usize,
    text: String,
}

impl Profile {
    /// An empty profile (the header only) for `actuators`, in rig order.
    pub fn new<S: AsRef<str>>(actuators: &[S]) -> Self {
        let mut text = String::from("t");
        for suffix in ["cmd", "tl"] {
            for a in actuators {
                text.push_str(&format!(",{}.{suffix}", a.as_ref()));
            }
        }
        text.push('\n');
        Self {
            n: actuators.len(),
            text,
        }
    }

    /// Appends the row at `t_s`: one command and one load-torque cell per actuator, `None`
    /// for an empty cell. Panics unless both slices have one entry per actuator.
    pub fn row(&mut self, t_s: f64, cmd: &[Option<f64>], tl: &[Option<f64>]) {
        assert_eq!(cmd.len(), self.n, "one command cell per actuator");
        assert_eq!(tl.len(), self.n, "one load-torque cell per actuator");
        self.text.push_str(&format!("{t_s}"));
        for v in cmd.iter().chain(tl) {
            self.text.push(',');
            if let Some(v) = v {
                self.text.push_str(&format!("{v}"));
            }
        }
        self.text.push('\n');
    }

    /// The CSV text.
    pub fn text(&self) -> &str {
        &self.text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profile_writes_commands_then_load_torques_with_empty_cells_held() {
        let mut p = Profile::new(&["a", "b"]);
        p.row(0.0, &[Some(0.1), None], &[None, None]);
        p.row(0.25, &[None, Some(-0.2)], &[Some(300.0), Some(0.5)]);
        assert_eq!(
            p.text(),
            "t,a.cmd,b.cmd,a.tl,b.tl\n0,0.1,,,\n0.25,,-0.2,300,0.5\n"
        );
    }

    #[test]
    fn profile_values_read_back_bit_for_bit() {
        let v = 0.1f64 + 0.2;
        let mut p = Profile::new(&["a"]);
        p.row(1e-3 * 7.0, &[Some(v)], &[None]);
        let cell: f64 = p
            .text()
            .lines()
            .nth(1)
            .unwrap()
            .split(',')
            .nth(1)
            .unwrap()
            .parse()
            .unwrap();
        assert_eq!(cell.to_bits(), v.to_bits());
    }
}
