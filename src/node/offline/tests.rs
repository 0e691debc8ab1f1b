//! Offline replay's unit tests: a controller model answering a synthetic arm2 stream,
//! logged in other orders and with lost messages.

use super::*;

#[path = "../../../tests/it/common/arm2_run.rs"]
mod arm2_run;

use arm2_run::{arm2_law, setpoint, Item};

/// A controller process (source `source_id`) answering `order` as it receives it:
/// the commands it publishes.
fn controller(order: &[Item], source_id: i64, hold: bool) -> Vec<motor_command_t> {
    let mut m = ControllerCore::new(arm2_law(), hold);
    m.cmd.source_id = source_id;
    let mut out = Vec::new();
    for it in order {
        match it {
            Item::Setpoint(sp) => {
                m.on_setpoint(sp.clone());
            }
            Item::State(s) => {
                if let StateOutcome::Answered { .. } = m.on_state(s) {
                    m.cmd.seq += 1;
                    out.push(m.cmd.clone());
                }
            }
        }
    }
    out
}

/// What a logger saw: `order`, each answered state followed by its commands.
fn write_log(order: &[Item], cmds: &[motor_command_t]) -> tempfile::NamedTempFile {
    write_log_without(order, cmds, &|_| false)
}

/// [`write_log`], but the states for which `lost` holds are not logged (their
/// commands are).
fn write_log_without(
    order: &[Item],
    cmds: &[motor_command_t],
    lost: &dyn Fn(&joint_state_t) -> bool,
) -> tempfile::NamedTempFile {
    let f = tempfile::NamedTempFile::new().expect("temp file");
    let mut w = crate::eventlog::LogWriter::create(f.path()).expect("create");
    let ch = Channels::for_robot("arm2");
    for (i, it) in order.iter().enumerate() {
        let t = 1_000_000 + i as i64 * 500;
        match it {
            Item::Setpoint(sp) => w
                .write_event(t, &ch.setpoint(), &sp.encode().expect("sp"))
                .expect("write"),
            Item::State(s) => {
                if !lost(s) {
                    w.write_event(t, &ch.joint_state(), &s.encode().expect("state"))
                        .expect("write");
                }
                for c in cmds.iter().filter(|c| c.state_seq == s.seq) {
                    w.write_event(t, &ch.motor_command(), &c.encode().expect("cmd"))
                        .expect("write");
                }
            }
        }
    }
    w.into_inner().expect("flush");
    f
}

/// [`arm2_run::stream`] of 300 states.
fn stream(burst_after: i64) -> Vec<Item> {
    arm2_run::stream(300, burst_after)
}

fn offline(f: &tempfile::NamedTempFile) -> OfflineReport {
    offline_replay(f.path(), &Channels::for_robot("arm2"), arm2_law, 0.0).expect("offline replay")
}

fn assert_exact(rep: &OfflineReport, compared: usize) {
    assert_eq!(rep.compared, compared as u64, "{rep:?}");
    assert_eq!(rep.max_abs_diff, vec![0.0, 0.0]);
    assert!(rep.first_divergence.is_none(), "{:?}", rep.first_divergence);
    assert_eq!(rep.not_reproduced, 0);
}

#[test]
fn commands_name_their_inputs() {
    let cmds = controller(&stream(4), 7, false);
    let first = &cmds[0];
    assert_eq!(first.state_seq, 5, "the first state after the burst");
    assert_eq!(first.reference, motor_command_t::REF_SAMPLE);
    assert_eq!((first.setpoint_source_id, first.setpoint_seq), (5, 0));
    assert_eq!((first.t_s, first.extrapolation_s), (0.0, 0.0));
    let later = &cmds[100];
    assert!((later.t_s - 0.1).abs() < 1e-15, "{later:?}");
    // t = 0.1 s: the nearest sample is 77 (0.1001 s), extrapolated back by 0.1 ms
    assert_eq!(later.setpoint_seq, 77);
    assert!((later.extrapolation_s + 1e-4).abs() < 1e-12, "{later:?}");
    assert_eq!(later.dt_s, 1e-3);
    assert!(cmds.iter().all(|c| c.source_id == 7));
}

#[test]
fn replay_does_not_depend_on_the_order_the_logger_saw() {
    let process = stream(4);
    let cmds = controller(&process, 7, false);
    // the logger saw the burst after state 5, or 40 states late, or all
    // setpoints first: every command still reproduces exactly
    for logger_order in [process.clone(), stream(5), stream(40)] {
        assert_exact(&offline(&write_log(&logger_order, &cmds)), cmds.len());
    }
    let (mut sps, mut sts): (Vec<Item>, Vec<Item>) = process
        .iter()
        .cloned()
        .partition(|i| matches!(i, Item::Setpoint(_)));
    sps.append(&mut sts);
    assert_exact(&offline(&write_log(&sps, &cmds)), cmds.len());
    // and states before the setpoints they use (parked until the sample comes)
    let mut late_sps: Vec<Item> = process
        .iter()
        .filter(|i| matches!(i, Item::State(_)))
        .cloned()
        .collect();
    late_sps.extend(
        process
            .iter()
            .filter(|i| matches!(i, Item::Setpoint(_)))
            .cloned(),
    );
    let rep = offline(&write_log(&late_sps, &cmds));
    assert_exact(&rep, cmds.len());
}

#[test]
fn a_log_that_starts_after_a_state_but_before_its_command() {
    // the case that compared nothing: the logger joined between state 5 and the
    // command answering it, so the first logged command's state is not in the log
    let process = stream(4);
    let cmds = controller(&process, 7, false);
    assert_eq!(cmds[0].state_seq, 5);
    let rep = offline(&write_log_without(&process, &cmds, &|s| s.seq <= 5));
    assert_eq!(rep.state_not_in_log, 1, "{rep:?}");
    assert_exact(&rep, cmds.len() - 1);
}

#[test]
fn lost_setpoints_are_input_not_in_log_and_the_rest_reproduce() {
    let process = stream(4);
    let cmds = controller(&process, 7, false);
    // the logger lost every 20th setpoint (5 %)
    let lossy: Vec<Item> = process
        .iter()
        .filter(|i| !matches!(i, Item::Setpoint(sp) if sp.seq % 20 == 7))
        .cloned()
        .collect();
    let lost_inputs = cmds.iter().filter(|c| c.setpoint_seq % 20 == 7).count();
    assert!(lost_inputs > 5, "the lost samples were used");
    let rep = offline(&write_log(&lossy, &cmds));
    assert_eq!(rep.setpoint_not_in_log, lost_inputs as u64, "{rep:?}");
    assert_eq!(rep.state_not_in_log, 0);
    assert_exact(&rep, cmds.len() - lost_inputs);
    // lost states and commands are counted apart
    let mut fewer = cmds.clone();
    fewer.retain(|c| c.state_seq != 200);
    let rep = offline(&write_log_without(&process, &fewer, &|s| s.seq == 100));
    assert_eq!(
        (rep.state_not_in_log, rep.commands_not_in_log),
        (1, 1),
        "{rep:?}"
    );
    assert_exact(&rep, cmds.len() - 2);
}

#[test]
fn a_changed_command_is_a_divergence() {
    let process = stream(4);
    let mut cmds = controller(&process, 7, false);
    cmds[100].value[1] += 1e-12;
    let rep = offline(&write_log(&process, &cmds));
    let d = rep.first_divergence.clone().expect("divergence");
    assert_eq!(
        (d.state_seq, d.joint, d.what.as_str()),
        (cmds[100].state_seq, Some(1), "value")
    );
    assert!((rep.max_abs_diff[1] - 1e-12).abs() < 1e-13 && rep.max_abs_diff[0] == 0.0);
    // a command that names a sample other than the one it used diverges too
    let mut cmds = controller(&process, 7, false);
    cmds[50].setpoint_seq += 1;
    cmds[50].setpoint_t_s = setpoint(cmds[50].setpoint_seq).t_s;
    let rep = offline(&write_log(&process, &cmds));
    assert_eq!(
        rep.first_divergence.map(|d| d.state_seq),
        Some(cmds[50].state_seq)
    );
    // an unknown reference kind is not reproduced, and says so
    let mut cmds = controller(&process, 7, false);
    cmds[10].reference = 42;
    let rep = offline(&write_log(&process, &cmds));
    assert_eq!(rep.not_reproduced, 1);
    assert!(rep
        .first_divergence
        .is_some_and(|d| d.what.contains("unknown reference kind 42")));
}

#[test]
fn holding_commands_name_the_held_state() {
    let process = stream(30);
    let cmds = controller(&process, 7, true);
    let holds = cmds
        .iter()
        .filter(|c| c.reference == motor_command_t::REF_HOLD)
        .count();
    assert_eq!(holds, 31, "states 0..=30 are held");
    assert!(cmds
        .iter()
        .take(31)
        .all(|c| c.setpoint_seq == 0 && c.t_s.is_nan()));
    assert_exact(&offline(&write_log(&stream(10), &cmds)), cmds.len());
    // without the held state (0), the holding commands lack an input
    let rep = offline(&write_log_without(&process, &cmds, &|s| s.seq == 0));
    assert_eq!(
        (rep.state_not_in_log, rep.setpoint_not_in_log),
        (1, 30),
        "{rep:?}"
    );
    assert_exact(&rep, cmds.len() - 31);
}

#[test]
fn two_controllers_in_one_log() {
    let process = stream(4);
    let mut cmds = controller(&process, 7, false);
    cmds.extend(controller(&stream(20), 8, false));
    let rep = offline(&write_log(&process, &cmds));
    assert_eq!(rep.sources, 2);
    assert_exact(&rep, cmds.len());
}

#[test]
fn commands_of_the_older_type_are_named_not_just_undecodable() {
    let f = tempfile::NamedTempFile::new().expect("temp file");
    let ch = Channels::for_robot("arm2");
    let mut w = crate::eventlog::LogWriter::create(f.path()).expect("create");
    let mut old = PRE_INPUTS_COMMAND_FINGERPRINT.to_be_bytes().to_vec();
    old.extend_from_slice(&[0; 60]);
    for t in 0..3 {
        w.write_event(t, &ch.motor_command(), &old).expect("write");
    }
    w.into_inner().expect("flush");
    let rep = offline(&f);
    assert_eq!((rep.undecodable, rep.pre_inputs_commands), (3, 3));
    let why = nothing_compared(&rep, f.path(), "arm2", &ch);
    assert!(why.contains("older motor_command_t"), "{why}");
    // an empty log is another story
    let e = tempfile::NamedTempFile::new().expect("temp file");
    crate::eventlog::LogWriter::create(e.path())
        .expect("create")
        .into_inner()
        .expect("flush");
    let why = nothing_compared(&offline(&e), e.path(), "arm2", &ch);
    assert!(
        why.contains("no motor_command_t on ARM2/MOTOR_COMMAND"),
        "{why}"
    );
}

#[test]
fn absdiff_is_exact_and_nan_aware() {
    assert_eq!(absdiff(1.0, 1.0), 0.0);
    assert_eq!(absdiff(f64::NAN, f64::NAN), 0.0);
    assert_eq!(absdiff(1.0, f64::NAN), f64::INFINITY);
    assert_eq!(absdiff(0.0, -0.0), 0.0);
    assert!(absdiff(1.0, 1.0 + f64::EPSILON) > 0.0);
}
