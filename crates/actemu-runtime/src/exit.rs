//! The exit codes of actemu, said once.

/// How a command ended, as the process exit code.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Exit {
    /// Done.
    Ok = 0,
    /// Failed while running (a port did not open, a file could not be
    /// written), or `replay --verify` found a difference.
    Failed = 1,
    /// Bad input: a rig file, `.Inp` file, profile or argument that does
    /// not load; every error was printed with its place.
    BadInput = 2,
    /// The run was halted by `rig.overrun = "halt"`.
    Halted = 3,
    /// The run went to its end but its log could not be written whole (a
    /// full disk): the write error was shown when it happened, the loop
    /// kept running, the summary says how many ticks were not recorded; the
    /// file is unfinished (`actemu log recover`).
    LogFailed = 4,
    /// A second Ctrl-C/SIGTERM while stopping: exited at once.
    Interrupted = 130,
}

impl Exit {
    /// The process exit code.
    pub fn code(self) -> u8 {
        self as u8
    }
}

impl From<Exit> for std::process::ExitCode {
    fn from(e: Exit) -> Self {
        std::process::ExitCode::from(e.code())
    }
}
