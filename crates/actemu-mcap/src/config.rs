//! The rig TOML's `[log]` section.

use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Chunk compression of the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LogCompression {
    /// zstd, single-threaded (the default, at level 1). On a 2-core
    /// machine multi-threaded zstd is slower than one thread and steals the
    /// real-time thread's core. The recorder thread writes LZ4 chunks
    /// instead while its ring is more than half full, and zstd again below
    /// an eighth ([`LogWriter::fall_back_on_backlog`](crate::LogWriter::fall_back_on_backlog)).
    #[default]
    Zstd,
    /// LZ4 frame compression (cheaper per byte, files about 12 % larger
    /// than zstd level 1 on tick data).
    Lz4,
    /// No compression.
    None,
}

impl LogCompression {
    /// The MCAP crate's setting.
    pub fn to_mcap(self) -> Option<mcap::Compression> {
        match self {
            LogCompression::Zstd => Some(mcap::Compression::Zstd),
            LogCompression::Lz4 => Some(mcap::Compression::Lz4),
            LogCompression::None => None,
        }
    }
    /// The chunk codec at `level` (0 = the codec's default).
    pub(crate) fn codec(self, level: u32) -> crate::chunked::ChunkCodec {
        use crate::chunked::ChunkCodec;
        match self {
            LogCompression::Zstd => ChunkCodec::Zstd(level as i32),
            LogCompression::Lz4 => ChunkCodec::Lz4(level),
            LogCompression::None => ChunkCodec::None,
        }
    }
    /// `"zstd"`, `"lz4"` or `"none"`.
    pub fn as_str(self) -> &'static str {
        match self {
            LogCompression::Zstd => "zstd",
            LogCompression::Lz4 => "lz4",
            LogCompression::None => "none",
        }
    }
}

/// The `[log]` section of a rig config: whether and how every tick is
/// recorded to MCAP. Every key is optional.
///
/// ```toml
/// [log]
/// path = "runs/hil.mcap"      # default: "<rig>-<UTC timestamp>.mcap" (see default_log_path)
/// compression = "zstd"        # "zstd" (default) | "lz4" | "none"
/// compression_level = 1       # default 1; 0 = the library default (zstd 3)
/// chunk_size_bytes = 1048576  # default 1 MiB (uncompressed); a kill -9 loses at most one chunk
/// joint_states_every = 1      # decimation of /<rig>/joint_states, ticks (default 1)
/// overwrite = false           # replace an existing file at `path` (default false; `--overwrite`)
/// ```
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LogConfig {
    /// Record at all (default true; `--log PATH` turns it on too).
    pub enabled: bool,
    /// Output file (default: [`default_log_path`] in the current directory).
    pub path: Option<PathBuf>,
    /// Chunk compression (default zstd).
    pub compression: LogCompression,
    /// Compression level, 0 = the library default (zstd 3; LZ4 fast);
    /// zstd accepts up to 22, LZ4 up to 16 (below 3 all are LZ4's fast
    /// mode). Default 1: at 64 channels × 10 kHz zstd level 1 needs about
    /// two thirds of level 3's writer CPU for a file 5 % larger
    /// (`benches/record.rs`).
    pub compression_level: u32,
    /// Target uncompressed chunk size, bytes (default 1 MiB, 4 KiB..=256 MiB).
    pub chunk_size_bytes: u64,
    /// Write `/<rig>/joint_states` every n-th tick (default 1).
    pub joint_states_every: u32,
    /// Write `/<rig>/dynamic_joint_states` every n-th tick (default 1).
    pub dynamic_joint_states_every: u32,
    /// Write `/<rig>/commands` every n-th tick (default 1).
    pub commands_every: u32,
    /// Write `/<rig>/load_torque` every n-th tick (default 1).
    pub load_torque_every: u32,
    /// Write `/<rig>/timing` every n-th tick (default 1).
    pub timing_every: u32,
    /// How long the recorder may stall before the ring overflows, s
    /// (default 1.0, 0.01..=10): sizes the ring with [`ring_capacity_ticks_for`](crate::ring_capacity_ticks_for),
    /// whose 64 MiB cap per ring shortens it for large fast rigs.
    pub buffer_s: f64,
    /// Replace an existing regular file at the log path (default false: an
    /// existing file is refused, `run --overwrite` / `sim --overwrite` set
    /// this). Never follows a symlink at the path either way.
    pub overwrite: bool,
}

impl Default for LogConfig {
    fn default() -> Self {
        LogConfig {
            enabled: true,
            path: None,
            compression: LogCompression::Zstd,
            compression_level: 1,
            chunk_size_bytes: 1 << 20,
            joint_states_every: 1,
            dynamic_joint_states_every: 1,
            commands_every: 1,
            load_torque_every: 1,
            timing_every: 1,
            buffer_s: 1.0,
            overwrite: false,
        }
    }
}

/// A `[log]` key out of range: `log.chunk_size_bytes must be in 4096..=268435456 (got 12)`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("log.{key} {expected} (got {got})")]
pub struct LogConfigError {
    /// The key.
    pub key: &'static str,
    /// What was expected.
    pub expected: &'static str,
    /// The value found.
    pub got: String,
}

impl LogConfig {
    /// Checks every key; the error names the first bad one.
    pub fn validate(&self) -> Result<(), LogConfigError> {
        let err = |key, expected, got: String| Err(LogConfigError { key, expected, got });
        if !(4096..=256 << 20).contains(&self.chunk_size_bytes) {
            return err(
                "chunk_size_bytes",
                "must be in 4096..=268435456",
                self.chunk_size_bytes.to_string(),
            );
        }
        let max_level = match self.compression {
            LogCompression::Zstd => 22,
            LogCompression::Lz4 => 16,
            LogCompression::None => u32::MAX, // ignored
        };
        if self.compression_level > max_level {
            return err(
                "compression_level",
                "must be <= 22 for zstd, <= 16 for lz4",
                self.compression_level.to_string(),
            );
        }
        for (key, v) in [
            ("joint_states_every", self.joint_states_every),
            (
                "dynamic_joint_states_every",
                self.dynamic_joint_states_every,
            ),
            ("commands_every", self.commands_every),
            ("load_torque_every", self.load_torque_every),
            ("timing_every", self.timing_every),
        ] {
            if v == 0 {
                return err(key, "must be >= 1", "0".into());
            }
        }
        if !(self.buffer_s.is_finite() && (0.01..=10.0).contains(&self.buffer_s)) {
            return err(
                "buffer_s",
                "must be in 0.01..=10",
                self.buffer_s.to_string(),
            );
        }
        Ok(())
    }

    /// The codec the log's chunks start with.
    pub(crate) fn chunk_codec(&self) -> crate::chunked::ChunkCodec {
        self.compression.codec(self.compression_level)
    }

    /// The file to write: `path` if set, else [`default_log_path`] for `rig`
    /// now, in `dir`.
    pub fn resolve_path(&self, dir: &Path, rig: &str) -> PathBuf {
        match &self.path {
            Some(p) => p.clone(),
            None => dir.join(default_log_path(
                rig,
                crate::meta::unix_now_ns() / 1_000_000_000,
            )),
        }
    }
}

/// The default log file name for rig `rig` started at `unix_s` (UTC):
/// `<rig>-YYYYMMDDTHHMMSSZ.mcap`, e.g. `hil-20261213T014315Z.mcap`.
pub fn default_log_path(rig: &str, unix_s: u64) -> PathBuf {
    let days = (unix_s / 86_400) as i64;
    let secs = unix_s % 86_400;
    // Days to civil date: H. Hinnant, "chrono-Compatible Low-Level Date Algorithms".
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    let name: String = rig
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    PathBuf::from(format!(
        "{name}-{y:04}{m:02}{d:02}T{:02}{:02}{:02}Z.mcap",
        secs / 3600,
        secs / 60 % 60,
        secs % 60
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_log_path_is_rig_and_utc_timestamp() {
        // 2026-12-13 01:43:15 UTC
        assert_eq!(
            default_log_path("hil rig", 1_797_126_195),
            PathBuf::from("hil_rig-20261213T014315Z.mcap")
        );
        assert_eq!(
            default_log_path("x", 951_782_400),
            PathBuf::from("x-20000229T000000Z.mcap")
        );
    }

    #[test]
    fn validate_names_the_bad_key() {
        let c = LogConfig {
            chunk_size_bytes: 12,
            ..Default::default()
        };
        assert_eq!(
            c.validate().unwrap_err().to_string(),
            "log.chunk_size_bytes must be in 4096..=268435456 (got 12)"
        );
        let c = LogConfig {
            timing_every: 0,
            ..Default::default()
        };
        assert_eq!(c.validate().unwrap_err().key, "timing_every");
        assert!(LogConfig::default().validate().is_ok());
    }
}
