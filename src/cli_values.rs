//! Validated parsers for the numbers given on the command line (and the few in launch
//! files that become `Duration`s). Every duration, rate, period, count and list element
//! is checked when it is parsed, so a hostile value (negative, zero, NaN, infinite,
//! huge, empty) is refused with a message naming the allowed range and its unit, and
//! never reaches `Duration::from_secs_f64` or an allocation. clap puts the option's name
//! in front of the message:
//! `invalid value '-5' for '--duration-s <SECONDS>': must be > 0 and ≤ 1000000000 s`.
//!
//! The binary's command line makes `--opt -5` parse like `--opt=-5` on every option, so
//! that a negative number reaches these checks instead of being taken for a flag.

use std::fmt::Display;
use std::str::FromStr;

/// Longest duration or time offset accepted anywhere, s (about 31 years). Far inside
/// what `Duration`, `Instant` and microsecond `i64` stamps can hold.
pub const MAX_SECONDS: f64 = 1e9;

/// An allowed range of real numbers, with its unit for messages. NaN and infinities
/// are never in range.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Real {
    lo: f64,
    lo_open: bool,
    hi: f64,
    zero_ok: bool,
    unit: &'static str,
}

impl Real {
    /// `lo ≤ x ≤ hi` (either end may be infinite: then only finiteness is checked there).
    pub const fn closed(lo: f64, hi: f64, unit: &'static str) -> Real {
        Real {
            lo,
            lo_open: false,
            hi,
            zero_ok: false,
            unit,
        }
    }

    /// `lo < x ≤ hi`.
    pub const fn above(lo: f64, hi: f64, unit: &'static str) -> Real {
        Real {
            lo,
            lo_open: true,
            hi,
            zero_ok: false,
            unit,
        }
    }

    /// Any finite number.
    pub const fn finite(unit: &'static str) -> Real {
        Real::closed(f64::NEG_INFINITY, f64::INFINITY, unit)
    }

    /// The same range, plus exactly zero (e.g. a speed where 0 means "as fast as possible").
    pub const fn or_zero(self) -> Real {
        Real {
            zero_ok: true,
            ..self
        }
    }

    /// Whether `x` is allowed.
    pub fn contains(&self, x: f64) -> bool {
        if !x.is_finite() {
            return false;
        }
        if self.zero_ok && x == 0.0 {
            return true;
        }
        let lo_ok = if self.lo_open {
            x > self.lo
        } else {
            x >= self.lo
        };
        lo_ok && x <= self.hi
    }

    /// The range in words, e.g. `> 0 and ≤ 1000000000 s`.
    pub fn describe(&self) -> String {
        let u = if self.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        let lo_op = if self.lo_open { ">" } else { "≥" };
        let range = match (self.lo.is_finite(), self.hi.is_finite()) {
            (false, false) => format!("a finite number{}", in_unit(self.unit)),
            (true, false) => format!("{lo_op} {}{u}", self.lo),
            (false, true) => format!("≤ {}{u}", self.hi),
            (true, true) if !self.lo_open => format!("between {} and {}{u}", self.lo, self.hi),
            (true, true) => format!("{lo_op} {} and ≤ {}{u}", self.lo, self.hi),
        };
        if self.zero_ok {
            format!("0 or {range}")
        } else {
            range
        }
    }

    /// Checks an already parsed value.
    pub fn check(&self, x: f64) -> Result<f64, String> {
        if self.contains(x) {
            Ok(x)
        } else {
            Err(format!("must be {}", self.describe()))
        }
    }

    /// Parses and checks one value.
    pub fn parse(&self, s: &str) -> Result<f64, String> {
        let x: f64 = s
            .parse()
            .map_err(|_| format!("not a number: must be {}", self.describe()))?;
        self.check(x)
    }

    /// The range as a clap value parser (`#[arg(value_parser = RANGE.parser())]`).
    pub fn parser(self) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
        move |s: &str| self.parse(s)
    }
}

fn in_unit(unit: &str) -> String {
    if unit.is_empty() {
        String::new()
    } else {
        format!(" (in {unit})")
    }
}

/// An allowed range of whole numbers of type `T`, with its unit for messages.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Whole<T> {
    lo: T,
    hi: T,
    unit: &'static str,
}

impl<T> Whole<T>
where
    T: Copy + PartialOrd + FromStr + Display + Send + Sync + 'static,
{
    /// `lo ≤ n ≤ hi`.
    pub const fn new(lo: T, hi: T, unit: &'static str) -> Whole<T> {
        Whole { lo, hi, unit }
    }

    /// The range in words, e.g. `a whole number between 1 and 100`.
    pub fn describe(&self) -> String {
        let u = if self.unit.is_empty() {
            String::new()
        } else {
            format!(" {}", self.unit)
        };
        format!("a whole number between {} and {}{u}", self.lo, self.hi)
    }

    /// Parses and checks one value.
    pub fn parse(&self, s: &str) -> Result<T, String> {
        let n: T = s
            .parse()
            .map_err(|_| format!("must be {}", self.describe()))?;
        if n < self.lo || n > self.hi {
            return Err(format!("must be {}", self.describe()));
        }
        Ok(n)
    }

    /// The range as a clap value parser.
    pub fn parser(self) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync + 'static {
        move |s: &str| self.parse(s)
    }
}

/// A run length or a period, s: `> 0` and at most [`MAX_SECONDS`].
pub const SECONDS: Real = Real::above(0.0, MAX_SECONDS, "s");
/// A time offset or a delay, s: `≥ 0` and at most [`MAX_SECONDS`] (0 = at once).
pub const OFFSET_S: Real = Real::closed(0.0, MAX_SECONDS, "s");
/// An initial joint position or velocity (rad, m, rad/s or m/s): finite and no larger
/// than 10⁶ in magnitude.
pub const JOINT_VALUE: Real = Real::closed(-1e6, 1e6, "");
/// A status heartbeat rate.
pub const STATUS_HZ: Real = Real::closed(0.01, 1000.0, "Hz");
/// A count of things (messages, iterations, repetitions): at least one, at most 10⁹.
pub const COUNT: Whole<usize> = Whole::new(1, 1_000_000_000, "");
/// "Every Nth frame": at least one.
pub const EVERY_N: Whole<u64> = Whole::new(1, u64::MAX, "");
/// A wall-clock wait or timeout in milliseconds: 1 ms to one hour.
pub const TIMEOUT_MS: Whole<u64> = Whole::new(1, 3_600_000, "ms");
/// Any 64-bit id (source ids), negative ones included.
pub const ANY_I64: Whole<i64> = Whole::new(i64::MIN, i64::MAX, "");

/// Any number, NaN and infinities included (fault injection sends them on purpose).
pub fn any_f64(s: &str) -> Result<f64, String> {
    s.parse()
        .map_err(|_| "not a number: must be a number (nan, inf and -inf allowed)".to_owned())
}

/// Serde helper for launch-file fields that become `Duration`s: a number of seconds
/// in [`OFFSET_S`], so that a file cannot make `Duration::from_secs_f64` panic.
pub fn de_offset_s<'de, D>(d: D) -> Result<f64, D::Error>
where
    D: serde::Deserializer<'de>,
{
    let x = <f64 as serde::Deserialize>::deserialize(d)?;
    OFFSET_S.check(x).map_err(serde::de::Error::custom)
}

#[cfg(test)]
mod tests {
    use super::*;

    const HOSTILE: [&str; 12] = [
        "-5", "0", "-0", "nan", "NaN", "inf", "-inf", "1e300", "-1e300", "", " 1", "1,2",
    ];

    #[test]
    fn seconds_refuse_every_hostile_value_and_name_the_range() {
        for s in HOSTILE {
            let e = SECONDS.parse(s).expect_err(s);
            assert!(e.contains("> 0 and ≤ 1000000000 s"), "{s:?}: {e}");
        }
        assert_eq!(SECONDS.parse("1e-3"), Ok(1e-3));
        assert_eq!(SECONDS.parse("1e9"), Ok(1e9));
        assert!(SECONDS.parse("1.0000001e9").is_err());
    }

    #[test]
    fn every_accepted_seconds_value_makes_a_duration() {
        for r in [SECONDS, OFFSET_S] {
            for s in ["0", "1e-300", "5e-324", "1", "1e9", "999999999.9"] {
                if let Ok(x) = r.parse(s) {
                    assert!(std::time::Duration::try_from_secs_f64(x).is_ok(), "{s}");
                    let _ = std::time::Instant::now() + std::time::Duration::from_secs_f64(x);
                    assert!((x * 1e6) < i64::MAX as f64);
                }
            }
        }
    }

    #[test]
    fn offsets_take_zero_but_not_negative_zero_is_zero() {
        assert_eq!(OFFSET_S.parse("0"), Ok(0.0));
        // -0 compares equal to 0: a harmless zero
        assert_eq!(OFFSET_S.parse("-0"), Ok(0.0));
        assert!(OFFSET_S.parse("-1e-300").is_err());
    }

    #[test]
    fn ranges_describe_themselves_with_units() {
        assert_eq!(
            Real::closed(10.0, 20_000.0, "Hz").describe(),
            "between 10 and 20000 Hz"
        );
        assert_eq!(Real::above(0.0, f64::INFINITY, "").describe(), "> 0");
        assert_eq!(Real::finite("s").describe(), "a finite number (in s)");
        assert_eq!(
            Real::closed(1e-3, 1e6, "").or_zero().describe(),
            "0 or between 0.001 and 1000000"
        );
        assert_eq!(
            Whole::new(1u32, 100, "copies").describe(),
            "a whole number between 1 and 100 copies"
        );
    }

    #[test]
    fn any_f64_takes_nan_and_inf_but_not_words() {
        assert!(any_f64("nan").expect("nan").is_nan());
        assert_eq!(any_f64("-inf"), Ok(f64::NEG_INFINITY));
        assert_eq!(any_f64("1e300"), Ok(1e300));
        for bad in ["", "x", "1,2"] {
            assert!(any_f64(bad).expect_err(bad).contains("must be a number"));
        }
    }

    #[test]
    fn or_zero_takes_zero_and_the_range_only() {
        let speed = Real::closed(1e-3, 1e6, "").or_zero();
        assert_eq!(speed.parse("0"), Ok(0.0));
        assert_eq!(speed.parse("2.5"), Ok(2.5));
        assert!(speed.parse("1e-300").is_err());
        assert!(speed.parse("-1").is_err());
        assert!(speed.parse("nan").is_err());
    }

    #[test]
    fn wholes_refuse_signs_fractions_overflow_and_empty() {
        for s in [
            "-1",
            "0",
            "1.5",
            "1e3",
            "",
            "nan",
            "18446744073709551616",
            "1000000001",
        ] {
            let e = COUNT.parse(s).expect_err(s);
            assert!(e.contains("between 1 and 1000000000"), "{s:?}: {e}");
        }
        assert_eq!(COUNT.parse("1"), Ok(1));
        assert_eq!(TIMEOUT_MS.parse("3600000"), Ok(3_600_000));
        assert!(TIMEOUT_MS.parse("3600001").is_err());
        assert_eq!(EVERY_N.parse("18446744073709551615"), Ok(u64::MAX));
    }

    #[test]
    fn launch_file_offsets_are_checked_when_read() {
        #[derive(serde::Deserialize, Debug)]
        struct F {
            #[serde(deserialize_with = "de_offset_s")]
            t: f64,
        }
        assert_eq!(toml::from_str::<F>("t = 0.5").expect("0.5").t, 0.5);
        assert_eq!(toml::from_str::<F>("t = 2").expect("2").t, 2.0);
        for bad in ["t = nan", "t = inf", "t = -1.0", "t = 1e300", "t = \"1\""] {
            let e = toml::from_str::<F>(bad).expect_err(bad).to_string();
            assert!(e.contains('t'), "{bad}: {e}");
        }
    }
}
