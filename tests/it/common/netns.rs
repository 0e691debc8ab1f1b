//! Private network namespaces for tests.
//!
//! * [`reexec_in_private_netns`] re-runs the calling test inside `unshare -n`, with
//!   loopback up and a multicast route on it, for in-process LCM tests.
//! * [`NetNs`] creates a named namespace with `ip netns add` (removed on drop), for
//!   tests that run several processes, and veth links between namespaces for
//!   multi-host tests. Addresses used exist only inside these namespaces. What runs
//!   there runs at niceness -10, ahead of the rest of the suite.
//!
//! Both need root (CI runs as root). Nothing here touches a real interface.

use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The niceness of every process a test starts in a [`NetNs`]: the stack under test
/// runs in real time, and the suite's own compute beside it (cargo builds, pinocchio,
/// gcc on lcm-gen's output, node) runs at 0. Once a 2-core CI-like run left the fuzzed
/// balancer's controller silent for 350 ms with the rest of the suite running beside
/// it; a robot gives its control processes the same precedence. `nice` execs, so a
/// child's pid is the program's.
const NS_NICE: &str = "-10";

/// Set in the child that [`reexec_in_private_netns`] starts.
const INSIDE_VAR: &str = "SPINE_TEST_IN_NETNS";

/// Commands run inside a fresh namespace before anything else.
pub const LO_SETUP: &str =
    "ip link set lo up && ip link set lo multicast on && ip route add 224.0.0.0/4 dev lo";

/// Whether this process is the child of [`reexec_in_private_netns`], inside its namespace.
pub fn inside() -> bool {
    std::env::var_os(INSIDE_VAR).is_some()
}

/// Returns `true` when the caller is already inside a private namespace and should run
/// its body. Otherwise re-executes the current test binary inside `unshare -n` (needs root
/// and util-linux), filtered to test `test` of module `module` — pass `module_path!()`:
/// in the one test binary a test's name is `<module>::<test>` — asserts that it ran and
/// passed, and returns `false`.
pub fn reexec_in_private_netns(module: &str, test: &str) -> bool {
    if inside() {
        return true;
    }
    let exe = std::env::current_exe().expect("current test executable");
    let script = format!("{LO_SETUP} && exec \"$0\" \"$@\"");
    let mut unshare = Command::new("unshare");
    unshare.args(["-n", "--", "sh", "-c", &script]).arg(&exe);
    super::run_child(unshare, INSIDE_VAR, module, test);
    false
}

static COUNTER: AtomicUsize = AtomicUsize::new(0);

fn run_ip(args: &[&str]) {
    let out = Command::new("ip")
        .args(args)
        .output()
        .expect("run ip (iproute2)");
    assert!(
        out.status.success(),
        "ip {} failed: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A named network namespace, deleted on drop.
pub struct NetNs {
    pub name: String,
}

impl NetNs {
    /// Creates a namespace with loopback up and multicast routed on it.
    pub fn new(tag: &str) -> NetNs {
        let n = COUNTER.fetch_add(1, Ordering::SeqCst);
        let name = format!("spt-{}-{}-{}", tag, std::process::id(), n);
        run_ip(&["netns", "add", &name]);
        let ns = NetNs { name };
        ns.sh(LO_SETUP);
        ns
    }

    /// Runs a shell snippet inside the namespace and asserts it succeeded.
    pub fn sh(&self, script: &str) {
        let out = Command::new("ip")
            .args(["netns", "exec", &self.name, "sh", "-c", script])
            .output()
            .expect("ip netns exec");
        assert!(
            out.status.success(),
            "in {}: {script}: {}",
            self.name,
            String::from_utf8_lossy(&out.stderr)
        );
    }

    /// A command that runs `program` inside the namespace.
    pub fn command(&self, program: impl AsRef<std::ffi::OsStr>) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.name, "nice", "-n", NS_NICE])
            .arg(program);
        c
    }

    /// Pids of the processes inside the namespace whose command line contains `needle`
    /// (so that a test signals only processes it started, never by name host-wide).
    pub fn pids_matching(&self, needle: &str) -> Vec<i32> {
        let out = Command::new("ip")
            .args(["netns", "pids", &self.name])
            .output()
            .expect("ip netns pids");
        String::from_utf8_lossy(&out.stdout)
            .split_whitespace()
            .filter_map(|p| p.parse::<i32>().ok())
            .filter(|pid| {
                std::fs::read(format!("/proc/{pid}/cmdline"))
                    .map(|c| {
                        String::from_utf8_lossy(&c)
                            .replace('\0', " ")
                            .contains(needle)
                    })
                    .unwrap_or(false)
            })
            .collect()
    }

    /// Sends SIGKILL to the processes of [`Self::pids_matching`]; returns how many.
    pub fn kill_matching(&self, needle: &str) -> usize {
        let pids = self.pids_matching(needle);
        for pid in &pids {
            let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
        }
        pids.len()
    }

    /// Joins two namespaces with a veth pair, giving each end an address in
    /// `10.<subnet>.0.0/24` (which exists only inside these namespaces), and routes
    /// multicast over the link instead of loopback.
    pub fn link(a: &NetNs, b: &NetNs, subnet: u8, a_host: u8, b_host: u8) {
        let n = COUNTER.fetch_add(1, Ordering::SeqCst);
        let va = format!("va{}x{}", std::process::id() % 10000, n);
        let vb = format!("vb{}x{}", std::process::id() % 10000, n);
        run_ip(&[
            "link", "add", &va, "netns", &a.name, "type", "veth", "peer", "name", &vb, "netns",
            &b.name,
        ]);
        a.sh(&format!(
            "ip addr add 10.{subnet}.0.{a_host}/24 dev {va} && ip link set {va} up && ip link set {va} multicast on"
        ));
        b.sh(&format!(
            "ip addr add 10.{subnet}.0.{b_host}/24 dev {vb} && ip link set {vb} up && ip link set {vb} multicast on"
        ));
    }
}

/// Joins `hosts` through a bridge in the namespace `switch` (a private "Ethernet
/// switch"), giving host i the address 10.<subnet>.0.<i+1>/24 and routing multicast over
/// the link, so LCM with ttl=1 reaches every host. Addresses exist only in these namespaces.
pub fn switch(switch: &NetNs, hosts: &[&NetNs], subnet: u8) {
    switch.sh("ip link add br0 type bridge mcast_snooping 0 && ip link set br0 up");
    for (i, h) in hosts.iter().enumerate() {
        let n = COUNTER.fetch_add(1, Ordering::SeqCst);
        let vh = format!("vh{}x{}", std::process::id() % 10000, n);
        let vs = format!("vs{}x{}", std::process::id() % 10000, n);
        run_ip(&[
            "link",
            "add",
            &vh,
            "netns",
            &h.name,
            "type",
            "veth",
            "peer",
            "name",
            &vs,
            "netns",
            &switch.name,
        ]);
        switch.sh(&format!(
            "ip link set {vs} master br0 && ip link set {vs} up"
        ));
        h.sh(&format!(
            "ip addr add 10.{subnet}.0.{}/24 dev {vh} && ip link set {vh} up && \
             ip link set {vh} multicast on && ip route replace 224.0.0.0/4 dev {vh}",
            i + 1
        ));
    }
}

impl Drop for NetNs {
    fn drop(&mut self) {
        // kill anything left inside, then delete
        let _ = Command::new("ip")
            .args(["netns", "pids", &self.name])
            .output()
            .map(|o| {
                for pid in String::from_utf8_lossy(&o.stdout).split_whitespace() {
                    let _ = Command::new("kill").args(["-9", pid]).status();
                }
            });
        let _ = Command::new("ip")
            .args(["netns", "del", &self.name])
            .status();
    }
}
