//! The only place the command line writes to stdout and stderr. A closed pipe (`| head`) ends
//! output quietly instead of panicking as `print!` would.

use std::io::{ErrorKind, Write};

use super::CliError;

/// Writes a command's result to stdout.
pub fn stdout(text: &str) -> Result<(), CliError> {
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != ErrorKind::BrokenPipe => {
            Err(CliError::Runtime(format!("cannot write to stdout: {e}")))
        }
        _ => Ok(()),
    }
}

/// Writes a result as one JSON object on one line.
pub fn json(value: &serde_json::Value) -> Result<(), CliError> {
    stdout(&format!("{value}\n"))
}

/// Reports a failure as one line on stderr.
pub fn error(e: &CliError) {
    let _ = writeln!(std::io::stderr().lock(), "error: {e}");
}
