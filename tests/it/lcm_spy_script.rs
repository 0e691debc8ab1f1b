//! `scripts/lcm-spy.sh`: builds spine's Java types against Debian's lcm.jar, refuses clearly
//! without a display, and `lcm.spy.Spy` finds the types and gets as far as opening its
//! window (which fails here only for want of a display). Skipped, saying so, on a machine
//! without liblcm-java or a JDK.
use std::path::Path;
use std::process::Command;

const LCM_JAR: &str = "/usr/share/java/lcm.jar";

fn have_tools() -> bool {
    Path::new(LCM_JAR).exists()
        && ["javac", "jar", "java", "lcm-gen"].iter().all(|t| {
            Command::new("sh")
                .args(["-c", &format!("command -v {t}")])
                .output()
                .is_ok_and(|o| o.status.success())
        })
}

fn script() -> Command {
    let mut c = Command::new(Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/lcm-spy.sh"));
    c.env_remove("DISPLAY").env_remove("WAYLAND_DISPLAY");
    c
}

#[test]
fn help_says_a_display_is_needed() {
    let o = script().arg("--help").output().expect("run lcm-spy.sh");
    assert!(o.status.success());
    let t = String::from_utf8_lossy(&o.stdout);
    assert!(t.contains("needs a display"), "{t}");
    assert!(t.contains("liblcm-java"), "{t}");
}

#[test]
fn builds_the_types_and_the_spy_starts_up_to_the_display() {
    if !have_tools() {
        eprintln!("skipped: needs {LCM_JAR} (liblcm-java), lcm-gen and a JDK");
        return;
    }
    let dir = tempfile::tempdir().expect("tempdir");
    let o = script()
        .arg("--build-only")
        .env("SPINE_JAVA_DIR", dir.path())
        .output()
        .expect("run lcm-spy.sh");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let jar = dir.path().join("spine_types.jar");
    assert_eq!(
        String::from_utf8_lossy(&o.stdout).trim(),
        jar.to_string_lossy()
    );
    let list = Command::new("jar")
        .arg("tf")
        .arg(&jar)
        .output()
        .expect("jar tf");
    let list = String::from_utf8_lossy(&list.stdout);
    for class in ["spine/joint_state_t.class", "spine/motor_command_t.class"] {
        assert!(
            list.contains(class),
            "{class} missing from the jar:\n{list}"
        );
    }

    // without a display the script says so and does not start java
    let o = script()
        .env("SPINE_JAVA_DIR", dir.path())
        .output()
        .expect("run lcm-spy.sh");
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no display"), "{err}");

    // the spy itself: finds the types, then fails only for want of a display
    let cp = format!("{}:{LCM_JAR}:/usr/share/java/jchart2d.jar", jar.display());
    let o = Command::new("java")
        .args(["-Djava.net.preferIPv4Stack=true", "-cp", &cp, "lcm.spy.Spy"])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .expect("run java");
    let all = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(!o.status.success());
    assert!(all.contains("LCM types"), "{all}");
    assert!(all.contains("HeadlessException"), "{all}");
    assert!(!all.contains("ClassNotFound"), "{all}");
}
