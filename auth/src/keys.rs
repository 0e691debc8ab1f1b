//! Shared-secret keys for message authentication: the key file format (TOML), loading with
//! ssh-style permission checks (a file readable by group or other is refused), writing with
//! mode 0600, fingerprints, validity windows for rotation, and the key ring a process holds.
//!
//! Key file (SECURITY.md):
//!
//! ```toml
//! # spine key file: keep secret, mode 0600
//! [[key]]
//! key_id = "controller-3f2a9c1d8e7b6a50"
//! role = "controller"
//! secret = "<64 hex digits: 32 random bytes>"
//! not_before = 2026-12-12T15:00:00Z   # optional, RFC 3339 (TOML datetime with offset)
//! not_after = 2026-12-12T16:00:00Z    # optional; absent = never expires
//! ```

use std::collections::HashMap;
use std::fmt;
use std::io::{Read, Write};
use std::os::unix::fs::{MetadataExt, OpenOptionsExt, PermissionsExt};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use hmac::{Hmac, Mac};
use sha2::{Digest, Sha256};

/// HMAC-SHA256, the MAC of `signed_t`.
pub type HmacSha256 = Hmac<Sha256>;

/// Secret length written by `spine keys generate`, bytes.
pub const SECRET_LEN: usize = 32;
/// Shortest secret a key file may hold, bytes (HMAC-SHA256 wants at least 16).
pub const MIN_SECRET_LEN: usize = 16;
/// Longest secret, bytes (longer than SHA-256's block is hashed by HMAC anyway).
pub const MAX_SECRET_LEN: usize = 64;
/// Longest key id, bytes.
pub const MAX_KEY_ID_LEN: usize = 64;
/// Largest key file read, bytes.
pub const MAX_KEY_FILE_LEN: u64 = 1 << 20;

/// Errors loading, parsing or writing keys.
#[derive(Debug, thiserror::Error)]
pub enum KeyError {
    /// Reading or writing a key file failed.
    #[error("{path}: {err}")]
    Io {
        /// The key file.
        path: PathBuf,
        /// What the operating system reported.
        err: std::io::Error,
    },
    /// Group or other may read or write the key file.
    #[error(
        "{path}: permissions {mode:04o} are too open: a key file must not be readable or \
         writable by group or other (like ssh's private keys). Fix with: chmod 600 {path}"
    )]
    Permissions {
        /// The key file.
        path: PathBuf,
        /// Its permission bits (`mode & 0o7777`).
        mode: u32,
    },
    /// The key file belongs to another user than this process's (and not to root).
    #[error(
        "{path}: owned by uid {owner}, but this process runs as uid {me}: a key file must \
         belong to the user that runs spine (or root), like ssh's private keys"
    )]
    Owner {
        /// The key file.
        path: PathBuf,
        /// The uid that owns it.
        owner: u32,
        /// This process's effective uid.
        me: u32,
    },
    /// The path is not a regular file.
    #[error("{path}: not a regular file")]
    NotAFile {
        /// The path given as a key file.
        path: PathBuf,
    },
    /// The key file is larger than [`MAX_KEY_FILE_LEN`].
    #[error("{path}: larger than {MAX_KEY_FILE_LEN} bytes; not a key file")]
    TooLarge {
        /// The key file.
        path: PathBuf,
    },
    /// Writing would replace an existing file, and overwriting was not asked for.
    #[error("{path}: already exists (pass --force to overwrite)")]
    Exists {
        /// The file that exists.
        path: PathBuf,
    },
    /// The key file is not valid TOML of the key file's shape.
    #[error("{path}: invalid key file: {message}")]
    Parse {
        /// The key file.
        path: PathBuf,
        /// What the TOML parser reported.
        message: String,
    },
    /// One `[[key]]` entry is invalid (bad secret, date, id, role or window).
    #[error("{path}: key {index} ({key_id:?}): {message}")]
    BadKey {
        /// The key file.
        path: PathBuf,
        /// Position of the entry in the file, from 0.
        index: usize,
        /// The entry's `key_id`, as written.
        key_id: String,
        /// What is wrong with it.
        message: String,
    },
    /// The key file holds no `[[key]]` entry.
    #[error("{path}: no [[key]] entries")]
    Empty {
        /// The key file.
        path: PathBuf,
    },
    /// A [`KeyRing`] was given two different keys under one id.
    #[error(
        "key id {key_id:?} appears twice with different secrets or roles ({first} and {second})"
    )]
    Conflict {
        /// The id both keys have.
        key_id: String,
        /// The key already in the ring: role, fingerprint and validity window.
        first: String,
        /// The key added, described the same way.
        second: String,
    },
    /// Invalid arguments: a key's id, role, secret length or window, a file name, or a
    /// rotation's overlap.
    #[error("{0}")]
    Invalid(String),
    /// The operating system's random number generator failed while generating a key.
    #[error("the operating system's random number generator failed: {0}")]
    Random(#[source] getrandom::Error),
}

/// One key: an id, the role it authenticates, the secret and its validity window.
#[derive(Clone)]
pub struct Key {
    /// The key's id, unique in a [`KeyRing`] (`spine keys generate` makes
    /// `<role>-<fingerprint>`).
    pub key_id: String,
    /// The role the key authenticates (e.g. `controller`), which the access policy
    /// grants channels to.
    pub role: String,
    secret: Vec<u8>,
    /// Valid from this time, microseconds since the UNIX epoch (`None`: always was).
    pub not_before_us: Option<i64>,
    /// Valid until this time inclusive, microseconds since the UNIX epoch (`None`: never expires).
    pub not_after_us: Option<i64>,
    /// HMAC state with the key pads already hashed (cloned per message).
    mac: HmacSha256,
}

impl PartialEq for Key {
    fn eq(&self, o: &Key) -> bool {
        self.key_id == o.key_id
            && self.role == o.role
            && self.secret == o.secret
            && self.not_before_us == o.not_before_us
            && self.not_after_us == o.not_after_us
    }
}
impl Eq for Key {}

impl fmt::Debug for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Key")
            .field("key_id", &self.key_id)
            .field("role", &self.role)
            .field("fingerprint", &self.fingerprint())
            .field("not_before_us", &self.not_before_us)
            .field("not_after_us", &self.not_after_us)
            .finish_non_exhaustive()
    }
}

/// Where a time lies relative to a key's validity window.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Validity {
    /// Before `not_before`.
    NotYetValid,
    /// Inside the window.
    Valid,
    /// After `not_after`.
    Expired,
}

impl Key {
    /// A key from its parts; checks the id, role and secret length.
    pub fn new(
        key_id: &str,
        role: &str,
        secret: Vec<u8>,
        not_before_us: Option<i64>,
        not_after_us: Option<i64>,
    ) -> Result<Key, KeyError> {
        check_name("key_id", key_id, MAX_KEY_ID_LEN)?;
        check_name("role", role, MAX_KEY_ID_LEN)?;
        if !(MIN_SECRET_LEN..=MAX_SECRET_LEN).contains(&secret.len()) {
            return Err(KeyError::Invalid(format!(
                "secret is {} bytes; it must be {MIN_SECRET_LEN} to {MAX_SECRET_LEN}",
                secret.len()
            )));
        }
        if let (Some(a), Some(b)) = (not_before_us, not_after_us) {
            if b < a {
                return Err(KeyError::Invalid(format!(
                    "not_after ({}) is before not_before ({})",
                    format_rfc3339(b),
                    format_rfc3339(a)
                )));
            }
        }
        let mac = HmacSha256::new_from_slice(&secret)
            .map_err(|e| KeyError::Invalid(format!("HMAC rejected the secret: {e}")))?;
        Ok(Key {
            key_id: key_id.to_owned(),
            role: role.to_owned(),
            secret,
            not_before_us,
            not_after_us,
            mac,
        })
    }

    /// A fresh random key for `role`, valid from `not_before_us`, with the id
    /// `<role>-<fingerprint>`.
    pub fn generate(role: &str, not_before_us: Option<i64>) -> Result<Key, KeyError> {
        check_name("role", role, MAX_KEY_ID_LEN - 17)?;
        let mut secret = vec![0u8; SECRET_LEN];
        getrandom::getrandom(&mut secret).map_err(KeyError::Random)?;
        let fp = fingerprint_of(&secret);
        Key::new(&format!("{role}-{fp}"), role, secret, not_before_us, None)
    }

    /// The first 8 bytes of SHA-256 of the secret, as 16 hex digits: safe to print, log
    /// and compare between hosts.
    pub fn fingerprint(&self) -> String {
        fingerprint_of(&self.secret)
    }

    /// The secret (for the MAC). Never print it.
    pub fn secret(&self) -> &[u8] {
        &self.secret
    }

    /// Where `t_us` lies relative to the validity window.
    pub fn validity_at(&self, t_us: i64) -> Validity {
        if self.not_before_us.is_some_and(|nb| t_us < nb) {
            Validity::NotYetValid
        } else if self.not_after_us.is_some_and(|na| t_us > na) {
            Validity::Expired
        } else {
            Validity::Valid
        }
    }

    /// HMAC-SHA256 keyed with this secret (key pads hashed once; clone per message).
    pub fn mac(&self) -> HmacSha256 {
        self.mac.clone()
    }
}

/// Fingerprint of a secret: first 8 bytes of SHA-256, hex.
pub fn fingerprint_of(secret: &[u8]) -> String {
    let d = Sha256::digest(secret);
    hex(&d[..8])
}

fn check_name(what: &str, s: &str, max: usize) -> Result<(), KeyError> {
    if s.is_empty() || s.len() > max {
        return Err(KeyError::Invalid(format!(
            "{what} {s:?} must be 1 to {max} characters"
        )));
    }
    if !s
        .bytes()
        .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'-' | b'_' | b'.'))
    {
        return Err(KeyError::Invalid(format!(
            "{what} {s:?} may only contain ASCII letters, digits, '-', '_' and '.'"
        )));
    }
    Ok(())
}

/// Lower-case hex of bytes.
pub fn hex(bytes: &[u8]) -> String {
    const D: &[u8; 16] = b"0123456789abcdef";
    let mut s = String::with_capacity(bytes.len() * 2);
    for b in bytes {
        s.push(char::from(D[usize::from(b >> 4)]));
        s.push(char::from(D[usize::from(b & 15)]));
    }
    s
}

/// Bytes from hex (either case, even length).
pub fn unhex(s: &str) -> Option<Vec<u8>> {
    let b = s.as_bytes();
    if b.len() & 1 == 1 {
        return None;
    }
    let nib = |c: u8| match c {
        b'0'..=b'9' => Some(c - b'0'),
        b'a'..=b'f' => Some(c - b'a' + 10),
        b'A'..=b'F' => Some(c - b'A' + 10),
        _ => None,
    };
    b.chunks_exact(2)
        .map(|p| Some((nib(p[0])? << 4) | nib(p[1])?))
        .collect()
}

// ---------------------------------------------------------------------------------------
// Time: TOML datetimes (RFC 3339 with an offset) <-> microseconds since the UNIX epoch.

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant's algorithm).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// The proleptic Gregorian (year, month, day) of a day count since 1970-01-01.
pub fn civil_from_days(z: i64) -> (i64, i64, i64) {
    let z = z + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    (if m <= 2 { y + 1 } else { y }, m, d)
}

/// A TOML datetime with date, time and offset, as µs since the UNIX epoch.
fn datetime_to_us(dt: &toml::value::Datetime) -> Result<i64, String> {
    let (Some(date), Some(time), Some(offset)) = (dt.date, dt.time, dt.offset) else {
        return Err(format!(
            "{dt} must be a full date-time with an offset, e.g. 2026-12-12T15:00:00Z"
        ));
    };
    let days = days_from_civil(
        i64::from(date.year),
        i64::from(date.month),
        i64::from(date.day),
    );
    let secs = days * 86_400
        + i64::from(time.hour) * 3600
        + i64::from(time.minute) * 60
        + i64::from(time.second);
    let off_min = match offset {
        toml::value::Offset::Z => 0,
        toml::value::Offset::Custom { minutes } => i64::from(minutes),
    };
    Ok((secs - off_min * 60) * 1_000_000 + i64::from(time.nanosecond / 1000))
}

/// µs since the UNIX epoch as RFC 3339 UTC, e.g. `2026-12-12T15:00:00.250000Z`
/// (fraction only when nonzero).
pub fn format_rfc3339(t_us: i64) -> String {
    let secs = t_us.div_euclid(1_000_000);
    let us = t_us.rem_euclid(1_000_000);
    let (y, m, d) = civil_from_days(secs.div_euclid(86_400));
    let sod = secs.rem_euclid(86_400);
    let (hh, mm, ss) = (sod / 3600, sod / 60 % 60, sod % 60);
    if us == 0 {
        format!("{y:04}-{m:02}-{d:02}T{hh:02}:{mm:02}:{ss:02}Z")
    } else {
        format!("{y:04}-{m:02}-{d:02}T{hh:02}:{mm:02}:{ss:02}.{us:06}Z")
    }
}

// ---------------------------------------------------------------------------------------
// Files.

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct FileRaw {
    #[serde(default)]
    key: Vec<KeyRaw>,
}

#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct KeyRaw {
    key_id: String,
    role: String,
    secret: String,
    not_before: Option<toml::value::Datetime>,
    not_after: Option<toml::value::Datetime>,
}

/// Parses key file text (no permission check; `path` only names it in errors).
pub fn parse_key_file(text: &str, path: &Path) -> Result<Vec<Key>, KeyError> {
    let raw: FileRaw = toml::from_str(text).map_err(|e| KeyError::Parse {
        path: path.to_owned(),
        message: e.to_string(),
    })?;
    if raw.key.is_empty() {
        return Err(KeyError::Empty {
            path: path.to_owned(),
        });
    }
    let mut keys = Vec::with_capacity(raw.key.len());
    for (index, k) in raw.key.into_iter().enumerate() {
        let bad = |message: String| KeyError::BadKey {
            path: path.to_owned(),
            index,
            key_id: k.key_id.clone(),
            message,
        };
        let secret = unhex(k.secret.trim())
            .ok_or_else(|| bad("secret must be an even number of hex digits".into()))?;
        let nb = k.not_before.as_ref().map(datetime_to_us).transpose();
        let na = k.not_after.as_ref().map(datetime_to_us).transpose();
        let nb = nb.map_err(|m| bad(format!("not_before: {m}")))?;
        let na = na.map_err(|m| bad(format!("not_after: {m}")))?;
        let key = Key::new(&k.key_id, &k.role, secret, nb, na).map_err(|e| bad(e.to_string()))?;
        keys.push(key);
    }
    Ok(keys)
}

/// Key file text for `keys` (the format [`parse_key_file`] reads).
pub fn format_key_file(keys: &[Key]) -> String {
    let mut s = String::from(
        "# spine key file (SECURITY.md). SECRET: keep mode 0600, copy only to the hosts\n\
         # that sign or verify this role's messages. Fingerprints are safe to compare aloud.\n",
    );
    for k in keys {
        s.push_str("\n[[key]]\n");
        s.push_str(&format!("key_id = \"{}\"\n", k.key_id));
        s.push_str(&format!("role = \"{}\"\n", k.role));
        s.push_str(&format!("secret = \"{}\"\n", hex(&k.secret)));
        s.push_str(&format!("# fingerprint {}\n", k.fingerprint()));
        if let Some(t) = k.not_before_us {
            s.push_str(&format!("not_before = {}\n", format_rfc3339(t)));
        }
        if let Some(t) = k.not_after_us {
            s.push_str(&format!("not_after = {}\n", format_rfc3339(t)));
        }
    }
    s
}

/// Reads a key file, refusing one that group or other may read or write (mode & 0o077)
/// or that belongs to another user than this process's (root's files are accepted), like
/// ssh does for private keys. Mode and owner are checked on the opened file.
pub fn load_key_file(path: &Path) -> Result<Vec<Key>, KeyError> {
    let io = |err| KeyError::Io {
        path: path.to_owned(),
        err,
    };
    let mut f = std::fs::File::open(path).map_err(io)?;
    let meta = f.metadata().map_err(io)?;
    if !meta.is_file() {
        return Err(KeyError::NotAFile {
            path: path.to_owned(),
        });
    }
    let mode = meta.permissions().mode() & 0o7777;
    if mode & 0o077 != 0 {
        return Err(KeyError::Permissions {
            path: path.to_owned(),
            mode,
        });
    }
    if let Some(me) = effective_uid() {
        if meta.uid() != me && meta.uid() != 0 {
            return Err(KeyError::Owner {
                path: path.to_owned(),
                owner: meta.uid(),
                me,
            });
        }
    }
    if meta.size() > MAX_KEY_FILE_LEN {
        return Err(KeyError::TooLarge {
            path: path.to_owned(),
        });
    }
    let mut text = String::new();
    Read::by_ref(&mut f)
        .take(MAX_KEY_FILE_LEN)
        .read_to_string(&mut text)
        .map_err(io)?;
    parse_key_file(&text, path)
}

/// This process's effective uid, from the owner of `/proc/self` (Linux; `None` elsewhere,
/// and then the owner check is skipped).
fn effective_uid() -> Option<u32> {
    std::fs::metadata("/proc/self").ok().map(|m| m.uid())
}

/// Writes a key file with mode 0600 (through a temporary file in the same folder, then a
/// rename, so a reader never sees half a file). Refuses to replace an existing file unless
/// `overwrite`.
pub fn write_key_file(path: &Path, keys: &[Key], overwrite: bool) -> Result<(), KeyError> {
    let io = |err| KeyError::Io {
        path: path.to_owned(),
        err,
    };
    if !overwrite && path.exists() {
        return Err(KeyError::Exists {
            path: path.to_owned(),
        });
    }
    let file_name = path
        .file_name()
        .ok_or_else(|| KeyError::Invalid(format!("{}: not a file name", path.display())))?;
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(file_name);
    tmp_name.push(format!(".tmp-{}", std::process::id()));
    let tmp = path.with_file_name(tmp_name);
    // errors name the file asked for, not the temporary one
    let tmp_io = io;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(&tmp)
        .map_err(tmp_io)?;
    let r = (|| {
        // the umask can only clear bits; set 0600 exactly anyway
        f.set_permissions(std::fs::Permissions::from_mode(0o600))?;
        f.write_all(format_key_file(keys).as_bytes())?;
        f.sync_all()
    })();
    drop(f);
    if let Err(e) = r {
        let _ = std::fs::remove_file(&tmp);
        return Err(tmp_io(e));
    }
    if !overwrite && path.exists() {
        let _ = std::fs::remove_file(&tmp);
        return Err(KeyError::Exists {
            path: path.to_owned(),
        });
    }
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        io(e)
    })
}

// ---------------------------------------------------------------------------------------
// The key ring.

/// The keys a process holds, by id. Cheap to clone (keys are shared).
#[derive(Clone, Debug, Default)]
pub struct KeyRing {
    keys: HashMap<String, Arc<Key>>,
}

impl KeyRing {
    /// An empty ring.
    pub fn new() -> KeyRing {
        KeyRing::default()
    }

    /// A ring from several key files (e.g. one per role), each permission-checked.
    pub fn load<P: AsRef<Path>>(paths: &[P]) -> Result<KeyRing, KeyError> {
        let mut ring = KeyRing::new();
        for p in paths {
            for k in load_key_file(p.as_ref())? {
                ring.add(k)?;
            }
        }
        Ok(ring)
    }

    /// Adds a key. The same id twice is fine if it is the same key (e.g. one file per role
    /// plus a rotated file); a different secret, role or window under one id is an error.
    pub fn add(&mut self, key: Key) -> Result<(), KeyError> {
        if let Some(old) = self.keys.get(&key.key_id) {
            if **old == key {
                return Ok(());
            }
            return Err(KeyError::Conflict {
                key_id: key.key_id.clone(),
                first: describe(old),
                second: describe(&key),
            });
        }
        self.keys.insert(key.key_id.clone(), Arc::new(key));
        Ok(())
    }

    /// The key with this id.
    pub fn get(&self, key_id: &str) -> Option<&Arc<Key>> {
        self.keys.get(key_id)
    }

    /// Every key, sorted by role then not_before.
    pub fn keys(&self) -> Vec<&Arc<Key>> {
        let mut v: Vec<&Arc<Key>> = self.keys.values().collect();
        v.sort_by(|a, b| {
            (
                a.role.as_str(),
                a.not_before_us.unwrap_or(i64::MIN),
                &a.key_id,
            )
                .cmp(&(
                    b.role.as_str(),
                    b.not_before_us.unwrap_or(i64::MIN),
                    &b.key_id,
                ))
        });
        v
    }

    /// Number of keys held.
    pub fn len(&self) -> usize {
        self.keys.len()
    }

    /// Whether the ring holds no key.
    pub fn is_empty(&self) -> bool {
        self.keys.is_empty()
    }

    /// The key a signer of `role` uses at `t_us`: of the keys valid then, the one that
    /// became valid last (so after a rotation the new key signs and the old one only
    /// verifies during the overlap). Ties go to the later-expiring key, then the id.
    pub fn signing_key(&self, role: &str, t_us: i64) -> Option<&Arc<Key>> {
        self.keys
            .values()
            .filter(|k| k.role == role && k.validity_at(t_us) == Validity::Valid)
            .max_by(|a, b| {
                (
                    a.not_before_us.unwrap_or(i64::MIN),
                    a.not_after_us.unwrap_or(i64::MAX),
                    &a.key_id,
                )
                    .cmp(&(
                        b.not_before_us.unwrap_or(i64::MIN),
                        b.not_after_us.unwrap_or(i64::MAX),
                        &b.key_id,
                    ))
            })
    }
}

fn describe(k: &Key) -> String {
    format!(
        "role {}, fingerprint {}, {} .. {}",
        k.role,
        k.fingerprint(),
        k.not_before_us.map_or("-".into(), format_rfc3339),
        k.not_after_us.map_or("-".into(), format_rfc3339)
    )
}

/// Rotation: `old` keys get `not_after = min(their not_after, now + overlap)`, and a new
/// key for each role among them, valid from `now_us`, is added. Returns the new file's
/// keys (old ones first) and the new keys' ids.
pub fn rotate(
    old: &[Key],
    now_us: i64,
    overlap_us: i64,
) -> Result<(Vec<Key>, Vec<String>), KeyError> {
    if overlap_us < 0 {
        return Err(KeyError::Invalid("the overlap must not be negative".into()));
    }
    let end = now_us.saturating_add(overlap_us);
    let mut out = Vec::with_capacity(old.len() + 1);
    let mut roles: Vec<String> = Vec::new();
    for k in old {
        // keys already dead before now are dropped from the rotated file
        if k.validity_at(now_us) == Validity::Expired {
            continue;
        }
        let mut k = k.clone();
        k.not_after_us = Some(k.not_after_us.map_or(end, |na| na.min(end)));
        if k.not_before_us.is_some_and(|nb| nb > end) {
            // a key not yet valid that would expire before it starts: drop it
            continue;
        }
        if !roles.contains(&k.role) {
            roles.push(k.role.clone());
        }
        out.push(k);
    }
    if roles.is_empty() {
        return Err(KeyError::Invalid(
            "nothing to rotate: every key in the file has already expired \
             (generate a new key with `spine keys generate`)"
                .into(),
        ));
    }
    let mut new_ids = Vec::new();
    for role in roles {
        let k = Key::generate(&role, Some(now_us))?;
        new_ids.push(k.key_id.clone());
        out.push(k);
    }
    Ok((out, new_ids))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_round_trip_and_known_dates() {
        assert_eq!(days_from_civil(1970, 1, 1), 0);
        assert_eq!(days_from_civil(2000, 3, 1), 11_017);
        for z in [-1_000_000i64, -1, 0, 1, 11_016, 20_000, 2_000_000] {
            let (y, m, d) = civil_from_days(z);
            assert_eq!(days_from_civil(y, m, d), z);
        }
        let dt: toml::value::Datetime = "2026-12-12T15:00:00.25+01:00".parse().unwrap();
        let us = datetime_to_us(&dt).unwrap();
        assert_eq!(format_rfc3339(us), "2026-12-12T14:00:00.250000Z");
        let back: toml::value::Datetime = format_rfc3339(us).parse().unwrap();
        assert_eq!(datetime_to_us(&back).unwrap(), us);
        let local: toml::value::Datetime = "2026-12-12T15:00:00".parse().unwrap();
        assert!(datetime_to_us(&local).is_err());
    }

    #[test]
    fn hex_round_trip() {
        let b: Vec<u8> = (0..=255u8).collect();
        assert_eq!(unhex(&hex(&b)).unwrap(), b);
        assert!(unhex("abc").is_none());
        assert!(unhex("zz").is_none());
    }

    #[test]
    fn debug_hides_the_secret() {
        let k = Key::new("a", "r", vec![0xAB; 32], None, None).unwrap();
        let s = format!("{k:?}");
        assert!(!s.contains("abab") && !s.contains("171"), "{s}");
    }
}
