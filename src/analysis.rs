//! Run analysis from an event log: decodes one robot's joint states, commands and
//! status heartbeats, reconstructs trajectory time the way the controller does (t = 0 at
//! the state answered by the first command), and computes the run's metrics, CSV and
//! figures. Used by `spine launch` for its run summary and by the integration tests to
//! compare an LCM run with the in-process experiment. Messages of a signed stack
//! (`spine.signed_t` envelopes, SECURITY.md) are read through their payload,
//! **without verifying** them: this is offline analysis, never a decision to obey.

use std::collections::HashMap;
use std::path::Path;

use anyhow::Context;

use crate::auth::payload_of;
use crate::eventlog::LogReader;
use crate::msg::{joint_state_t, motor_command_t, status_t, Channels, Message};
use spine_controllers::scenario::Scenario;

/// One joint-state sample on the run's time axis.
#[derive(Clone, Debug)]
pub struct StateRow {
    /// Trajectory time, s (negative before the first command).
    pub t_s: f64,
    /// The state's `seq` (the driver's tick count).
    pub seq: i64,
    /// Measured joint positions, rad (m for the balancer's axle position `x`).
    pub q: Vec<f64>,
    /// Measured joint velocities, rad/s (m/s for `x`).
    pub qd: Vec<f64>,
    /// Applied efforts: joint torques N·m, the balancer's axle force N ([`crate::plot::effort_unit`]).
    pub effort: Vec<f64>,
    /// Some joint reported `STATUS_SAFE_MODE`: the driver was not applying commands.
    pub safe_mode: bool,
    /// The command applied over the period this state closes (seq, source id; 0, 0 for
    /// none).
    pub applied_seq: i64,
    /// Source id of the controller whose command was applied (0 for none).
    pub applied_source_id: i64,
}

/// A decoded run.
#[derive(Clone, Debug, Default)]
pub struct Run {
    /// Joint names, from the first joint state.
    pub names: Vec<String>,
    /// The robot's joint states in log order (only those of a reporting driver, when any reports).
    pub states: Vec<StateRow>,
    /// (log time µs, command) in log order.
    pub commands: Vec<(i64, motor_command_t)>,
    /// Last status per role/name.
    pub last_status: HashMap<String, status_t>,
    /// Log time (µs) of every status message per channel, with its mode name.
    pub status_modes: Vec<(i64, String, String)>,
    /// Log receive time (µs) of each joint state, parallel to `states`.
    pub state_log_utime: Vec<i64>,
    /// Events on the decoded channels that are not (an envelope around) the expected
    /// type, e.g. a truncated or inconsistent `signed_t`: skipped and counted here.
    pub undecodable: u64,
    /// Joint states from a source id that no driver status reports (another process
    /// publishing on the state channel): left out of `states`.
    pub foreign_states: u64,
    /// Damage the log reader found (a cut-off last event, garbage between events).
    pub damage: Vec<String>,
    /// Log time from the first event to the last, s.
    pub log_duration_s: f64,
}

impl Run {
    /// Reads one robot's channels from a log file; states and commands plain or wrapped
    /// in `signed_t` (unverified: offline analysis trusts the log). Status is never
    /// signed. Only a command that answers a logged state starts the clock, and only the
    /// states of source ids that a driver status reports are the robot's.
    pub fn from_log(path: &Path, ch: &Channels) -> anyhow::Result<Run> {
        let mut r = LogReader::open(path).with_context(|| format!("opening {}", path.display()))?;
        let (js, mc) = (ch.joint_state(), ch.motor_command());
        let status_prefix = format!("{}/STATUS/", ch.prefix);
        let mut run = Run::default();
        let mut raw_states: Vec<(i64, joint_state_t)> = Vec::new();
        let mut driver_sources = std::collections::HashSet::new();
        let (mut first, mut last) = (None, 0i64);
        while let Some(ev) = r.next_event()? {
            first.get_or_insert(ev.utime);
            last = ev.utime;
            // status is never signed (SECURITY.md); states and commands may be
            if ev.channel == js {
                match joint_state_t::decode(&payload_of(&ev.data)) {
                    Ok(m) => raw_states.push((ev.utime, m)),
                    Err(_) => run.undecodable += 1,
                }
            } else if ev.channel == mc {
                match motor_command_t::decode(&payload_of(&ev.data)) {
                    Ok(m) => run.commands.push((ev.utime, m)),
                    Err(_) => run.undecodable += 1,
                }
            } else if ev.channel.starts_with(&status_prefix) {
                match status_t::decode(&ev.data) {
                    Ok(m) => {
                        if m.role == "driver" {
                            driver_sources.insert(m.source_id);
                        }
                        run.status_modes
                            .push((ev.utime, m.name.clone(), m.mode_name.clone()));
                        run.last_status.insert(m.name.clone(), m);
                    }
                    Err(_) => run.undecodable += 1,
                }
            }
        }
        run.damage = r.damage().iter().map(ToString::to_string).collect();
        // the robot's states are those of the processes that report as its driver
        if !driver_sources.is_empty() {
            let before = raw_states.len();
            raw_states.retain(|(_, s)| driver_sources.contains(&s.source_id));
            run.foreign_states = (before - raw_states.len()) as u64;
        }
        run.log_duration_s = first.map_or(0.0, |f| (last - f) as f64 * 1e-6);
        // t = 0 at the state answered by the first command that answers a logged state
        // (commands answering nothing logged, e.g. forged ones, do not start the clock)
        let mut state_utime: HashMap<(i64, i64), i64> = HashMap::new();
        for (_, s) in &raw_states {
            state_utime.entry((s.session_id, s.seq)).or_insert(s.utime);
        }
        let t0 = run
            .commands
            .iter()
            .find_map(|(_, c)| state_utime.get(&(c.session_id, c.state_seq)).copied());
        if let Some((_, s)) = raw_states.first() {
            run.names.clone_from(&s.names);
        }
        for (log_t, s) in raw_states {
            let t_s = t0.map_or(f64::NAN, |t0| (s.utime - t0) as f64 * 1e-6);
            run.state_log_utime.push(log_t);
            run.states.push(StateRow {
                t_s,
                seq: s.seq,
                safe_mode: s
                    .status
                    .iter()
                    .any(|b| b & joint_state_t::STATUS_SAFE_MODE != 0),
                q: s.position,
                qd: s.velocity,
                effort: s.effort,
                applied_seq: s.applied_seq,
                applied_source_id: s.applied_source_id,
            });
        }
        Ok(run)
    }

    /// States from t = 0 on.
    pub fn active(&self) -> impl Iterator<Item = &StateRow> {
        self.states.iter().filter(|s| s.t_s >= 0.0)
    }

    /// The last command of `source_id` that the driver applied, and for how many periods
    /// it stayed in force (the states reporting it in `applied_seq`): after its
    /// controller dies, the command watchdog bounds this.
    pub fn last_applied(&self, source_id: i64) -> Option<(i64, usize)> {
        let seq = self
            .states
            .iter()
            .filter(|s| s.applied_source_id == source_id && s.applied_seq != 0)
            .map(|s| s.applied_seq)
            .max()?;
        let periods = self
            .states
            .iter()
            .filter(|s| s.applied_source_id == source_id && s.applied_seq == seq)
            .count();
        Some((seq, periods))
    }

    /// Missing joint-state sequence numbers (gaps), as seen by the logger.
    pub fn state_gaps(&self) -> u64 {
        seq_gaps(self.states.iter().map(|s| s.seq))
    }

    /// Missing command sequence numbers, as seen by the logger.
    pub fn command_gaps(&self) -> u64 {
        seq_gaps(self.commands.iter().map(|(_, c)| c.seq))
    }

    /// Commands per second over the commanded part of the run.
    pub fn command_rate_hz(&self) -> f64 {
        match (self.commands.first(), self.commands.last()) {
            (Some(a), Some(b)) if b.0 > a.0 => {
                (self.commands.len() - 1) as f64 / ((b.0 - a.0) as f64 * 1e-6)
            }
            _ => 0.0,
        }
    }

    /// A counter from the last status of a process whose name starts with `who`.
    pub fn counter(&self, who: &str, counter: &str) -> Option<i64> {
        self.last_status
            .iter()
            .filter(|(n, _)| n.starts_with(who))
            .find_map(|(_, s)| {
                s.counter_names
                    .iter()
                    .position(|n| n == counter)
                    .and_then(|i| s.counter_values.get(i).copied())
            })
    }

    /// Tracking error q − q*(t) per active state for a scenario.
    pub fn tracking_errors(&self, scenario: &mut Scenario) -> anyhow::Result<Vec<(f64, Vec<f64>)>> {
        let mut out = Vec::new();
        for s in self.active() {
            let q_ref = scenario.at(s.t_s)?.q;
            out.push((s.t_s, s.q.iter().zip(&q_ref).map(|(a, b)| a - b).collect()));
        }
        Ok(out)
    }
}

fn seq_gaps(seqs: impl Iterator<Item = i64>) -> u64 {
    let mut gaps = 0u64;
    let mut prev: Option<i64> = None;
    for s in seqs {
        if let Some(p) = prev {
            if s > p + 1 {
                gaps += (s - p - 1) as u64;
            }
        }
        prev = Some(s);
    }
    gaps
}

/// Values in scientific notation, `[1.23e-4, 5.00e-6]`.
pub fn sci(v: &[f64]) -> String {
    let items: Vec<String> = v.iter().map(|x| format!("{x:.2e}")).collect();
    format!("[{}]", items.join(", "))
}

/// Max |e_j| over t in [t0, t1] for each joint.
pub fn max_abs_err(errs: &[(f64, Vec<f64>)], t0: f64, t1: f64) -> Vec<f64> {
    let n = errs.first().map_or(0, |e| e.1.len());
    let mut m = vec![0.0f64; n];
    for (t, e) in errs.iter().filter(|(t, _)| *t >= t0 && *t <= t1) {
        let _ = t;
        for j in 0..n {
            m[j] = m[j].max(e[j].abs());
        }
    }
    m
}

/// RMS of e_j over t in [t0, t1] for each joint.
pub fn rms_err(errs: &[(f64, Vec<f64>)], t0: f64, t1: f64) -> Vec<f64> {
    let n = errs.first().map_or(0, |e| e.1.len());
    let mut s = vec![0.0f64; n];
    let mut k = 0usize;
    for (_, e) in errs.iter().filter(|(t, _)| *t >= t0 && *t <= t1) {
        for j in 0..n {
            s[j] += e[j] * e[j];
        }
        k += 1;
    }
    s.iter().map(|x| (x / k.max(1) as f64).sqrt()).collect()
}

/// Balancer figures: max tilt and the time after which both tilts stay below `tol_rad`.
pub fn balancer_metrics(run: &Run, tol_rad: f64) -> (f64, Option<f64>, f64) {
    let mut max_tilt = 0.0f64;
    let mut last_out: Option<f64> = None;
    let mut peak_speed = 0.0f64;
    let mut any = false;
    for s in run.active() {
        if s.q.len() < 3 {
            continue;
        }
        any = true;
        let tilt = s.q[1].abs().max(s.q[2].abs());
        max_tilt = max_tilt.max(tilt);
        peak_speed = peak_speed.max(s.qd.first().copied().unwrap_or(0.0).abs());
        if tilt >= tol_rad {
            last_out = Some(s.t_s);
        }
    }
    let settle = if any {
        Some(last_out.unwrap_or(0.0))
    } else {
        None
    };
    (max_tilt, settle, peak_speed)
}

/// Writes the joint states of a run as CSV: t_s, then q_i, qd_i, effort_i per joint.
pub fn write_states_csv(run: &Run, path: &Path) -> anyhow::Result<()> {
    let mut w =
        csv::Writer::from_path(path).with_context(|| format!("creating {}", path.display()))?;
    let mut header = vec![
        "t_s".to_string(),
        "seq".to_string(),
        "safe_mode".to_string(),
    ];
    for n in &run.names {
        header.push(format!("q_{n}"));
    }
    for n in &run.names {
        header.push(format!("qd_{n}"));
    }
    for n in &run.names {
        header.push(format!("effort_{n}"));
    }
    w.write_record(&header)?;
    for s in &run.states {
        let mut rec = vec![
            format!("{:.6}", s.t_s),
            s.seq.to_string(),
            u8::from(s.safe_mode).to_string(),
        ];
        rec.extend(s.q.iter().map(|x| format!("{x:.9}")));
        rec.extend(s.qd.iter().map(|x| format!("{x:.9}")));
        rec.extend(s.effort.iter().map(|x| format!("{x:.6}")));
        w.write_record(&rec)?;
    }
    w.flush()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::auth::signed_t;
    use crate::eventlog::LogWriter;

    /// A well-formed envelope with a made-up MAC around `payload` (what `spine chaos
    /// garbage` publishes).
    fn forged(payload: Vec<u8>) -> Vec<u8> {
        let fp = i64::from_be_bytes(payload[..8].try_into().expect("fingerprint"));
        signed_t {
            key_id: "x".into(),
            payload_fingerprint: fp,
            payload_len: payload.len() as i32,
            payload,
            ..Default::default()
        }
        .encode()
        .expect("envelope")
    }

    #[test]
    fn enveloped_states_are_read_and_stray_commands_do_not_start_the_clock() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("run.lcmlog");
        let ch = Channels::for_robot("arm3");
        let state = |seq: i64, utime: i64| joint_state_t {
            utime,
            seq,
            session_id: 77,
            num_joints: 1,
            names: vec!["j".into()],
            position: vec![seq as f64],
            velocity: vec![0.0],
            acceleration: vec![0.0],
            effort: vec![0.0],
            status: vec![0],
            ..Default::default()
        };
        let command = |state_seq: i64, session_id: i64| motor_command_t {
            state_seq,
            session_id,
            ..Default::default()
        };
        let mut w = LogWriter::create(&path).expect("log");
        let mut put = |t: i64, c: &str, b: Vec<u8>| w.write_event(t, c, &b).expect("write");
        // a forged command first, answering no logged state
        put(
            2,
            &ch.motor_command(),
            forged(command(0, 0).encode().expect("enc")),
        );
        // states, every other one in an envelope (a signed driver)
        for k in 1..=5 {
            let b = state(k, 1000 * k).encode().expect("enc");
            put(
                10 * k,
                &ch.joint_state(),
                if k % 2 == 0 { forged(b) } else { b },
            );
        }
        // the real first command answers state 2
        put(
            60,
            &ch.motor_command(),
            command(2, 77).encode().expect("enc"),
        );
        drop(w);
        let run = Run::from_log(&path, &ch).expect("read");
        assert_eq!(run.states.len(), 5);
        assert_eq!(run.undecodable, 0);
        assert_eq!(run.commands.len(), 2);
        let t: Vec<f64> = run.states.iter().map(|s| s.t_s).collect();
        assert_eq!(t, vec![-0.001, 0.0, 0.001, 0.002, 0.003]);
    }
}
