//! GPIO output lines behind a small trait, so the Linux backend's direction, enable and
//! brake lines can be faked in tests: [`SysfsGpio`] writes `/sys/class/gpio/gpioN/value`
//! (root configurable, so a temp-dir tree works), and, with the `gpio-cdev` feature,
//! `CdevGpio` drives lines through the GPIO character device (`/dev/gpiochipN`), which a
//! fake file tree cannot emulate.

use std::path::{Path, PathBuf};

use crate::error::DriverError;

/// Output lines by number.
pub trait Gpio: Send {
    /// Claims `line` as an output at `initial` (exporting it where the interface needs it).
    fn claim_output(&mut self, line: u32, initial: bool) -> Result<(), DriverError>;
    /// Drives a claimed line.
    fn set(&mut self, line: u32, value: bool) -> Result<(), DriverError>;
}

fn io_err(what: &str, path: &Path, e: std::io::Error) -> DriverError {
    DriverError::Io(format!("{what} {}: {e}", path.display()))
}

/// The sysfs GPIO interface under `root` (normally /sys/class/gpio).
#[derive(Clone, Debug)]
pub struct SysfsGpio {
    root: PathBuf,
}

impl SysfsGpio {
    /// GPIO lines under `root` (normally /sys/class/gpio); nothing is touched until a
    /// line is claimed ([`Gpio::claim_output`]).
    pub fn new(root: impl Into<PathBuf>) -> Self {
        SysfsGpio { root: root.into() }
    }

    fn line_dir(&self, line: u32) -> PathBuf {
        self.root.join(format!("gpio{line}"))
    }
}

impl Gpio for SysfsGpio {
    fn claim_output(&mut self, line: u32, initial: bool) -> Result<(), DriverError> {
        let dir = self.line_dir(line);
        if !dir.exists() {
            let export = self.root.join("export");
            std::fs::write(&export, line.to_string())
                .map_err(|e| io_err("exporting GPIO through", &export, e))?;
        }
        // "high"/"low" set the direction and the initial level atomically (no glitch)
        let direction = dir.join("direction");
        std::fs::write(&direction, if initial { "high" } else { "low" })
            .map_err(|e| io_err("setting GPIO direction", &direction, e))?;
        self.set(line, initial)
    }

    fn set(&mut self, line: u32, value: bool) -> Result<(), DriverError> {
        let p = self.line_dir(line).join("value");
        std::fs::write(&p, if value { "1" } else { "0" }).map_err(|e| io_err("writing GPIO", &p, e))
    }
}

/// GPIO lines through the character device (`gpio-cdev` crate).
#[cfg(feature = "gpio-cdev")]
pub struct CdevGpio {
    chip: gpio_cdev::Chip,
    lines: std::collections::HashMap<u32, gpio_cdev::LineHandle>,
}

#[cfg(feature = "gpio-cdev")]
impl CdevGpio {
    /// Opens e.g. /dev/gpiochip0.
    pub fn open(path: &Path) -> Result<Self, DriverError> {
        let chip = gpio_cdev::Chip::new(path)
            .map_err(|e| DriverError::Io(format!("opening {}: {e}", path.display())))?;
        Ok(CdevGpio {
            chip,
            lines: std::collections::HashMap::new(),
        })
    }
}

#[cfg(feature = "gpio-cdev")]
impl Gpio for CdevGpio {
    fn claim_output(&mut self, line: u32, initial: bool) -> Result<(), DriverError> {
        let l = self
            .chip
            .get_line(line)
            .map_err(|e| DriverError::Io(format!("GPIO line {line}: {e}")))?;
        let h = l
            .request(
                gpio_cdev::LineRequestFlags::OUTPUT,
                u8::from(initial),
                "spine-driver",
            )
            .map_err(|e| DriverError::Io(format!("requesting GPIO line {line}: {e}")))?;
        self.lines.insert(line, h);
        Ok(())
    }

    fn set(&mut self, line: u32, value: bool) -> Result<(), DriverError> {
        let h = self
            .lines
            .get(&line)
            .ok_or_else(|| DriverError::Io(format!("GPIO line {line} was not claimed")))?;
        h.set_value(u8::from(value))
            .map_err(|e| DriverError::Io(format!("writing GPIO line {line}: {e}")))
    }
}
