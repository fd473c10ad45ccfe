//! The per-tick CSV (`actemu_core::csv_header` / `csv_row`, the one writer
//! that `actemu log csv` uses too) as a [`TickSink`] to a
//! file, stdout or any writer.

use std::io::Write;

use actemu_core::{ChannelInput, ChannelStatus, csv_header, csv_row};

use actemu_core::{SinkError, TickSink};

/// Writes every tick it is given as one CSV row.
pub struct CsvSink<W: Write> {
    out: W,
    line: String,
    dt_s: f64,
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
            rows: 0,
        })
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
        csv_row(&mut self.line, k, k as f64 * self.dt_s, status);
        writeln!(self.out, "{}", self.line)?;
        self.rows += 1;
        Ok(())
    }
}
