//! How a command fails: bad usage (exit 2) or a failed run (exit 1).

/// Why a command failed: bad usage (exit 2) or a failed run (exit 1).
pub enum Failure {
    Usage(String),
    Run(anyhow::Error),
}

impl<E: Into<anyhow::Error>> From<E> for Failure {
    fn from(e: E) -> Self {
        Failure::Run(e.into())
    }
}

pub type CmdResult = Result<(), Failure>;
