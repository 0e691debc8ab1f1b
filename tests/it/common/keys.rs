//! Key files for signed-channel tests, made with the real CLI (`spine keys generate`),
//! and the shipped example policy `config/auth/policy.toml`.

use std::path::{Path, PathBuf};
use std::process::Command;

use super::spine_bin;
use super::stack::root;

/// Key files made with the real CLI, and the example policy.
pub struct Keys {
    pub dir: PathBuf,
    pub policy: PathBuf,
}

impl Keys {
    pub fn new() -> Keys {
        let dir = tempfile::tempdir().expect("tempdir").keep();
        for role in ["driver", "controller", "brain", "operator"] {
            let out = Command::new(spine_bin())
                .args(["keys", "generate", "--role", role, "--out"])
                .arg(dir.join(format!("{role}.key")))
                .output()
                .expect("spine keys generate");
            assert!(
                out.status.success(),
                "spine keys generate: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        Keys {
            dir,
            policy: root().join("config/auth/policy.toml"),
        }
    }
    pub fn path(&self, role: &str) -> String {
        self.dir
            .join(format!("{role}.key"))
            .to_str()
            .expect("utf8")
            .to_owned()
    }
    pub fn policy(&self) -> String {
        self.policy.to_str().expect("utf8").to_owned()
    }
    /// Options of a driver that signs its states (source 4001) and checks commands and
    /// e-stop releases.
    pub fn driver_args(&self) -> Vec<String> {
        let keys = format!(
            "{},{},{}",
            self.path("driver"),
            self.path("controller"),
            self.path("operator")
        );
        let mut v = vec!["--keys".into(), keys, "--policy".into(), self.policy()];
        v.extend(["--source-id".into(), "4001".into()]);
        v
    }
    /// Options of a controller that signs commands (source 1001) and checks states and
    /// setpoints.
    pub fn controller_args(&self) -> Vec<String> {
        let keys = format!(
            "{},{},{}",
            self.path("controller"),
            self.path("driver"),
            self.path("brain")
        );
        let mut v = vec!["--keys".into(), keys, "--policy".into(), self.policy()];
        v.extend(["--source-id".into(), "1001".into()]);
        v
    }
    /// Options of a brain that signs setpoints (source 2001).
    pub fn brain_args(&self) -> Vec<String> {
        vec![
            "--keys".into(),
            self.path("brain"),
            "--source-id".into(),
            "2001".into(),
        ]
    }
    /// The key id of a role's key file.
    pub fn key_id(&self, role: &str) -> String {
        let text = std::fs::read_to_string(self.path(role)).expect("key file");
        text.lines()
            .find_map(|l| l.trim().strip_prefix("key_id = "))
            .map(|v| v.trim().trim_matches('"').to_owned())
            .expect("key_id in the key file")
    }
    /// A key file holding `role`'s key id with a secret that is not the real one.
    pub fn forged(&self, role: &str) -> String {
        let p = self.dir.join(format!("forged-{role}.key"));
        let text = format!(
            "[[key]]\nkey_id = \"{}\"\nrole = \"{role}\"\nsecret = \"{}\"\n",
            self.key_id(role),
            "5a".repeat(32)
        );
        write_secret(&p, &text);
        p.to_str().expect("utf8").to_owned()
    }
}

pub fn write_secret(p: &Path, text: &str) {
    use std::os::unix::fs::PermissionsExt;
    let tmp = p.with_extension("tmp");
    std::fs::write(&tmp, text).expect("write key");
    std::fs::set_permissions(&tmp, std::fs::Permissions::from_mode(0o600)).expect("chmod");
    std::fs::rename(&tmp, p).expect("rename key");
}
