//! Running a whole stack (logger, driver, controller, brain) as separate processes inside
//! a private network namespace, and the same law and plant stepped in-process, for the
//! integration tests to compare.

use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::Duration;

use super::netns::NetNs;
use super::spine_bin;
use spine::analysis::Run;
use spine::msg::Channels;
use spine_controllers::scenario::Scenario;
use spine_sim::arm3::Q_U;

/// The repository root (tests run processes from there so config/ is found).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Starts `spine ARGS` inside `ns`, with its output in `dir/<name>.log`. Drivers and
/// controllers run at real-time priority, as on a robot; every other role at normal
/// priority, so that it cannot keep them off the CPU.
pub fn spawn(ns: &NetNs, dir: &Path, name: &str, args: &[&str]) -> Child {
    let log = std::fs::File::create(dir.join(format!("{name}.log"))).expect("process log");
    let err = log.try_clone().expect("clone");
    let realtime = matches!(args.first(), Some(&"driver") | Some(&"controller"));
    let mut cmd = if realtime {
        let mut c = ns.command("chrt");
        c.args(["-f", "50"]).arg(spine_bin());
        c
    } else {
        ns.command(spine_bin())
    };
    cmd.args(args)
        .current_dir(root())
        .stdin(Stdio::null())
        .stdout(log)
        .stderr(err)
        .spawn()
        .expect("spawn spine")
}

/// The number in "… {n} {what}" of a process's log, e.g. "chaos command: 2000 commands".
pub fn reported(dir: &Path, name: &str, what: &str) -> i64 {
    let text = std::fs::read_to_string(dir.join(format!("{name}.log"))).unwrap_or_default();
    text.lines()
        .rev()
        .find_map(|l| {
            let i = l.find(what)?;
            l[..i].split_whitespace().last()?.parse().ok()
        })
        .unwrap_or_else(|| panic!("{name}.log reports no '{what}':\n{text}"))
}

/// Every `.log` in `dir`, for failure messages.
pub fn logs(dir: &Path) -> String {
    std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok())
                .filter(|e| e.path().extension().is_some_and(|x| x == "log"))
                .map(|e| {
                    format!(
                        "--- {}\n{}",
                        e.path().display(),
                        std::fs::read_to_string(e.path()).unwrap_or_default()
                    )
                })
                .collect()
        })
        .unwrap_or_default()
}

/// Sends SIGINT (a clean stop) to a child.
pub fn interrupt(c: &Child) {
    let _ = std::process::Command::new("kill")
        .args(["-INT", &c.id().to_string()])
        .status();
}

/// Waits for every child; panics with all logs if one failed.
pub fn wait_all(children: Vec<Child>, dir: &Path) {
    for mut c in children {
        let st = c.wait().expect("wait");
        if !st.success() {
            panic!("a stack process failed ({st}):\n{}", logs(dir));
        }
    }
}

/// Stops `others` with SIGINT and waits for them, then the logger last (200 ms later,
/// so it records their final messages); panics with all logs if one failed.
pub fn stop_then_logger(others: Vec<Child>, logger: Child, dir: &Path) {
    for c in &others {
        interrupt(c);
    }
    wait_all(others, dir);
    std::thread::sleep(Duration::from_millis(200));
    interrupt(&logger);
    wait_all(vec![logger], dir);
}

/// What to run.
#[derive(Clone, Debug)]
pub struct StackSpec<'a> {
    pub robot: &'a str,
    pub law: &'a str,
    pub scenario: &'a str,
    pub q0: &'a [f64],
    pub qd0: &'a [f64],
    /// Length of the commanded run, s (processes get a start-up margin on top).
    pub secs: f64,
    /// Simulated driver on simulated time (`--lockstep`).
    pub lockstep: bool,
    /// With `lockstep`: how long the driver waits for an answer before it counts it
    /// lost and applies the previous command (`--lockstep-timeout-ms`).
    pub lockstep_timeout_ms: Option<u64>,
    /// Shell commands run inside the namespace before the processes start (e.g. nft).
    pub setup: Option<&'a str>,
    /// Extra `spine` processes started with the stack: (name, args).
    pub extra: Vec<(&'a str, Vec<String>)>,
    /// Extra arguments of the driver, the controller and the brain (e.g. --keys).
    pub driver_args: Vec<String>,
    pub controller_args: Vec<String>,
    pub brain_args: Vec<String>,
}

impl<'a> StackSpec<'a> {
    pub fn new(
        robot: &'a str,
        law: &'a str,
        scenario: &'a str,
        q0: &'a [f64],
        qd0: &'a [f64],
        secs: f64,
    ) -> Self {
        StackSpec {
            robot,
            law,
            scenario,
            q0,
            qd0,
            secs,
            lockstep: false,
            lockstep_timeout_ms: None,
            setup: None,
            extra: Vec::new(),
            driver_args: Vec::new(),
            controller_args: Vec::new(),
            brain_args: Vec::new(),
        }
    }
}

fn join(v: &[f64]) -> String {
    v.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(",")
}

/// Runs the stack and returns the decoded log and the folder holding the logs.
pub fn run_stack(spec: &StackSpec<'_>) -> (Run, PathBuf) {
    let ns = NetNs::new("stack");
    if let Some(script) = spec.setup {
        ns.sh(script);
    }
    let dir = tempfile::tempdir().expect("tempdir").keep();
    let log = dir.join("run.lcmlog");
    // processes start in about a second; the run itself then lasts `secs` (t = 0 at the
    // first command), so give every process that margin
    // The driver stops after `secs` of simulated time since its first valid command
    // (--run-s), however long the start-up took; the wall-clock limits are only a bound.
    let bound = format!("{}", spec.secs + 30.0);
    let run_s = format!("{}", spec.secs + 0.05);
    let logger = spawn(
        &ns,
        &dir,
        "logger",
        &[
            "logger",
            "--out",
            log.to_str().expect("utf8"),
            "--duration-s",
            &bound,
        ],
    );
    std::thread::sleep(Duration::from_millis(300));
    let q0a = format!("--q0={}", join(spec.q0));
    let qd0a = format!("--qd0={}", join(spec.qd0));
    let mut dargs = vec![
        "driver",
        "sim",
        "--robot",
        spec.robot,
        &q0a,
        &qd0a,
        "--run-s",
        &run_s,
        "--duration-s",
        &bound,
    ];
    let timeout = spec
        .lockstep_timeout_ms
        .map(|ms| format!("--lockstep-timeout-ms={ms}"));
    if spec.lockstep {
        dargs.push("--lockstep");
        if let Some(t) = &timeout {
            dargs.push(t);
        }
    }
    dargs.extend(spec.driver_args.iter().map(String::as_str));
    let driver = spawn(&ns, &dir, "driver", &dargs);
    let mut cargs = vec![
        "controller",
        spec.law,
        "--robot",
        spec.robot,
        "--duration-s",
        &bound,
    ];
    cargs.extend(spec.controller_args.iter().map(String::as_str));
    let mut others = vec![spawn(&ns, &dir, "controller", &cargs)];
    let mut bargs = vec![
        "brain",
        "--robot",
        spec.robot,
        "--scenario",
        spec.scenario,
        "--duration-s",
        &bound,
    ];
    bargs.extend(spec.brain_args.iter().map(String::as_str));
    others.push(spawn(&ns, &dir, "brain", &bargs));
    for (name, args) in &spec.extra {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        others.push(spawn(&ns, &dir, name, &a));
    }
    wait_all(vec![driver], &dir);
    // then stop the rest cleanly, the logger last
    std::thread::sleep(Duration::from_millis(100));
    stop_then_logger(others, logger, &dir);
    let run = Run::from_log(&log, &Channels::for_robot(spec.robot)).expect("read the run's log");
    eprintln!(
        "{}: driver answers on time {:?}, late {:?}, watchdog trips {:?}, clamped {:?}",
        spec.robot,
        run.counter("driver", "answers_on_time"),
        run.counter("driver", "answers_late"),
        run.counter("driver", "watchdog_trips"),
        run.counter("driver", "clamped")
    );
    (run, dir)
}

/// The same law and plant stepped in-process at 1 kHz: (t, q) samples.
pub fn in_process(spec: &StackSpec<'_>) -> Vec<(f64, Vec<f64>)> {
    let cfg = root().join("config/robots").join(spec.robot);
    let mut plant = spine_sim::config::plant_from_file(&cfg.join("plant.toml")).expect("plant");
    plant.reset(spec.q0, spec.qd0).expect("reset");
    let gains = std::fs::read_to_string(cfg.join("gains.toml")).expect("gains");
    let mut law = spine_controllers::build_law(spec.robot, spec.law, &gains).expect("law");
    let mut sc = Scenario::parse(spec.robot, Some(spec.scenario)).expect("scenario");
    let dt = 1e-3;
    let mut out = Vec::new();
    let steps = (spec.secs / dt).round() as usize;
    for k in 0..steps {
        let t = k as f64 * dt;
        let s = plant.sample();
        out.push((t, s.position.clone()));
        let r = sc.at(t).expect("setpoint");
        let sp = spine_controllers::Setpoint {
            q: r.q,
            qd: r.qd,
            qdd: r.qdd,
        };
        let cmd = law.step(&s, &sp, dt).expect("law step");
        plant.step(&cmd, dt).expect("plant step");
    }
    out
}

/// Tracking errors of in-process samples against the scenario.
pub fn errors_of(samples: &[(f64, Vec<f64>)], robot: &str, scenario: &str) -> Vec<(f64, Vec<f64>)> {
    let mut sc = Scenario::parse(robot, Some(scenario)).expect("scenario");
    samples
        .iter()
        .map(|(t, q)| {
            let qr = sc.at(*t).expect("setpoint").q;
            (*t, q.iter().zip(&qr).map(|(a, b)| a - b).collect())
        })
        .collect()
}

/// One test's private namespace, folder and log, with a logger already recording.
pub struct Session {
    pub ns: NetNs,
    pub dir: PathBuf,
    pub log: PathBuf,
}

impl Session {
    /// A new namespace and folder.
    pub fn new(tag: &str) -> Session {
        let ns = NetNs::new(tag);
        let dir = tempfile::tempdir().expect("tempdir").keep();
        let log = dir.join("run.lcmlog");
        Session { ns, dir, log }
    }

    /// Starts a logger into `self.log` for `secs` and gives it time to subscribe.
    pub fn logger(&self, secs: &str) -> Child {
        let c = self.spawn(
            "logger",
            &[
                "logger",
                "--out",
                self.log.to_str().expect("utf8"),
                "--duration-s",
                secs,
            ],
        );
        std::thread::sleep(Duration::from_millis(300));
        c
    }

    /// Starts `spine ARGS` in the namespace (see [`spawn`]).
    pub fn spawn(&self, name: &str, args: &[&str]) -> Child {
        spawn(&self.ns, &self.dir, name, args)
    }

    /// A simulated arm3 driver at the paper's start q = `Q_U`, at rest, for `secs`.
    pub fn arm3_driver(&self, secs: &str) -> Child {
        let q0 = format!("--q0={}", super::csv(&Q_U));
        self.spawn(
            "driver",
            &[
                "driver",
                "sim",
                "--robot",
                "arm3",
                &q0,
                "--duration-s",
                secs,
            ],
        )
    }

    /// Stops `others`, then the logger (see [`stop_then_logger`]).
    pub fn stop(&self, others: Vec<Child>, logger: Child) {
        stop_then_logger(others, logger, &self.dir);
    }

    /// Waits for the children (see [`wait_all`]).
    pub fn wait(&self, children: Vec<Child>) {
        wait_all(children, &self.dir);
    }

    /// The run recorded for `robot`.
    pub fn read(&self, robot: &str) -> Run {
        Run::from_log(&self.log, &Channels::for_robot(robot)).expect("read the run's log")
    }
}

/// Largest |q - q*| per joint over [t0, t1] of a run, against its scenario.
pub fn max_tracking_err(run: &Run, robot: &str, scenario: &str, t0: f64, t1: f64) -> Vec<f64> {
    let mut sc = Scenario::parse(robot, Some(scenario)).expect("scenario");
    let errs = run.tracking_errors(&mut sc).expect("errors");
    spine::analysis::max_abs_err(&errs, t0, t1)
}

/// The LCM URL of the three-host set-up: ttl=1 crosses its (private) switch.
pub const THREE_HOSTS_URL: &str = "udpm://239.255.76.67:7667?ttl=1";

/// Three hosts (brain, cerebellum, actuators, as `tests/launch/multihost.toml` names
/// them) joined by a private switch, each running a deputy with its process logs in
/// `dir/<host>/` and its own output in `dir/deputy-<host>.log`.
pub struct ThreeHosts {
    _switch: NetNs,
    pub hosts: [NetNs; 3],
    pub names: [&'static str; 3],
    pub dir: PathBuf,
    deputies: Vec<Child>,
}

impl ThreeHosts {
    pub fn new() -> ThreeHosts {
        let sw = NetNs::new("sw");
        let hosts = [NetNs::new("brain"), NetNs::new("cereb"), NetNs::new("act")];
        super::netns::switch(&sw, &[&hosts[0], &hosts[1], &hosts[2]], 77);
        let dir = tempfile::tempdir().expect("tempdir").keep();
        let names = ["brain", "cerebellum", "actuators"];
        let mut deputies = Vec::new();
        for (ns, name) in hosts.iter().zip(names) {
            let log = std::fs::File::create(dir.join(format!("deputy-{name}.log"))).expect("log");
            let err = log.try_clone().expect("clone");
            let logs = dir.join(name);
            deputies.push(
                ns.command(spine_bin())
                    .args(["deputy", "--host", name, "--log-dir"])
                    .arg(&logs)
                    .env("LCM_DEFAULT_URL", THREE_HOSTS_URL)
                    .current_dir(root())
                    .stdin(Stdio::null())
                    .stdout(log)
                    .stderr(err)
                    .spawn()
                    .expect("deputy"),
            );
        }
        ThreeHosts {
            _switch: sw,
            hosts,
            names,
            dir,
            deputies,
        }
    }

    /// Starts `spine launch ARGS` on the brain host, its output in `dir/<log>`.
    pub fn launch(&self, args: &[&str], log: &str) -> Child {
        let out = std::fs::File::create(self.dir.join(log)).expect("log");
        let err = out.try_clone().expect("clone");
        self.hosts[0]
            .command(spine_bin())
            .arg("launch")
            .args(args)
            .env("LCM_DEFAULT_URL", THREE_HOSTS_URL)
            .current_dir(root())
            .stdin(Stdio::null())
            .stdout(out)
            .stderr(err)
            .spawn()
            .expect("launch")
    }

    /// Stops the deputies (SIGINT) and returns what each said, in host order.
    pub fn stop(mut self) -> Vec<String> {
        for d in &self.deputies {
            interrupt(d);
        }
        for d in &mut self.deputies {
            let _ = d.wait();
        }
        self.names
            .iter()
            .map(|n| {
                std::fs::read_to_string(self.dir.join(format!("deputy-{n}.log")))
                    .unwrap_or_default()
            })
            .collect()
    }
}

impl Default for ThreeHosts {
    fn default() -> Self {
        ThreeHosts::new()
    }
}
