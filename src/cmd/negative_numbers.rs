//! Negative numbers as option values: `--duration-s -5` parses like `--duration-s=-5`
//! on every option of the command line, so that the value meets its range check
//! (`spine::cli_values`) instead of clap's "unexpected argument".

use std::str::FromStr;

/// Lets every option and positional that takes a value accept a negative number as its
/// value (`--prefix -5`), and options taking numbers or choices any value that starts
/// with a hyphen (`--duration-s -5`, `--r -inf`, `--q -1e-3,2`), in `cmd` and all its
/// subcommands, so that the value meets its range check rather than clap's "unexpected
/// argument". No spine option has a digit as its short name, and positionals never take
/// `--flags` as values, so nothing else changes.
pub(crate) fn as_values(cmd: clap::Command) -> clap::Command {
    cmd.mut_args(|a| {
        if !a.get_action().takes_values() {
            a
        } else if !a.is_positional() && (is_numeric(&a) || !a.get_possible_values().is_empty()) {
            a.allow_hyphen_values(true)
        } else {
            a.allow_negative_numbers(true)
        }
    })
    .mut_subcommands(as_values)
}

/// Whether an argument's values are numbers (by the type its value parser yields).
fn is_numeric(a: &clap::Arg) -> bool {
    use clap::builder::ValueParser;
    fn number<T: FromStr>(s: &str) -> Result<T, String> {
        s.parse().map_err(|_| String::new())
    }
    let id = a.get_value_parser().type_id();
    [
        ValueParser::new(number::<f64>),
        ValueParser::new(number::<f32>),
        ValueParser::new(number::<i8>),
        ValueParser::new(number::<i16>),
        ValueParser::new(number::<i32>),
        ValueParser::new(number::<i64>),
        ValueParser::new(number::<u8>),
        ValueParser::new(number::<u16>),
        ValueParser::new(number::<u32>),
        ValueParser::new(number::<u64>),
        ValueParser::new(number::<usize>),
    ]
    .iter()
    .any(|p| p.type_id() == id)
}

#[cfg(test)]
mod tests {
    use super::*;
    use spine::cli_values::{JOINT_VALUE, SECONDS};

    #[derive(clap::Parser, Debug)]
    struct Demo {
        #[arg(long, value_parser = SECONDS.parser())]
        duration_s: Option<f64>,
        #[arg(
            long,
            value_delimiter = ',',
            allow_hyphen_values = true,
            value_parser = JOINT_VALUE.parser()
        )]
        q0: Vec<f64>,
        #[arg(long)]
        name: Option<String>,
        #[arg(short)]
        verbose: bool,
    }

    fn parse(args: &[&str]) -> Result<Demo, clap::Error> {
        use clap::{CommandFactory, FromArgMatches};
        let cmd = as_values(Demo::command());
        let m = cmd.try_get_matches_from(std::iter::once("demo").chain(args.iter().copied()))?;
        Demo::from_arg_matches(&m)
    }

    #[test]
    fn a_negative_value_meets_its_range_check_with_or_without_equals() {
        for form in [
            &["--duration-s", "-5"][..],
            &["--duration-s=-5"][..],
            &["--duration-s", "-inf"][..],
            &["--duration-s", "-1e-3"][..],
        ] {
            let e = parse(form).expect_err("negative duration").to_string();
            assert!(e.contains("--duration-s"), "{e}");
            assert!(e.contains("must be > 0"), "{e}");
            assert!(!e.contains("unexpected argument"), "{e}");
        }
        let d = parse(&["--q0", "-0.88,1.3", "--name", "-1", "-v"]).expect("valid");
        // a name is still no place for a flag
        assert!(parse(&["--name", "-v"]).is_err());
        assert_eq!(d.q0, vec![-0.88, 1.3]);
        assert_eq!(d.name.as_deref(), Some("-1"));
        assert!(d.verbose);
        let e = parse(&["--q0", "1,,2"])
            .expect_err("empty element")
            .to_string();
        assert!(e.contains("--q0"), "{e}");
    }
}
