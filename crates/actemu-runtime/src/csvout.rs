//! The per-tick CSV (`actemu_core::csv_header` / `csv_row`, the one writer
//! that `actemu log csv` uses too) as a [`TickSink`] to a
//! file, stdout or any writer.

use std::io::Write;

use actemu_core::{
    ChannelInput, ChannelStatus, Rig, csv_header, csv_row, csv_state_cells, csv_state_columns,
};

use actemu_core::{SinkError, TickSink};

/// Writes every tick it is given as one CSV row.
pub struct CsvSink<W: Write> {
    out: W,
    line: String,
    dt_s: f64,
    /// Whether rows carry the plant states (`sim --states`).
    states: bool,
    /// Rows written.
    pub rows: u64,
}

impl<W: Write> std::fmt::Debug for CsvSink<W> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CsvSink").field("rows", &self.rows).finish()
    }
}

impl<W: Write> CsvSink<W> {
    /// Writes the header for `names` to `out`; rows follow, `t = tick·dt_s`.
    pub fn new(mut out: W, names: &[String], dt_s: f64) -> std::io::Result<CsvSink<W>> {
        writeln!(out, "{}", csv_header(names))?;
        Ok(CsvSink {
            out,
            line: String::new(),
            dt_s,
            states: false,
            rows: 0,
        })
    }

    /// Like [`CsvSink::new`], with every model state as a column after the
    /// usual ones (`sim --states`): `states[i]` names channel `i`'s states
    /// in model order. Rows are written with [`CsvSink::tick_with_states`].
    pub fn with_states(
        mut out: W,
        names: &[String],
        states: &[Vec<String>],
        dt_s: f64,
    ) -> std::io::Result<CsvSink<W>> {
        let mut h = csv_header(names);
        for (n, s) in names.iter().zip(states) {
            csv_state_columns(&mut h, n, s);
        }
        writeln!(out, "{h}")?;
        Ok(CsvSink {
            out,
            line: String::new(),
            dt_s,
            states: true,
            rows: 0,
        })
    }

    /// Writes tick `k`'s row from `status` and, if the sink was made
    /// [`with_states`](CsvSink::with_states), every channel's plant state
    /// from `rig` (as it is after the tick).
    pub fn tick_with_states(
        &mut self,
        k: u64,
        status: &[ChannelStatus],
        rig: &Rig,
    ) -> std::io::Result<()> {
        csv_row(&mut self.line, k, k as f64 * self.dt_s, status);
        if self.states {
            for i in 0..rig.n_channels() {
                csv_state_cells(&mut self.line, rig.state(i).unwrap_or_default());
            }
        }
        writeln!(self.out, "{}", self.line)?;
        self.rows += 1;
        Ok(())
    }

    /// Flushes and gives the writer back.
    pub fn finish(mut self) -> std::io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

impl<W: Write> TickSink for CsvSink<W> {
    fn tick(
        &mut self,
        k: u64,
        _inputs: &[ChannelInput],
        status: &[ChannelStatus],
    ) -> Result<(), SinkError> {
        if self.states {
            // The trait does not see the plant: a row without its state
            // cells would not match the header.
            return Err("a CSV sink with state columns is written with tick_with_states".into());
        }
        csv_row(&mut self.line, k, k as f64 * self.dt_s, status);
        writeln!(self.out, "{}", self.line)?;
        self.rows += 1;
        Ok(())
    }
}
