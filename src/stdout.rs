//! Writing to stdout without panicking when it is closed (`spine log dump | head`), and
//! telling a closed pipe from a real error, so that `main` ends quietly and successfully
//! when the reader of its output has gone, as ripgrep does.

use std::io::{ErrorKind, Write};

/// Like `println!`, but returns the `std::io::Result<()>` of the write instead of
/// panicking when stdout is closed.
#[macro_export]
macro_rules! outln {
    () => {
        $crate::stdout::write_line(format_args!(""))
    };
    ($($arg:tt)*) => {
        $crate::stdout::write_line(format_args!($($arg)*))
    };
}

/// Writes one line to the locked stdout.
pub fn write_line(args: std::fmt::Arguments<'_>) -> std::io::Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_fmt(args)?;
    out.write_all(b"\n")
}

/// Writes `text` as it is (no newline added) to the locked stdout, and flushes it.
pub fn write_str(text: &str) -> std::io::Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes())?;
    out.flush()
}

/// Whether `e`, or an error it was caused by, is a write to a closed pipe.
pub fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        let io = c.downcast_ref::<std::io::Error>().or_else(|| {
            c.downcast_ref::<csv::Error>()
                .and_then(|ce| match ce.kind() {
                    csv::ErrorKind::Io(io) => Some(io),
                    _ => None,
                })
        });
        io.is_some_and(|io| io.kind() == ErrorKind::BrokenPipe)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use anyhow::Context;

    #[test]
    fn a_closed_pipe_is_told_apart_through_contexts() {
        let pipe = std::io::Error::from(ErrorKind::BrokenPipe);
        let e = Err::<(), _>(pipe).context("writing CSV").unwrap_err();
        assert!(is_broken_pipe(&e));
        let other = Err::<(), _>(std::io::Error::from(ErrorKind::NotFound))
            .context("writing CSV")
            .unwrap_err();
        assert!(!is_broken_pipe(&other));
        let csv_err = csv::Error::from(std::io::Error::from(ErrorKind::BrokenPipe));
        assert!(is_broken_pipe(&anyhow::Error::new(csv_err).context("x")));
        assert!(!is_broken_pipe(&anyhow::anyhow!("Broken pipe")));
    }
}
