//! The command-line grammar.
// The doc comments in this module are clap's --help text, written for a
// terminal: `[can]`, `<a>.delta` are literal text there, not rustdoc links
// or HTML.
#![allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// actemu — a real-time hardware-in-the-loop emulator of the Flixan
/// servo-actuator models.
#[derive(Debug, Parser)]
#[command(name = "actemu", version, about, long_about = None, propagate_version = true)]
pub struct Cli {
    /// More diagnostics on stderr (-v info, -vv debug, -vvv trace);
    /// RUST_LOG, if set, decides instead.
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    /// Less on stderr: errors only, and no status line each second (the
    /// run's summary is still printed).
    #[arg(short, long, global = true)]
    pub quiet: bool,
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The top-level commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Inspect Flixan actuator data sets (.Inp) and write their systems.
    #[command(subcommand)]
    Model(ModelCommand),
    /// Validate a rig file and its models without running it; exit 0 if it
    /// can run, non-zero listing every error (file:line:col: key: message).
    Check(CheckArgs),
    /// Run a rig in real time until Ctrl-C/SIGTERM or --duration, with a
    /// status line each second and a summary at the end.
    Run(RunArgs),
    /// Run a rig offline, in lockstep, as fast as possible, driven by an
    /// input profile (CSV); writes every tick as CSV and/or MCAP (--log).
    Sim(SimArgs),
    /// Read MCAP logs: summary, CSV export, recovery of a killed run's log.
    #[cfg(feature = "mcap")]
    #[command(subcommand)]
    Log(LogCommand),
    /// Re-run a log's recorded inputs through its recorded models in
    /// lockstep and compare every output bit for bit.
    #[cfg(feature = "mcap")]
    Replay(ReplayArgs),
    /// The SocketCAN protocol of a rig: export its DBC.
    #[cfg(feature = "can")]
    #[command(subcommand)]
    Can(CanCommand),
}

/// `actemu log …`
#[cfg(feature = "mcap")]
#[derive(Debug, Subcommand)]
pub enum LogCommand {
    /// Rig, duration, ticks, channels, drops, overruns and failures of a
    /// log; says if the log is unfinished (a killed run: see `log recover`).
    ///
    /// Example: actemu log info hil-20261213T014315Z.mcap
    Info {
        /// The MCAP log.
        log: PathBuf,
    },
    /// Write every recorded tick as CSV, with the columns of `sim --out`
    /// (tick,t,<a>.delta,<a>.delta_dot,<a>.delta_ddot,<a>.flags,…).
    ///
    /// Example: actemu log csv run.mcap run.csv
    Csv {
        /// The MCAP log.
        log: PathBuf,
        /// The CSV file to write ("-" = stdout).
        out: PathBuf,
        /// Write every intact tick of a damaged or unfinished log (without
        /// it such a log is refused, exit 2), and say on stderr what was
        /// left out.
        #[arg(long)]
        partial: bool,
    },
    /// Rewrite a log cut short (kill -9, power loss) into a finished file:
    /// every complete chunk is kept, a summary is added.
    ///
    /// Example: actemu log recover killed.mcap recovered.mcap
    Recover {
        /// The damaged log.
        input: PathBuf,
        /// The finished log to write.
        output: PathBuf,
    },
}

/// `actemu replay`
#[cfg(feature = "mcap")]
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The MCAP log.
    pub log: PathBuf,
    /// Compare every recorded output with the replayed one, bit for bit;
    /// print the first differing tick and exit 1 on a mismatch.
    #[arg(long)]
    pub verify: bool,
}

/// `actemu can …`
#[cfg(feature = "can")]
#[derive(Debug, Subcommand)]
pub enum CanCommand {
    /// Write the rig's CAN protocol ([can] section) as a DBC file to stdout:
    /// `actemu can dbc RIG.toml > rig.dbc` (loads in cantools, SavvyCAN,
    /// Vector tools; one message per command, load-torque and state frame).
    Dbc(CanDbcArgs),
}

/// `actemu can dbc`
#[cfg(feature = "can")]
#[derive(Debug, Args)]
pub struct CanDbcArgs {
    /// The rig file (TOML), with a [can] section.
    pub rig: PathBuf,
}

/// `actemu check`
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// The rig file (TOML).
    pub rig: PathBuf,
    /// Also check this scenario file against the rig and list its actions
    /// as they will run (times as ticks).
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
}

/// `actemu run`
#[derive(Debug, Args)]
pub struct RunArgs {
    /// The rig file (TOML).
    pub rig: PathBuf,
    /// Stop after this many seconds of model time (ticks with k·dt < S).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Run without a wall clock, as fast as possible (transports still
    /// feed inputs; nothing sleeps).
    #[arg(long)]
    pub lockstep: bool,
    /// Record the run to this file (MCAP; CSV if it ends in .csv), whatever
    /// the rig's [log] section says.
    #[arg(long, value_name = "PATH")]
    pub log: Option<PathBuf>,
    /// Replace an existing MCAP log file at the log path (without it an
    /// existing file is refused; a symlink there is refused either way).
    #[arg(long)]
    pub overwrite: bool,
    /// A scenario file (TOML): failures, limit changes and command overrides at given
    /// times or ticks, or when |δ| of an actuator first exceeds a value
    /// (see the README, "Scenario files"); recorded in the MCAP log.
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
}

/// `actemu sim`
#[derive(Debug, Args)]
pub struct SimArgs {
    /// The rig file (TOML).
    pub rig: PathBuf,
    /// The input profile: CSV with header `t, <actuator>.cmd, <actuator>.tl, …`.
    #[arg(long, value_name = "PROFILE.csv")]
    pub profile: PathBuf,
    /// Model time to simulate, s (ticks with k·dt < S); default: through
    /// the tick of the profile's last row.
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Write the per-tick CSV here instead of stdout.
    #[arg(long, value_name = "OUT.csv")]
    pub out: Option<PathBuf>,
    /// Also record the run as MCAP to this file (deterministic: the same
    /// rig and profile give the same bytes). Without --out, no CSV is
    /// written to stdout. Without --log, a rig's enabled MCAP [log] records
    /// to its path (default <rig>-<UTC timestamp>.mcap in the working
    /// directory), and the CSV still goes to stdout.
    #[arg(long, value_name = "PATH.mcap")]
    pub log: Option<PathBuf>,
    /// Replace an existing MCAP log file (without it an existing file is
    /// refused; a symlink there is refused either way).
    #[arg(long)]
    pub overwrite: bool,
    /// A scenario file (TOML): failures, limit changes and command overrides at given
    /// times or ticks, or when |δ| of an actuator first exceeds a value
    /// (see the README, "Scenario files"); recorded in the MCAP log.
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
}

/// `actemu model …`
#[derive(Debug, Subcommand)]
pub enum ModelCommand {
    /// List the data sets of an .Inp file: title, type, states, stability.
    List {
        /// The Flixan actuator input file.
        file: PathBuf,
    },
    /// Show one data set: parameters, derived stiffnesses, matrices,
    /// eigenvalues, DC gains, bandwidth and step response.
    Show(ShowArgs),
    /// Write Flixan .Qdr state-space systems to stdout (every data set unless
    /// --title is given); with --dt, the exact zero-order-hold discretization.
    Qdr(QdrArgs),
    /// Write a Matlab/Octave function returning the matrices a, b, c, d to stdout.
    Matlab(MatlabArgs),
}

/// Selects one data set of a file.
#[derive(Debug, Args)]
pub struct Select {
    /// The Flixan actuator input file.
    pub file: PathBuf,
    /// The data set title, exactly as in the file.
    #[arg(long, short)]
    pub title: String,
}

/// `actemu model show`
#[derive(Debug, Args)]
pub struct ShowArgs {
    #[command(flatten)]
    pub select: Select,
}

/// `actemu model qdr`
#[derive(Debug, Args)]
pub struct QdrArgs {
    /// The Flixan actuator input file.
    pub file: PathBuf,
    /// Only this data set.
    #[arg(long, short)]
    pub title: Option<String>,
    /// Discretize with a zero-order hold at this sample time, seconds.
    #[arg(long, value_name = "S")]
    pub dt: Option<f64>,
}

/// `actemu model matlab`
#[derive(Debug, Args)]
pub struct MatlabArgs {
    #[command(flatten)]
    pub select: Select,
    /// The function name (default: from the file's CONVERT TO MATLAB FORMAT
    /// block for this title, else made from the title).
    #[arg(long)]
    pub name: Option<String>,
    /// Discretize with a zero-order hold at this sample time, seconds.
    #[arg(long, value_name = "S")]
    pub dt: Option<f64>,
}
