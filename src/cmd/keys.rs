//! `spine keys generate|fingerprint|rotate`: create, inspect and rotate the shared-secret
//! key files of `spine::auth` (format and deployment in SECURITY.md). Key files are
//! written with mode 0600 and refused when group or other can read them.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use spine::auth::keys::{self, format_rfc3339, Key, Validity};
use spine::timing::now_utime;

/// Key file tools.
#[derive(Subcommand, Debug)]
pub(crate) enum KeysCmd {
    /// Write a new random key for a role (32 bytes from the OS, file mode 0600).
    #[command(after_help = "Examples:\n  \
        spine keys generate --role controller --out /etc/spine/keys/controller.key\n  \
        spine keys generate --role operator --out operator.key --force\n\n\
        The key id is <role>-<fingerprint>. Copy the file (scp -p, keeping 0600) only to\n\
        the hosts that run that role or verify its messages (SECURITY.md).")]
    Generate(GenerateArgs),
    /// Print each key's id, role, fingerprint and validity (never the secret).
    #[command(after_help = "Examples:\n  \
        spine keys fingerprint /etc/spine/keys/controller.key\n\n\
        Compare fingerprints between hosts to check they hold the same key. The\n\
        fingerprint is the first 8 bytes of SHA-256 of the secret, in hex.")]
    Fingerprint(FingerprintArgs),
    /// Add a new key valid from now; the old keys stop being valid after the overlap.
    #[command(after_help = "Examples:\n  \
        spine keys rotate --in controller.key --out controller.key.new --overlap-s 3600\n\n\
        Procedure: copy the NEW file to every host that verifies the role first (they\n\
        accept both keys), then to the hosts that sign (they switch to the new key),\n\
        all within the overlap. After it, the old key is rejected as expired.")]
    Rotate(RotateArgs),
}

#[derive(Args, Debug)]
pub(crate) struct GenerateArgs {
    /// The role the key authenticates, e.g. controller, brain, operator, sheriff.
    #[arg(long)]
    pub(crate) role: String,
    /// Output key file (refused if it exists, unless --force).
    #[arg(long, value_name = "FILE")]
    pub(crate) out: PathBuf,
    /// Replace an existing file.
    #[arg(long)]
    pub(crate) force: bool,
}

#[derive(Args, Debug)]
pub(crate) struct FingerprintArgs {
    /// Key file(s).
    #[arg(required = true, value_name = "FILE")]
    pub(crate) files: Vec<PathBuf>,
}

#[derive(Args, Debug)]
pub(crate) struct RotateArgs {
    /// The current key file.
    #[arg(long = "in", value_name = "OLD")]
    pub(crate) input: PathBuf,
    /// The new key file: the old keys (ending after the overlap) plus one new key per role.
    #[arg(long, value_name = "NEW")]
    pub(crate) out: PathBuf,
    /// How long the old keys stay valid after now, s (0 to 3153600000, i.e. 100 years).
    #[arg(
        long,
        value_name = "SECONDS",
        value_parser = spine::cli_values::Whole::<u64>::new(0, 3_153_600_000, "s").parser()
    )]
    pub(crate) overlap_s: u64,
    /// Replace an existing output file.
    #[arg(long)]
    pub(crate) force: bool,
}

/// Runs a `spine keys` subcommand.
pub(crate) fn run(cmd: &KeysCmd) -> Result<()> {
    match cmd {
        KeysCmd::Generate(a) => {
            let key = Key::generate(&a.role, Some(now_utime()))?;
            keys::write_key_file(&a.out, std::slice::from_ref(&key), a.force)?;
            spine::outln!(
                "wrote {} (mode 0600): key {} role {} fingerprint {}",
                a.out.display(),
                key.key_id,
                key.role,
                key.fingerprint()
            )?;
            Ok(())
        }
        KeysCmd::Fingerprint(a) => {
            let now = now_utime();
            for f in &a.files {
                let ks = keys::load_key_file(f)?;
                for k in ks {
                    spine::outln!("{}", describe(f, &k, now))?;
                }
            }
            Ok(())
        }
        KeysCmd::Rotate(a) => {
            let old = keys::load_key_file(&a.input)?;
            let now = now_utime();
            let overlap_us = i64::try_from(a.overlap_s)
                .ok()
                .and_then(|s| s.checked_mul(1_000_000))
                .context("--overlap-s is too large")?;
            let (new_keys, new_ids) = keys::rotate(&old, now, overlap_us)
                .with_context(|| format!("rotating {}", a.input.display()))?;
            keys::write_key_file(&a.out, &new_keys, a.force)?;
            spine::outln!(
                "wrote {} (mode 0600): old keys valid until {}, new key(s) {} valid from {}",
                a.out.display(),
                format_rfc3339(now.saturating_add(overlap_us)),
                new_ids.join(", "),
                format_rfc3339(now)
            )?;
            for k in &new_keys {
                spine::outln!("{}", describe(&a.out, k, now))?;
            }
            Ok(())
        }
    }
}

fn describe(f: &std::path::Path, k: &Key, now_us: i64) -> String {
    let state = match k.validity_at(now_us) {
        Validity::Valid => "valid",
        Validity::Expired => "EXPIRED",
        Validity::NotYetValid => "not yet valid",
    };
    format!(
        "{}: key_id {} role {} fingerprint {} not_before {} not_after {} ({state})",
        f.display(),
        k.key_id,
        k.role,
        k.fingerprint(),
        k.not_before_us.map_or("-".into(), format_rfc3339),
        k.not_after_us.map_or("-".into(), format_rfc3339),
    )
}
