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
    /// Run a rig offline once per case of a grid (and/or Monte Carlo draws)
    /// of parameters (model, physical, limits, failures: those of `sim
    /// --set`), in parallel, and write one summary row per case (its parameters, peak
    /// δ, overshoot, rise, settling and saturation time, max rate); each
    /// row says the `sim --set …` that re-runs it bit for bit.
    ///
    /// Example: actemu sweep launch-configs/ema-rudder.toml --profile step.csv
    /// --vary rudder.kpl=20..60:5 --vary rudder.je=40,60 --out sweep.csv
    Sweep(SweepArgs),
    /// Draw pictures (SVG or PNG, by the --out name): step, Bode and
    /// pole-zero plots of models, or the time series of a run's log or CSV.
    ///
    /// Example: actemu plot bode launch-configs/models/actor_models.inp -t
    /// "Shuttle Elevon Actuator (without filter)" -t "Shuttle Elevon Actuator
    /// (with 2nd order filter)" -o bode.svg
    ///
    /// Example: actemu plot step launch-configs/ema-rudder.toml -o step.png
    ///
    /// Example: actemu plot run.mcap --actuator rudder -o run.png
    #[cfg(feature = "plot")]
    Plot(PlotArgs),
    /// The SocketCAN protocol of a rig: export its DBC.
    #[cfg(feature = "can")]
    #[command(subcommand)]
    Can(CanCommand),
    /// Control a running rig over its iceoryx2 control service: status,
    /// failures, limits, stop. Each request acts at the next tick and is answered
    /// with that tick; only the user running the rig may control it.
    ///
    /// Example: actemu ctl shuttle-elevons fail elevon_lo hardover max
    #[cfg(feature = "shm")]
    Ctl(CtlArgs),
}

/// `actemu ctl RIG …`
#[cfg(feature = "shm")]
#[derive(Debug, clap::Args)]
pub struct CtlArgs {
    /// The rig's name (`[rig] name` of its rig file).
    pub rig: String,
    /// Seconds to wait for the answer.
    #[arg(long, default_value_t = 15.0)]
    pub timeout: f64,
    /// What to ask.
    #[command(subcommand)]
    pub request: CtlCommand,
}

/// A request of `actemu ctl`.
#[cfg(feature = "shm")]
#[derive(Debug, clap::Subcommand)]
pub enum CtlCommand {
    /// The newest tick, and per actuator δc, δ and the failures set at run time.
    Status,
    /// Set or clear a failure, in the `~/set_failure` syntax after the
    /// actuator (or `*`): stuck | hardover max|min | float | drift RATE |
    /// oscillatory AMP FREQ | delayed TICKS | intermittent P MIN MAX |
    /// clear [KIND].
    ///
    /// Example: actemu ctl shuttle-elevons fail elevon_lo clear
    Fail {
        /// The actuator, or `*` for all.
        actuator: String,
        /// The failure and its parameters, or `clear [KIND]`.
        #[arg(required = true, num_args = 1.., allow_hyphen_values = true, trailing_var_arg = true)]
        failure: Vec<String>,
    },
    /// Change an actuator's command rate limit and/or position limits, or
    /// `reset` them to the rig file's: --rate-deg-s R | --rate-rad-s R,
    /// --min-deg A --max-deg B | --min-rad A --max-rad B (both together).
    /// Only limits the rig file gives the actuator can change.
    ///
    /// Example: actemu ctl shuttle-elevons limits elevon_lo --rate-deg-s 10
    Limits {
        /// The actuator.
        actuator: String,
        /// The new limits (`--rate-deg-s 10 --min-deg -5 --max-deg 5`), or `reset`.
        #[arg(required = true, num_args = 1.., allow_hyphen_values = true, trailing_var_arg = true)]
        change: Vec<String>,
    },
    /// End the run (as Ctrl-C would; the run exits 0).
    Stop,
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

/// `actemu plot`: a model picture (a subcommand) or a run's time series.
#[cfg(feature = "plot")]
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct PlotArgs {
    /// A picture of models instead of a run.
    #[command(subcommand)]
    pub model: Option<PlotModelCommand>,
    /// The time series of a run.
    #[command(flatten)]
    pub run: PlotRunArgs,
}

/// `actemu plot LOG.mcap|OUT.csv`: one panel per signal, one line per
/// actuator, the status flags as shaded bands.
#[cfg(feature = "plot")]
#[derive(Debug, Args)]
pub struct PlotRunArgs {
    /// The run: an MCAP log (δc, δc applied, δ, δ̇, δ̈, TL, flags) or a CSV
    /// of `sim --out` / `log csv` (δ, δ̇, δ̈, flags, and the --states
    /// columns). Several runs of one rig and length (e.g. a sweep's --runs
    /// DIR/*.csv) are drawn together without flags, a line each, or from 9
    /// runs on as their envelope (min and max at each tick).
    #[arg(required = true)]
    pub input: Vec<PathBuf>,
    /// A signal to draw, one panel each, repeatable: cmd (δc sampled),
    /// cmd_applied, delta, delta_dot, delta_ddot, load (TL applied), or in a
    /// CSV any column's part after `<actuator>.` (a state name, or its
    /// beginning). Default: cmd, delta, delta_dot, delta_ddot, load for a
    /// log; delta, delta_dot, delta_ddot for a CSV.
    #[arg(long, short, value_name = "SIGNAL")]
    pub signal: Vec<String>,
    /// Only this actuator (repeatable; default: every one).
    #[arg(long, short, value_name = "NAME")]
    pub actuator: Vec<String>,
    /// Leave out the shaded flag bands.
    #[arg(long)]
    pub no_flags: bool,
    /// Only from this model time, s.
    #[arg(long, value_name = "S")]
    pub from: Option<f64>,
    /// Only up to this model time, s.
    #[arg(long, value_name = "S")]
    pub to: Option<f64>,
    /// The picture to write: NAME.svg or NAME.png.
    #[arg(long, short, value_name = "PICTURE", required = true)]
    pub out: Option<PathBuf>,
}

/// `actemu plot step|bode|pzmap`
#[cfg(feature = "plot")]
#[derive(Debug, Subcommand)]
pub enum PlotModelCommand {
    /// The unit step response δ/δc of each model, with rise, overshoot and
    /// settling time.
    Step(PlotModelArgs),
    /// The frequency response δ/δc (magnitude and phase) of each model,
    /// with the −3 dB bandwidth, the resonance peak, and the gain and
    /// phase margins of the equivalent unity-feedback loop L = T/(1 − T).
    Bode(PlotModelArgs),
    /// The poles and the zeros of δ/δc of each model in the s-plane, with
    /// ωn, ζ and f of each mode.
    Pzmap(PlotModelArgs),
}

/// Which models a model picture shows, and where it goes.
#[cfg(feature = "plot")]
#[derive(Debug, Args)]
pub struct PlotModelArgs {
    /// A Flixan data-set file (.Inp) or a rig file (.toml: its actuators'
    /// linear models; the effects chain is not in them).
    pub source: PathBuf,
    /// With an .Inp file: this data set (repeatable, drawn together);
    /// default: every stable data set of the file.
    #[arg(long, short, value_name = "TITLE")]
    pub title: Vec<String>,
    /// With a rig: only this actuator (repeatable); default: every
    /// actuator, one curve per distinct model.
    #[arg(long, short, value_name = "NAME")]
    pub actuator: Vec<String>,
    /// pzmap: only poles and zeros with |s| up to this, rad/s (the others
    /// are counted in the notes).
    #[arg(long, value_name = "RAD_S")]
    pub radius: Option<f64>,
    /// The picture to write: NAME.svg or NAME.png.
    #[arg(long, short, value_name = "PICTURE")]
    pub out: PathBuf,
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
    /// Serve the Foxglove live view on this address (`host:port`, e.g.
    /// 127.0.0.1:8765), whatever the rig's [live] section says (its
    /// rate_hz is kept; default 100 Hz).
    #[cfg(feature = "live")]
    #[arg(long, value_name = "HOST:PORT")]
    pub live: Option<std::net::SocketAddr>,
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
    /// Change a parameter before the run: `<actuator>.<param>=<value>`, the
    /// param a model parameter (its TOML name or Flixan symbol, as `actemu
    /// model show` lists them), `physical.<key>`, a limit by its rig-file key
    /// (`limits.max_deg`, `stops.min_deg`, `rate_limit.deg_s`, …) or a
    /// scheduled failure's (`failure.stuck.start_s`, `failure.drift.rate_rad_s`,
    /// …); repeatable, in order. What a `sweep` row's `sim_args` say.
    #[arg(long, value_name = "A.PARAM=V")]
    pub set: Vec<String>,
    /// Add every model state to the CSV, after the usual columns, as
    /// `<actuator>.<state>` (the state names of `actemu model show`; a name
    /// with a comma is quoted): the plant's state vector after each tick.
    #[arg(long)]
    pub states: bool,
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

/// `actemu sweep`
#[derive(Debug, Args)]
pub struct SweepArgs {
    /// The rig file (TOML).
    pub rig: PathBuf,
    /// The input profile (as for `sim`).
    #[arg(long, value_name = "PROFILE.csv")]
    pub profile: PathBuf,
    /// A parameter (any `sim --set` target) and its values: `<actuator>.<param>=LO..HI:N` (N evenly
    /// spaced values from LO to HI, both included) or `<actuator>.<param>=V1,V2,…`;
    /// repeatable, the cases are every combination (the last --vary
    /// varies fastest).
    #[arg(
        long,
        value_name = "A.PARAM=LO..HI:N",
        required_unless_present = "monte_carlo"
    )]
    pub vary: Vec<String>,
    /// Monte Carlo: this many random cases (for each --vary case, if any),
    /// the parameters of --random drawn for each.
    #[arg(long, value_name = "N", requires = "random")]
    pub monte_carlo: Option<usize>,
    /// A parameter drawn at random in each Monte Carlo case:
    /// `<actuator>.<param>=uniform:LO..HI` or
    /// `<actuator>.<param>=normal:MEAN,SD` (optionally `,LO..HI`: clipped
    /// to that range); repeatable.
    #[arg(long, value_name = "A.PARAM=DIST", requires = "monte_carlo")]
    pub random: Vec<String>,
    /// The Monte Carlo seed: case j's draws come from a generator seeded
    /// with (seed, j), the same j for every --vary case (common random
    /// numbers), so the table is a function of the seed.
    #[arg(long, value_name = "SEED", default_value_t = 1)]
    pub seed: u64,
    /// Model time of each run, s (default: through the profile's last row).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
    /// Write the summary CSV here instead of stdout.
    #[arg(long, value_name = "SUMMARY.csv")]
    pub out: Option<PathBuf>,
    /// Worker threads (default: every core).
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
    /// Also write each case's per-tick CSV (the columns of `sim --out`) to
    /// DIR/run-<n>.csv, n the row's `run` (DIR is created if missing).
    #[arg(long, value_name = "DIR")]
    pub runs: Option<PathBuf>,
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
