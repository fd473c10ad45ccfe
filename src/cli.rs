//! The command-line grammar.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// actemu — a real-time hardware-in-the-loop emulator of the Flixan
/// servo-actuator models.
#[derive(Debug, Parser)]
#[command(name = "actemu", version, about, long_about = None, propagate_version = true)]
pub struct Cli {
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
