//! Access policy: which roles and source ids may send on which protected channels, the
//! binding of source ids to roles, and the verifier's time tolerance. Loaded from TOML
//! (format in SECURITY.md; example in the module docs of [`crate`]).
//!
//! A channel is `<PREFIX>/<SUFFIX>`, split at the first `/`: the prefix names the robot
//! (its driver), e.g. `BALANCER`, or `SPINE` for the deputies; the suffix is the channel
//! kind: `MOTOR_COMMAND`, `SETPOINT`, `ESTOP` (meaning: may RELEASE the e-stop — assertion
//! needs no permission) or `DEPUTY/ORDERS`. Matching is exact (or `*`), never a regex, so a
//! rule reads the way it acts.

use std::collections::HashMap;
use std::path::Path;

use super::Reject;

/// Default `tolerance_ms`: |sender utime - local receive time| accepted.
pub const DEFAULT_TOLERANCE_MS: u64 = 500;
/// Default `max_sources`: (key, source) pairs whose last sequence number is remembered.
pub const DEFAULT_MAX_SOURCES: usize = 1024;

/// Errors reading a policy.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// The policy file could not be read.
    #[error("{path}: {err}")]
    Io {
        /// The policy file.
        path: String,
        /// What the operating system reported.
        err: std::io::Error,
    },
    /// The policy is not valid TOML of the policy's shape, or its values are invalid.
    #[error("{path}: invalid policy: {message}")]
    Parse {
        /// The policy file, or whatever origin the text was given with.
        path: String,
        /// What is wrong.
        message: String,
    },
}

/// Who is asking: a role (from the key that made the MAC) or a source id.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Principal<'a> {
    /// A role, as authenticated by a key.
    Role(&'a str),
    /// A source id (which also has the permissions of the role it is bound to).
    Source(i64),
}

/// One `[[allow]]` rule: these roles or source ids may send on these channels of these
/// robots.
#[derive(Clone, Debug, PartialEq, Eq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rule {
    /// Roles the rule allows (keys of these roles, and source ids bound to them).
    #[serde(default)]
    pub roles: Vec<String>,
    /// Source ids the rule allows, whatever role's key signs for them (a source id bound
    /// to a role still needs a key of that role).
    #[serde(default)]
    pub sources: Vec<i64>,
    /// Channel prefixes (robot names in upper case, `SPINE` for deputies); `*` = any.
    pub robots: Vec<String>,
    /// Channel suffixes: `MOTOR_COMMAND`, `SETPOINT`, `ESTOP` (release), `DEPUTY/ORDERS`;
    /// `*` = any.
    pub channels: Vec<String>,
}

/// One `[[source]]` binding: this source id belongs to this role, and only a key of that
/// role may sign with it.
#[derive(Clone, Debug, PartialEq, Eq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SourceBinding {
    /// The source id.
    pub id: i64,
    /// The role whose keys alone may sign with it.
    pub role: String,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct PolicyRaw {
    tolerance_ms: Option<u64>,
    max_sources: Option<usize>,
    #[serde(default)]
    require_bound_sources: bool,
    #[serde(default)]
    source: Vec<SourceBinding>,
    #[serde(default)]
    allow: Vec<Rule>,
}

/// The access policy.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Policy {
    /// |utime - local receive time| accepted, µs.
    pub tolerance_us: i64,
    /// How many (key, source) sequence states a verifier keeps.
    pub max_sources: usize,
    /// Reject source ids that no `[[source]]` binds (default false: any source id may be
    /// used by a key whose role a rule allows).
    pub require_bound_sources: bool,
    /// The `[[allow]]` rules; a message is allowed if any rule allows it.
    pub rules: Vec<Rule>,
    sources: HashMap<i64, String>,
}

impl Default for Policy {
    /// Nothing is allowed; tolerance 500 ms.
    fn default() -> Policy {
        Policy {
            tolerance_us: (DEFAULT_TOLERANCE_MS * 1000) as i64,
            max_sources: DEFAULT_MAX_SOURCES,
            require_bound_sources: false,
            rules: Vec::new(),
            sources: HashMap::new(),
        }
    }
}

impl Policy {
    /// Parses policy TOML; `origin` names it in errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Policy, PolicyError> {
        let bad = |message: String| PolicyError::Parse {
            path: origin.to_owned(),
            message,
        };
        let raw: PolicyRaw = toml::from_str(text).map_err(|e| bad(e.to_string()))?;
        let tol_ms = raw.tolerance_ms.unwrap_or(DEFAULT_TOLERANCE_MS);
        if tol_ms == 0 || tol_ms > 3_600_000 {
            return Err(bad(format!(
                "tolerance_ms = {tol_ms}: must be 1 to 3600000 (1 ms to 1 h)"
            )));
        }
        let max_sources = raw.max_sources.unwrap_or(DEFAULT_MAX_SOURCES);
        if max_sources == 0 {
            return Err(bad("max_sources must be at least 1".into()));
        }
        let mut sources = HashMap::new();
        for s in raw.source {
            if let Some(old) = sources.insert(s.id, s.role.clone()) {
                if old != s.role {
                    return Err(bad(format!(
                        "source id {} is bound to two roles ({old:?} and {:?})",
                        s.id, s.role
                    )));
                }
            }
        }
        for (i, r) in raw.allow.iter().enumerate() {
            if r.roles.is_empty() && r.sources.is_empty() {
                return Err(bad(format!(
                    "[[allow]] #{i}: names no roles and no sources"
                )));
            }
            if r.robots.is_empty() || r.channels.is_empty() {
                return Err(bad(format!(
                    "[[allow]] #{i}: needs robots = [...] and channels = [...] (use [\"*\"] for any)"
                )));
            }
            if let Some(c) = r
                .channels
                .iter()
                .find(|c| c.starts_with('/') || c.is_empty())
            {
                return Err(bad(format!(
                    "[[allow]] #{i}: channel {c:?} must be a suffix such as \"MOTOR_COMMAND\""
                )));
            }
        }
        Ok(Policy {
            tolerance_us: (tol_ms * 1000) as i64,
            max_sources,
            require_bound_sources: raw.require_bound_sources,
            rules: raw.allow,
            sources,
        })
    }

    /// Reads a policy file. Policies are not secret, but should be writable only by the
    /// deployment's owner.
    pub fn load(path: &Path) -> Result<Policy, PolicyError> {
        let text = std::fs::read_to_string(path).map_err(|err| PolicyError::Io {
            path: path.display().to_string(),
            err,
        })?;
        Policy::from_toml_str(&text, &path.display().to_string())
    }

    /// The role a source id is bound to, if any.
    pub fn bound_role(&self, source_id: i64) -> Option<&str> {
        self.sources.get(&source_id).map(String::as_str)
    }

    /// Whether `who` may send on `channel`. A source id bound to a role also has that
    /// role's permissions. For `<PREFIX>/ESTOP` this is the permission to RELEASE.
    pub fn allows(&self, who: Principal<'_>, channel: &str) -> bool {
        let Some((prefix, suffix)) = channel.split_once('/') else {
            return false;
        };
        let bound = match who {
            Principal::Source(s) => self.bound_role(s),
            Principal::Role(_) => None,
        };
        self.rules.iter().any(|r| {
            let who_ok = match who {
                Principal::Role(role) => r.roles.iter().any(|x| x == role),
                Principal::Source(s) => {
                    r.sources.contains(&s) || bound.is_some_and(|b| r.roles.iter().any(|x| x == b))
                }
            };
            who_ok
                && r.robots.iter().any(|x| x == "*" || x == prefix)
                && r.channels.iter().any(|x| x == "*" || x == suffix)
        })
    }

    /// The verifier's check for an authenticated message: the source id must not be bound
    /// to another role (and must be bound at all if `require_bound_sources`), and the key's
    /// role or the source id must be allowed on the channel.
    pub fn authorise(&self, role: &str, source_id: i64, channel: &str) -> Result<(), Reject> {
        match self.bound_role(source_id) {
            Some(b) if b != role => return Err(Reject::NotAuthorised),
            None if self.require_bound_sources => return Err(Reject::NotAuthorised),
            _ => {}
        }
        let src_rule = self.rules.iter().any(|r| r.sources.contains(&source_id));
        if self.allows(Principal::Role(role), channel)
            || (src_rule && self.allows_source_only(source_id, channel))
        {
            Ok(())
        } else {
            Err(Reject::NotAuthorised)
        }
    }

    fn allows_source_only(&self, source_id: i64, channel: &str) -> bool {
        let Some((prefix, suffix)) = channel.split_once('/') else {
            return false;
        };
        self.rules.iter().any(|r| {
            r.sources.contains(&source_id)
                && r.robots.iter().any(|x| x == "*" || x == prefix)
                && r.channels.iter().any(|x| x == "*" || x == suffix)
        })
    }

    /// Whether an authenticated `role` / `source_id` may release the e-stop of the robot
    /// whose channels start with `prefix` (assertion is always allowed).
    pub fn may_release_estop(&self, role: &str, source_id: i64, prefix: &str) -> bool {
        self.authorise(role, source_id, &format!("{prefix}/ESTOP"))
            .is_ok()
    }
}
