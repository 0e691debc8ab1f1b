//! A byte link to a motor-controller board: the serial port (through the `serialport`
//! crate) in production, a Unix socket pair or a pseudo-terminal in tests. The backend
//! only needs "send these bytes" and "give me what has arrived, waiting at most this
//! long".

use std::io::{Read, Write};
use std::time::Duration;

/// A bidirectional byte stream with bounded waits.
pub trait Link: Send {
    /// Sends all of `bytes`.
    fn send(&mut self, bytes: &[u8]) -> std::io::Result<()>;
    /// Reads what has arrived into `buf`, waiting at most `timeout` for the first byte;
    /// `Ok(0)` when nothing arrived in time.
    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> std::io::Result<usize>;
}

fn timed_out(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::TimedOut
            | std::io::ErrorKind::WouldBlock
            | std::io::ErrorKind::Interrupted
    )
}

/// A serial port opened through `serialport` (8N1, no flow control).
pub struct SerialLink {
    port: Box<dyn serialport::SerialPort>,
}

impl SerialLink {
    /// Opens `path` at `baud` baud.
    pub fn open(path: &str, baud: u32) -> Result<Self, crate::DriverError> {
        let port = serialport::new(path, baud)
            .data_bits(serialport::DataBits::Eight)
            .parity(serialport::Parity::None)
            .stop_bits(serialport::StopBits::One)
            .flow_control(serialport::FlowControl::None)
            .timeout(Duration::from_millis(1))
            .open()
            .map_err(|e| crate::DriverError::Io(format!("opening serial port {path}: {e}")))?;
        Ok(SerialLink { port })
    }
}

impl Link for SerialLink {
    fn send(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.port.write_all(bytes)
    }
    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> std::io::Result<usize> {
        // serialport polls with this timeout before reading; zero is a non-blocking read
        self.port
            .set_timeout(timeout)
            .map_err(|e| std::io::Error::other(e.to_string()))?;
        match self.port.read(buf) {
            Ok(n) => Ok(n),
            Err(e) if timed_out(&e) => Ok(0),
            Err(e) => Err(e),
        }
    }
}

impl Link for std::os::unix::net::UnixStream {
    fn send(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.set_nonblocking(false)?;
        self.write_all(bytes)
    }
    fn recv(&mut self, buf: &mut [u8], timeout: Duration) -> std::io::Result<usize> {
        if timeout.is_zero() {
            self.set_nonblocking(true)?;
        } else {
            self.set_nonblocking(false)?;
            self.set_read_timeout(Some(timeout))?;
        }
        match self.read(buf) {
            Ok(n) => Ok(n),
            Err(e) if timed_out(&e) => Ok(0),
            Err(e) => Err(e),
        }
    }
}
