//! Every class of URDF that spine refuses gets its own error, naming the element and its
//! line: floating and planar bases, loops, several roots, moving mimic joints, a moving
//! link without inertia, a truncated file, a zero axis, bad numbers, unknown links, xacro.

use spine_urdf::{Robot, Selection, UrdfError, What};

/// A valid 2-joint arm; tests break one thing in it.
const GOOD: &str = r#"<?xml version="1.0"?>
<robot name="two">
  <link name="base"/>
  <link name="a">
    <inertial><origin xyz="0.1 0 0"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <link name="b">
    <inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="a"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="10" velocity="2"/>
  </joint>
  <joint name="j2" type="continuous">
    <parent link="a"/><child link="b"/>
    <origin xyz="0.2 0 0" rpy="0 0.5 0"/>
    <axis xyz="0 1 0"/>
  </joint>
</robot>
"#;

fn err(text: &str) -> UrdfError {
    match Robot::parse(text, &Selection::default()) {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e,
    }
}

fn line_of(text: &str, needle: &str) -> u32 {
    let idx = text
        .find(needle)
        .unwrap_or_else(|| panic!("{needle} not in text"));
    text[..idx].matches('\n').count() as u32 + 1
}

fn expect(text: &str, what: What, needle: &str, words: &str) {
    let e = err(text);
    let msg = e.to_string();
    assert_eq!(e.what, what, "{msg}");
    assert_eq!(e.line, Some(line_of(text, needle)), "{msg}");
    assert!(msg.contains(words), "{msg:?} should say {words:?}");
}

#[test]
fn the_good_arm_loads() {
    let r = Robot::parse(GOOD, &Selection::default()).expect("valid");
    assert_eq!(r.joint_names(), ["j1", "j2"]);
    let j2 = &r.model.joint[1];
    assert!(j2.continuous && j2.lower == f64::NEG_INFINITY);
    assert_eq!(
        (r.model.joint[0].lower, r.model.joint[0].effort),
        (-1.0, 10.0)
    );
}

#[test]
fn a_floating_or_planar_joint_is_refused_at_its_line() {
    for t in ["floating", "planar"] {
        let text = GOOD.replace(
            r#"name="j2" type="continuous""#,
            &format!(r#"name="j2" type="{t}""#),
        );
        expect(
            &text,
            What::Unsupported,
            r#"<joint name="j2""#,
            "not supported",
        );
    }
}

#[test]
fn a_loop_is_refused() {
    // b also becomes the parent of a: a has two parents
    let text = GOOD.replace(
        "</robot>",
        r#"<joint name="back" type="fixed"><parent link="b"/><child link="a"/></joint>
</robot>"#,
    );
    expect(
        &text,
        What::NotATree,
        r#"<joint name="back""#,
        "closed loops",
    );
    // a cycle away from the root: c -> d -> c
    let text = GOOD.replace(
        "</robot>",
        r#"<link name="c"/><link name="d"/>
<joint name="cd" type="fixed"><parent link="c"/><child link="d"/></joint>
<joint name="dc" type="fixed"><parent link="d"/><child link="c"/></joint>
</robot>"#,
    );
    let e = err(&text);
    assert_eq!(e.what, What::NotATree, "{e}");
    assert!(e.to_string().contains("loop"), "{e}");
}

#[test]
fn two_roots_are_refused() {
    let text = GOOD.replace("</robot>", "<link name=\"stray\"/>\n</robot>");
    let e = err(&text);
    assert_eq!(e.what, What::NotATree);
    assert!(e.to_string().contains("several root links"), "{e}");
}

#[test]
fn a_moving_mimic_joint_is_refused_and_a_locked_one_follows() {
    let text = GOOD.replace(
        r#"<axis xyz="0 1 0"/>"#,
        r#"<axis xyz="0 1 0"/><mimic joint="j1" multiplier="2" offset="0.1"/>"#,
    );
    expect(&text, What::Unsupported, r#"<joint name="j2""#, "mimic");
    // a third joint j3 moves; j1 is locked at 0.3, so its mimic j2 sits at 2 * 0.3 + 0.1
    let three = text.replace(
        "</robot>",
        r#"<link name="c"><inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
<joint name="j3" type="prismatic"><parent link="b"/><child link="c"/><axis xyz="1 0 0"/><limit lower="0" upper="0.1" effort="5" velocity="1"/></joint>
</robot>"#,
    );
    let sel = Selection {
        joints: Some(vec!["j3".into()]),
        locked: vec![("j1".into(), 0.3)],
    };
    let r = Robot::parse(&three, &sel).expect("both mimic joints locked");
    assert_eq!(r.joint_names(), ["j3"]);
    let j2 = r
        .locked
        .iter()
        .find(|(n, _)| n == "j2")
        .expect("j2 locked")
        .1;
    assert!((j2 - 0.7).abs() < 1e-15, "{j2}");
    let none = Selection {
        joints: Some(vec![]),
        locked: vec![],
    };
    assert_eq!(
        Robot::parse(&three, &none).expect_err("none actuated").what,
        What::Selection
    );
}

#[test]
fn a_moving_link_without_inertial_is_refused() {
    let start = GOOD.find(r#"<link name="b">"#).expect("b");
    let end = start + GOOD[start..].find("</link>").expect("end") + "</link>".len();
    let text = format!("{}<link name=\"b\"/>{}", &GOOD[..start], &GOOD[end..]);
    expect(&text, What::NoInertia, r#"<link name="b""#, "no <inertial>");
}

#[test]
fn a_massless_link_that_carries_mass_is_accepted() {
    // link a loses its inertial but carries b: URDF's massless link, as humanoids' virtual
    // hip links are; M(q) stays positive definite
    let start = GOOD.find(r#"<link name="a">"#).expect("a");
    let end = start + GOOD[start..].find("</link>").expect("end") + "</link>".len();
    let text = format!("{}<link name=\"a\"/>{}", &GOOD[..start], &GOOD[end..]);
    let r = Robot::parse(&text, &Selection::default()).expect("valid");
    assert_eq!(r.model.inertia[0].mass_kg, 0.0);
}

#[test]
fn rounding_noise_in_an_inertia_is_accepted_and_a_negative_moment_is_reported() {
    let noisy = GOOD.replacen(
        r#"ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01""#,
        r#"ixx="-5.42101e-20" ixy="0" ixz="0" iyy="-5.42101e-20" iyz="0" izz="0""#,
        1,
    );
    let r = Robot::parse(&noisy, &Selection::default()).expect("noise is zero");
    assert!(r.warnings.is_empty(), "{:?}", r.warnings);
    // as pinocchio does, a non-physical inertia is used, and reported with its line
    let text = GOOD.replacen(r#"ixx="0.01""#, r#"ixx="-0.01""#, 1);
    let r = Robot::parse(&text, &Selection::default()).expect("accepted");
    let line = line_of(&text, r#"ixx="-0.01""#);
    assert_eq!(r.warnings.len(), 1);
    let want = format!("line {line}: <inertia> of <link name=\"a\">: the inertia matrix is not positive semi-definite");
    assert!(r.warnings[0].starts_with(&want), "{:?}", r.warnings);
}

#[test]
fn a_truncated_file_is_refused_with_its_line() {
    for cut in [GOOD.len() / 3, GOOD.len() / 2, GOOD.len() - 12] {
        let e = err(&GOOD[..cut]);
        assert_eq!(e.what, What::Xml, "{e}");
        assert!(
            e.line.is_some() && e.to_string().contains("not well-formed XML"),
            "{e}"
        );
    }
}

#[test]
fn a_zero_axis_is_refused_at_its_line() {
    let text = GOOD.replace(r#"<axis xyz="0 1 0"/>"#, r#"<axis xyz="0 0 0"/>"#);
    expect(
        &text,
        What::BadValue,
        r#"<axis xyz="0 0 0"/>"#,
        "axis is zero",
    );
}

#[test]
fn bad_numbers_are_refused_at_their_line() {
    for (from, to, needle) in [
        (
            r#"<mass value="1"/>"#,
            r#"<mass value="nan"/>"#,
            r#"<mass value="nan"/>"#,
        ),
        (r#"xyz="0.2 0 0""#, r#"xyz="0.2 0""#, r#"xyz="0.2 0""#),
        (r#"ixx="0.01""#, r#"ixx="inf""#, r#"ixx="inf""#),
        (
            r#"<mass value="1"/>"#,
            r#"<mass value="-1"/>"#,
            r#"<mass value="-1"/>"#,
        ),
        (
            r#"lower="-1" upper="1""#,
            r#"lower="1" upper="-1""#,
            r#"lower="1" upper="-1""#,
        ),
    ] {
        let text = GOOD.replacen(from, to, 1);
        let e = err(&text);
        assert!(matches!(e.what, What::BadNumber | What::BadValue), "{e}");
        assert_eq!(e.line, Some(line_of(&text, needle)), "{e}");
    }
}

#[test]
fn an_unknown_link_or_type_is_refused() {
    let text = GOOD.replace(r#"<child link="b"/>"#, r#"<child link="nowhere"/>"#);
    expect(
        &text,
        What::UnknownLink,
        r#"<joint name="j2""#,
        "`nowhere` is not defined",
    );
    let text = GOOD.replace(r#"type="continuous""#, r#"type="ball""#);
    expect(
        &text,
        What::BadValue,
        r#"<joint name="j2""#,
        "unknown joint type",
    );
}

#[test]
fn xacro_and_non_urdf_are_refused() {
    let text = GOOD.replace(
        r#"<robot name="two">"#,
        r#"<robot name="two" xmlns:xacro="http://www.ros.org/wiki/xacro"><xacro:property name="x" value="1"/>"#,
    );
    let e = err(&text);
    assert_eq!(e.what, What::Unsupported);
    assert!(e.to_string().contains("xacro"), "{e}");
    assert_eq!(err("<sdf version=\"1.6\"/>").what, What::NotUrdf);
}

#[test]
fn a_selection_locks_the_other_joints() {
    let sel = Selection {
        joints: Some(vec!["j2".into()]),
        locked: vec![("j1".into(), 0.5)],
    };
    let r = Robot::parse(GOOD, &sel).expect("valid");
    assert_eq!(r.joint_names(), ["j2"]);
    assert_eq!(r.locked, [("j1".to_string(), 0.5)]);
    for (joints, locked, words) in [
        (vec!["nope"], vec![], "no joint `nope`"),
        (vec!["j2", "j2"], vec![], "listed twice"),
        (vec!["j2"], vec![("j2", 0.1)], "cannot lock `j2`"),
        (vec!["j2"], vec![("j1", f64::NAN)], "not finite"),
    ] {
        let sel = Selection {
            joints: Some(joints.into_iter().map(String::from).collect()),
            locked: locked
                .into_iter()
                .map(|(n, q)| (n.to_string(), q))
                .collect(),
        };
        let e = Robot::parse(GOOD, &sel).expect_err(words);
        assert!(e.to_string().contains(words), "{e}");
    }
}

#[test]
fn load_names_the_file() {
    let dir = std::env::temp_dir().join(format!("spine-urdf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    let path = dir.join("bad.urdf");
    std::fs::write(
        &path,
        GOOD.replace(r#"<axis xyz="0 1 0"/>"#, r#"<axis xyz="0 0 0"/>"#),
    )
    .expect("write");
    let e = Robot::load(&path, &Selection::default()).expect_err("zero axis");
    assert!(
        e.to_string().starts_with(&format!("{}:", path.display())),
        "{e}"
    );
    let missing = Robot::load(&dir.join("none.urdf"), &Selection::default()).expect_err("missing");
    assert_eq!(missing.what, What::Io);
    let _ = std::fs::remove_dir_all(&dir);
}
