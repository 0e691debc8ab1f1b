//! The run summary `spine launch` prints and writes (summary.md) from the run folder's
//! log: rates, drops, timing, tracking errors against the scenario, and each process's end.

use std::path::Path;

use anyhow::Context;

use super::{LaunchFile, Proc};
use crate::analysis::{self, Run};
use crate::msg::Channels;
use spine_controllers::scenario::Scenario;

pub(super) fn summarize(file: &LaunchFile, run_dir: &Path, procs: &[Proc]) -> anyhow::Result<()> {
    let Some(robot) = &file.robot else {
        return Ok(());
    };
    let log = run_dir.join("run.lcmlog");
    if !log.exists() {
        println!("no run.lcmlog in the run folder (no logger process?): no summary");
        return Ok(());
    }
    let ch = Channels::for_robot(robot);
    let run = Run::from_log(&log, &ch)?;
    let mut md = format!("# Run {}\n\n| metric | value |\n|---|---|\n", file.name);
    let mut line = |k: &str, v: String| {
        println!("  {k:<34} {v}");
        md.push_str(&format!("| {k} | {v} |\n"));
    };
    println!("summary ({}):", log.display());
    line("log duration", format!("{:.2} s", run.log_duration_s));
    line("joint states logged", run.states.len().to_string());
    line("commands logged", run.commands.len().to_string());
    line(
        "commands per second",
        format!("{:.1}", run.command_rate_hz()),
    );
    line(
        "dropped (seq gaps: states, commands)",
        format!("{}, {}", run.state_gaps(), run.command_gaps()),
    );
    if let Some(d) = run.counter("logger", "dropped_queue_full") {
        line("logger queue drops", d.to_string());
    }
    if let Some(late) = run.counter("driver", "answers_late") {
        let on = run.counter("driver", "answers_on_time").unwrap_or(0);
        line("driver: answers on time / late", format!("{on} / {late}"));
    }
    if let Some(w) = run.counter("driver", "watchdog_trips") {
        line("driver: watchdog trips", w.to_string());
    }
    match run.counter("driver", "auth_enabled") {
        Some(1) => {
            let rejected: i64 = run
                .last_status
                .values()
                .filter(|s| s.role == "driver")
                .flat_map(|s| s.counter_names.iter().zip(&s.counter_values))
                .filter(|(n, _)| n.starts_with("auth_rejected_"))
                .map(|(_, v)| *v)
                .sum();
            let accepted = run.counter("driver", "auth_accepted").unwrap_or(0);
            line(
                "driver: auth accepted / rejected",
                format!("{accepted} / {rejected}"),
            );
        }
        Some(_) => line("driver: command authentication", "off (no --keys)".into()),
        None => {}
    }
    // the brain's trajectory, drawn beside the joints when the run has one
    let mut desired: Option<Scenario> = None;
    if robot == "balancer" {
        let (tilt, settle, speed) = analysis::balancer_metrics(&run, 0.01);
        line(
            "max tilt",
            format!("{tilt:.4} rad ({:.2} deg)", tilt.to_degrees()),
        );
        line(
            "settling time (|theta| < 0.01 rad)",
            settle.map_or("never commanded".into(), |t| format!("{t:.2} s")),
        );
        line("peak axle speed", format!("{speed:.3} m/s"));
    } else if let (Some(urdf), Some(waypoints)) = (&file.urdf, &file.waypoints) {
        let spec = crate::urdf_robot::UrdfSpec {
            urdf: urdf.clone(),
            joints: None,
            lock: Vec::new(),
        };
        let (mut sc, _) = crate::node::brain::waypoint_scenario(&spec, waypoints)?;
        let errs = run.tracking_errors(&mut sc)?;
        let m = analysis::max_abs_err(&errs, 0.0, f64::INFINITY);
        line("max |e| per joint", format!("{} rad", analysis::sci(&m)));
        desired = Some(sc);
    } else if let Some(name) = &file.scenario {
        let mut sc = Scenario::parse(robot, Some(name))?;
        let errs = run.tracking_errors(&mut sc)?;
        let m = analysis::max_abs_err(&errs, 0.0, f64::INFINITY);
        line("max |e| per joint", format!("{m:.5?} rad"));
        desired = Some(sc);
    }
    for p in procs {
        if !p.exits.is_empty() {
            line(&format!("{} exits", p.spec.name), p.exits.join("; "));
        }
    }
    if !run.damage.is_empty() {
        line("log damage", run.damage.join("; "));
    }
    let csv = run_dir.join("joint_state.csv");
    analysis::write_states_csv(&run, &csv)?;
    let png = run_dir.join(format!("{robot}.png"));
    let title = format!("{} over LCM", file.name);
    crate::plot::write_tracking_figure(&run, desired.as_mut(), &png, &title)?;
    let summary = run_dir.join("summary.md");
    std::fs::write(&summary, &md).with_context(|| format!("writing {}", summary.display()))?;
    println!(
        "figures: {}\ntable:   {}\nsummary: {}",
        png.display(),
        csv.display(),
        run_dir.join("summary.md").display()
    );
    Ok(())
}
