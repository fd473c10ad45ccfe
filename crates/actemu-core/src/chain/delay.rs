//! Stage 9: the transport delay, with the `delayed` failure's extra ticks.

use crate::config::TransportDelay;

/// A pre-allocated ring of the last `ticks + max_extra_ticks + 1` commands.
#[derive(Debug, Clone)]
pub(crate) struct DelayLine {
    line: Vec<f64>,
    head: usize,
    ticks: u32,
    max_extra: u32,
    /// The `delayed` failure's extra ticks (0 = none).
    pub(crate) extra: u32,
}

impl DelayLine {
    /// A line full of `initial` (allocates; the tick never does).
    pub(crate) fn new(cfg: TransportDelay, initial: f64) -> DelayLine {
        let len = (cfg.ticks + cfg.max_extra_ticks) as usize + 1;
        DelayLine {
            line: vec![initial; len],
            head: 0,
            ticks: cfg.ticks,
            max_extra: cfg.max_extra_ticks,
            extra: 0,
        }
    }

    /// The most extra delay the line has room for, ticks.
    pub(crate) fn max_extra(&self) -> u32 {
        self.max_extra
    }

    /// Pushes `cmd` and returns the command of `ticks + extra` ticks ago.
    #[inline]
    pub(crate) fn apply(&mut self, cmd: f64) -> f64 {
        let len = self.line.len();
        // A line of one holds no past: the command goes straight through.
        if len == 1 {
            return cmd;
        }
        // Wrap by compare, not `%`: a division per tick per channel is measurable.
        self.head += 1;
        if self.head == len {
            self.head = 0;
        }
        self.line[self.head] = cmd;
        let delay = (self.ticks + self.extra) as usize;
        let read = if self.head >= delay {
            self.head - delay
        } else {
            self.head + len - delay
        };
        self.line[read]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delay_line_returns_the_command_of_ticks_plus_extra_ago() {
        let cfg = TransportDelay {
            ticks: 2,
            max_extra_ticks: 1,
        };
        let mut d = DelayLine::new(cfg, 0.0);
        let out: Vec<f64> = (1..=4).map(|v| d.apply(v as f64)).collect();
        assert_eq!(out, [0.0, 0.0, 1.0, 2.0]);
        d.extra = 1;
        assert_eq!(d.apply(5.0), 2.0);
    }

    #[test]
    fn a_line_without_delay_passes_the_command_through() {
        let mut d = DelayLine::new(TransportDelay::default(), 0.0);
        assert_eq!(d.apply(3.0), 3.0);
    }
}
