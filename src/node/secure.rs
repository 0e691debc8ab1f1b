//! The process side of authenticated channels (SECURITY.md): the `--keys`/`--policy`
//! options, loading them with errors that name the file, re-reading them on SIGHUP (key
//! rotation without a restart), publishing signed or plain messages through one call,
//! and the `auth_*` counters and status note every commanded process reports.
//! The checks themselves live in `crate::auth`, which knows nothing about processes.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use crate::auth::{AuthCounters, KeyRing, Policy, Signer, Verifier};
use crate::lcm::Publisher;
use crate::msg::Message;
use crate::timing::now_utime;
use spine_lcmgen::runtime::EncodeError;

/// Key and policy options of a process that signs or checks command channels
/// (`--keys`, `--policy`).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct AuthOptions {
    /// Key files (mode 0600, made by `spine keys generate`), one or more roles. With
    /// keys, the process signs what it commands and checks what commands it; they are
    /// re-read on SIGHUP. Empty: unauthenticated.
    pub keys: Vec<PathBuf>,
    /// Access policy (TOML; example config/auth/policy.toml): which roles and source ids
    /// may send on which channels. Required with keys by processes that receive commands
    /// (driver, controller, deputy); re-read on SIGHUP.
    pub policy: Option<PathBuf>,
}

impl AuthOptions {
    /// Whether keys are configured.
    pub fn enabled(&self) -> bool {
        !self.keys.is_empty()
    }

    fn ring(&self) -> anyhow::Result<KeyRing> {
        KeyRing::load(&self.keys).map_err(anyhow::Error::from)
    }

    fn load_policy(&self) -> anyhow::Result<Option<Policy>> {
        self.policy
            .as_deref()
            .map(|p| Policy::load(p).map_err(anyhow::Error::from))
            .transpose()
    }

    /// The verifier of a process that receives commands (`what` names them for the
    /// error), or `None` when no keys are configured (unauthenticated, as before).
    pub fn verifier(&self, what: &str) -> anyhow::Result<Option<Verifier>> {
        if !self.enabled() {
            if let Some(p) = &self.policy {
                anyhow::bail!(
                    "--policy {} without --keys: there is nothing to check {what} with \
                     (give the key files of the roles that send them)",
                    p.display()
                );
            }
            return Ok(None);
        }
        let Some(policy) = self.load_policy()? else {
            anyhow::bail!(
                "--keys needs --policy FILE: this process checks {what}, and the policy says \
                 who may send them (example: config/auth/policy.toml)"
            );
        };
        Ok(Some(Verifier::new(self.ring()?, policy)))
    }

    /// The signer of `role`, or `None` when no keys are configured.
    pub fn signer(&self, role: &str, source_id: i64) -> anyhow::Result<Option<Signer>> {
        if !self.enabled() {
            return Ok(None);
        }
        let ring = self.ring()?;
        Signer::new(ring, role, source_id)
            .map(Some)
            .map_err(|e| anyhow::anyhow!("--keys {}: {e}", self.describe()))
    }

    /// Re-reads the key files and the policy into `v`; on error the old ones stay.
    pub fn reload_verifier(&self, v: &mut Verifier) -> anyhow::Result<()> {
        let ring = self.ring()?;
        let policy = self
            .load_policy()?
            .ok_or_else(|| anyhow::anyhow!("no --policy to re-read"))?;
        v.replace_keys(ring, policy);
        Ok(())
    }

    /// Re-reads the key files into `s`; on error the old ones stay.
    pub fn reload_signer(&self, s: &mut Signer) -> anyhow::Result<()> {
        let ring = self.ring()?;
        s.replace_ring(ring)
            .map_err(|e| anyhow::anyhow!("--keys {}: {e}", self.describe()))
    }

    fn describe(&self) -> String {
        let v: Vec<String> = self.keys.iter().map(|p| p.display().to_string()).collect();
        v.join(",")
    }
}

/// Key rotation without a restart: on SIGHUP the process re-reads its key files (and
/// policy) into its signer and verifier, and counts how that went for `status_t`.
pub struct Reloader {
    signal: Arc<AtomicBool>,
    reloads: i64,
    errors: i64,
}

impl Reloader {
    /// Installs the SIGHUP handler.
    pub fn register() -> anyhow::Result<Reloader> {
        let signal = Arc::new(AtomicBool::new(false));
        signal_hook::flag::register(signal_hook::consts::SIGHUP, Arc::clone(&signal))?;
        Ok(Reloader {
            signal,
            reloads: 0,
            errors: 0,
        })
    }

    /// True once per SIGHUP: then call [`Reloader::reload`].
    pub fn asked(&self) -> bool {
        self.signal.swap(false, Ordering::Relaxed)
    }

    /// Re-reads the key files into `signer` and the key files and policy into
    /// `verifier` (whichever this process has); on an error the old keys stay. Says how
    /// it went on stderr, for process `name`.
    pub fn reload(
        &mut self,
        name: &str,
        auth: &AuthOptions,
        signer: Option<&mut Signer>,
        verifier: Option<&mut Verifier>,
    ) {
        let r = if signer.is_none() && verifier.is_none() {
            Err(anyhow::anyhow!("no --keys to re-read"))
        } else {
            signer
                .map_or(Ok(()), |s| auth.reload_signer(s))
                .and_then(|()| verifier.map_or(Ok(()), |v| auth.reload_verifier(v)))
        };
        match r {
            Ok(()) => {
                self.reloads += 1;
                eprintln!("{name}: SIGHUP: re-read the key files and policy");
            }
            Err(e) => {
                self.errors += 1;
                eprintln!("{name}: SIGHUP: keeping the old keys: {e}");
            }
        }
    }

    /// `auth_reloads` and `auth_reload_errors` for `status_t`.
    pub fn counters(&self) -> [(&'static str, i64); 2] {
        [
            ("auth_reloads", self.reloads),
            ("auth_reload_errors", self.errors),
        ]
    }
}

/// Publishes `msg` on `channel`: inside a `signed_t` when a signer is given, plain
/// otherwise. The envelope is stamped with the wall clock now.
pub fn publish<T: Message>(
    publisher: &Publisher,
    signer: Option<&mut Signer>,
    channel: &str,
    msg: &T,
) -> anyhow::Result<()> {
    publish_buffered(publisher, signer, channel, msg, &mut Vec::new())
}

/// As [`publish`], encoding (and signing) into `buf`, which the caller keeps from one
/// message to the next: the control loops' version, which allocates nothing once `buf`
/// has grown to the message's size.
pub fn publish_buffered<T: Message>(
    publisher: &Publisher,
    signer: Option<&mut Signer>,
    channel: &str,
    msg: &T,
    buf: &mut Vec<u8>,
) -> anyhow::Result<()> {
    let n = match signer {
        Some(s) => {
            s.sign_message_into(channel, now_utime(), msg, buf)
                .map_err(|e| anyhow::anyhow!("signing for {channel}: {e}"))?;
            buf.len()
        }
        // plain: written over the buffer's old bytes (no zero fill, as lcm-gen's C
        // encode into a kept buffer), which grows only when a message is larger
        None => match msg.encode_to_slice(buf) {
            Err(EncodeError::BufferTooSmall { needed, .. }) => {
                buf.resize(needed, 0);
                msg.encode_to_slice(buf)
            }
            done => done,
        }
        .map_err(|e| anyhow::anyhow!("encoding {} for {channel}: {e}", T::TYPE_NAME))?,
    };
    publisher
        .publish_raw(channel, &buf[..n])
        .map_err(anyhow::Error::from)
}

/// The `auth_*` status counters of a commanded process: `auth_enabled` and, with a
/// verifier, every accept/reject count.
pub fn status_counters(counters: Option<&AuthCounters>) -> Vec<(&'static str, i64)> {
    let mut v = vec![("auth_enabled", i64::from(counters.is_some()))];
    if let Some(c) = counters {
        v.extend(c.status_counters());
    }
    v
}

/// What a commanded process adds to its status reason: that it is unauthenticated, or
/// that it rejected commands since the last heartbeat (`rejected_before` is the total
/// then; updated).
pub fn status_note(
    what: &str,
    counters: Option<&AuthCounters>,
    rejected_before: &mut u64,
) -> Option<String> {
    let Some(c) = counters else {
        return Some(format!("{what} are unauthenticated (no --keys)"));
    };
    let total = c.rejected_total();
    let grew = total > *rejected_before;
    *rejected_before = total;
    match (grew, c.last_reject) {
        (true, Some(r)) => Some(format!("rejecting {what} (latest: {r})")),
        _ => None,
    }
}

/// `reason` with `note` appended ("; " between).
pub fn with_note(reason: String, note: Option<String>) -> String {
    match note {
        None => reason,
        Some(n) if reason.is_empty() => n,
        Some(n) => format!("{reason}; {n}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::auth::Reject;

    #[test]
    fn status_note_says_unauthenticated_or_reports_new_rejects_once() {
        let mut seen = 0;
        let note = status_note("commands", None, &mut seen);
        assert_eq!(
            note.as_deref(),
            Some("commands are unauthenticated (no --keys)")
        );
        let mut c = AuthCounters::default();
        assert_eq!(status_note("commands", Some(&c), &mut seen), None);
        c.count(Err(Reject::BadMac));
        let n = status_note("commands", Some(&c), &mut seen).expect("a note");
        assert!(
            n.starts_with("rejecting commands (latest: MAC mismatch"),
            "{n}"
        );
        // nothing new since: no note
        assert_eq!(status_note("commands", Some(&c), &mut seen), None);
        let v = status_counters(Some(&c));
        assert_eq!(v[0], ("auth_enabled", 1));
        assert!(v.contains(&("auth_rejected_bad_mac", 1)));
        assert_eq!(status_counters(None), vec![("auth_enabled", 0)]);
        assert_eq!(with_note("a".into(), Some("b".into())), "a; b");
        assert_eq!(with_note(String::new(), Some("b".into())), "b");
        assert_eq!(with_note("a".into(), None), "a");
    }

    #[test]
    fn options_are_checked_together() {
        let none = AuthOptions::default();
        assert!(none.verifier("x").expect("no keys is fine").is_none());
        assert!(none.signer("controller", 1).expect("fine").is_none());
        let policy_only = AuthOptions {
            keys: vec![],
            policy: Some("p.toml".into()),
        };
        let e = policy_only.verifier("x").expect_err("policy without keys");
        assert!(e.to_string().contains("without --keys"));
        let keys_only = AuthOptions {
            keys: vec!["k.key".into()],
            policy: None,
        };
        let e = keys_only
            .verifier("setpoints")
            .expect_err("keys without policy");
        assert!(e.to_string().contains("--keys needs --policy"));
    }
}
