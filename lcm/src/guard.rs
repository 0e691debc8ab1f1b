//! The datagram guard: puts spine-wire's classic BPF filter on liblcm's receive socket
//! before any handler exists, so that liblcm's parser (which trusts channel NULs and
//! fragment offsets, see `spine_wire::udpm`) only ever sees well-formed datagrams, and
//! counts what the filter drops, by reason.
//!
//! * liblcm 1.3–1.5 opens its receive socket lazily (`_setup_recv_parts`, on the first
//!   subscribe or `lcm_get_fileno`) and hides it behind a notify pipe. So before the first
//!   subscription `install` asks for the fileno, finds the UDP socket bound to the
//!   URL's port that appeared in that call, attaches the filter, and empties the socket's
//!   queue of anything that arrived before the filter did. Until then no handler exists,
//!   and liblcm 1.3.1 discards every datagram of a channel without handlers after only
//!   bounded reads (see SECURITY.md, "Datagram guard").
//! * Counting: a watcher thread reads the kernel's drop count of each guarded socket
//!   (`SO_MEMINFO`) ten times a second (`guard_socket_drops`: the filter's drops plus
//!   buffer overflows). At the first drop it opens one more socket per process and group
//!   (`counting_socket`) that joins the group with the filter's complement, so it
//!   receives exactly the datagrams the guard drops; a thread classifies them with
//!   `spine_wire::classify` into process-wide counters that every heartbeat reports
//!   (`guard_dropped_<reason>`). The counting socket costs every datagram a copy in the
//!   kernel, so it exists only once something has been dropped.
//! * `SPINE_LCM_GUARD=off` leaves liblcm unguarded, for benchmarks and negative-control
//!   tests only; processes then say so on stderr and report `guard_enabled = 0`.
//!   `SPINE_LCM_GUARD=accept-all` is the benchmark's control: an unguarded socket with a
//!   one-instruction filter that keeps everything, to tell what any filter costs from
//!   what the guard's program costs.
//!
//! Every `unsafe` block here is a plain socket call on a descriptor this module checked.

use std::collections::HashSet;
use std::ffi::c_void;
use std::io;
use std::net::{Ipv4Addr, UdpSocket};
use std::os::fd::{AsFd, AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Mutex, OnceLock};

use spine_wire::bpf::Insn;
use spine_wire::filter::{program, Verdicts};
use spine_wire::{classify, Reject};

/// The environment variable that turns the guard off (`off`, or `accept-all` for a
/// benchmark's control); anything else leaves it on.
pub const GUARD_ENV: &str = "SPINE_LCM_GUARD";
/// The value of [`GUARD_ENV`] for the benchmark control: no guard, but a filter that
/// keeps every datagram.
pub const GUARD_ACCEPT_ALL: &str = "accept-all";

const REASONS: usize = Reject::ALL.len();
static DROPPED: [AtomicU64; REASONS] = [const { AtomicU64::new(0) }; REASONS];
static REFUSED_DATA_SIZE: AtomicU64 = AtomicU64::new(0);
static GUARDED_SOCKETS: AtomicU64 = AtomicU64::new(0);
static SOCKET_DROPS: AtomicU64 = AtomicU64::new(0);
static COUNTING: AtomicBool = AtomicBool::new(false);
static WARNED_OFF: AtomicBool = AtomicBool::new(false);

/// Counter names, in [`Reject::ALL`] order (checked by a unit test).
const DROPPED_NAMES: [&str; REASONS] = [
    "guard_dropped_too_short",
    "guard_dropped_bad_magic",
    "guard_dropped_unterminated_channel",
    "guard_dropped_channel_too_long",
    "guard_dropped_fragment_header_too_short",
    "guard_dropped_message_too_large",
    "guard_dropped_offset_beyond_message",
    "guard_dropped_fragment_overruns_message",
    "guard_dropped_fragment_number_out_of_range",
    "guard_dropped_impossible_fragment_count",
];

/// What [`GUARD_ENV`] asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Mode {
    On,
    Off,
    /// No guard, but [`ACCEPT_ALL`] on the socket (the benchmark's control).
    AcceptAll,
}

fn mode() -> Mode {
    match std::env::var(GUARD_ENV) {
        Ok(v) if v.eq_ignore_ascii_case("off") => Mode::Off,
        Ok(v) if v.eq_ignore_ascii_case(GUARD_ACCEPT_ALL) => Mode::AcceptAll,
        _ => Mode::On,
    }
}

/// The value of [`GUARD_ENV`] that turned the guard off.
fn off_value() -> &'static str {
    if mode() == Mode::AcceptAll {
        GUARD_ACCEPT_ALL
    } else {
        "off"
    }
}

/// Whether the guard is on for this process (`SPINE_LCM_GUARD` is neither `off` nor
/// `accept-all`).
pub fn enabled() -> bool {
    mode() == Mode::On
}

/// The control filter: keep every datagram whole.
const ACCEPT_ALL: [libc::sock_filter; 1] = [libc::sock_filter {
    code: spine_wire::bpf::RET | spine_wire::bpf::K,
    jt: 0,
    jf: 0,
    k: u32::MAX,
}];

/// The process-wide guard counters, as `status_t` counters:
/// * `guard_enabled`: 1 when the filter is on every receive socket of this process;
/// * `guard_sockets`: liblcm receive sockets guarded;
/// * `guard_socket_drops`: what the kernel dropped on those sockets: the filter's drops
///   and receive-buffer overflows;
/// * `guard_dropped`, `guard_dropped_<reason>`: datagrams the filter dropped, by reason,
///   counted from the first drop on (`guard_counting` = 1 from then; the first ones, and
///   any beyond the counting socket's buffer in a flood, are only in
///   `guard_socket_drops`);
/// * `guard_refused_data_size`: deliveries whose size liblcm got wrong, refused by the
///   handler trampoline before any slice was built.
pub fn counters() -> Vec<(&'static str, i64)> {
    let v = |a: &AtomicU64| i64::try_from(a.load(Ordering::Relaxed)).unwrap_or(i64::MAX);
    let mut out = Vec::with_capacity(REASONS + 6);
    out.push(("guard_enabled", i64::from(enabled())));
    out.push(("guard_sockets", v(&GUARDED_SOCKETS)));
    out.push((
        "guard_counting",
        i64::from(COUNTING.load(Ordering::Relaxed)),
    ));
    out.push(("guard_socket_drops", v(&SOCKET_DROPS)));
    let total: i64 = DROPPED.iter().map(v).fold(0i64, i64::saturating_add);
    out.push(("guard_dropped", total));
    out.extend(DROPPED_NAMES.iter().zip(&DROPPED).map(|(n, a)| (*n, v(a))));
    out.push(("guard_refused_data_size", v(&REFUSED_DATA_SIZE)));
    out
}

/// One line on what the guard did in this process, for exit messages and `spine spy`,
/// e.g. `guard: 40 malformed datagrams dropped (unterminated_channel 20, …)`.
pub fn summary() -> String {
    if !enabled() {
        let what = off_value();
        return format!("guard: OFF ({GUARD_ENV}={what}): liblcm receives unguarded");
    }
    let mut parts = Vec::new();
    let mut total = 0u64;
    for (r, a) in Reject::ALL.iter().zip(&DROPPED) {
        let n = a.load(Ordering::Relaxed);
        if n > 0 {
            total += n;
            parts.push(format!("{} {n}", r.name()));
        }
    }
    let refused = REFUSED_DATA_SIZE.load(Ordering::Relaxed);
    let mut s = format!(
        "guard: {} socket(s) guarded, {} datagram(s) dropped by the kernel, {total} malformed counted",
        GUARDED_SOCKETS.load(Ordering::Relaxed),
        SOCKET_DROPS.load(Ordering::Relaxed)
    );
    if !parts.is_empty() {
        s.push_str(&format!(" ({})", parts.join(", ")));
    }
    if refused > 0 {
        s.push_str(&format!(", {refused} bad-size deliveries refused"));
    }
    s
}

/// [`summary`] if this process received over `udpm` (something to report), else `None`.
pub fn exit_summary() -> Option<String> {
    let received =
        GUARDED_SOCKETS.load(Ordering::Relaxed) > 0 || WARNED_OFF.load(Ordering::Relaxed);
    received.then(summary)
}

/// Counts a delivery the trampoline refused.
pub(super) fn count_refused_data_size() {
    REFUSED_DATA_SIZE.fetch_add(1, Ordering::Relaxed);
}

/// The multicast group and port of an LCM URL whose provider is `udpm`, `Ok(None)` for
/// other providers (memq, file, …: nothing to guard), and an error for a `udpm` URL this
/// cannot read (so that nothing receives unguarded). `None` for the URL means liblcm's
/// default: `$LCM_DEFAULT_URL`, then `udpm://239.255.76.67:7667`.
pub fn udpm_endpoint(url: Option<&str>) -> Result<Option<(Ipv4Addr, u16)>, String> {
    let env;
    let url = match url {
        Some(u) => u,
        None => {
            env = std::env::var("LCM_DEFAULT_URL").unwrap_or_default();
            env.as_str()
        }
    };
    let (provider, rest) = match url.split_once("://") {
        Some((p, r)) => (p, r),
        None if url.is_empty() => ("udpm", ""),
        None => (url, ""),
    };
    if provider != "udpm" {
        return Ok(None);
    }
    let unreadable = || format!("cannot read the multicast group and port of LCM URL {url:?}");
    let addr = rest.split('?').next().unwrap_or("");
    let (ip, port) = match addr.split_once(':') {
        Some((ip, port)) => (ip, port.parse::<u16>().map_err(|_| unreadable())?),
        None => (addr, 7667),
    };
    let ip = if ip.is_empty() {
        Ipv4Addr::new(239, 255, 76, 67)
    } else {
        ip.parse().map_err(|_| unreadable())?
    };
    Ok(Some((ip, port)))
}

fn filter(v: Verdicts) -> io::Result<&'static [libc::sock_filter]> {
    static GUARD: OnceLock<Result<Vec<libc::sock_filter>, String>> = OnceLock::new();
    static COUNT: OnceLock<Result<Vec<libc::sock_filter>, String>> = OnceLock::new();
    let cell = if v == Verdicts::GUARD { &GUARD } else { &COUNT };
    let built = cell.get_or_init(|| {
        program(v)
            .map(|p| p.iter().map(to_sock_filter).collect())
            .map_err(|e| e.to_string())
    });
    built
        .as_deref()
        .map_err(|e| io::Error::other(format!("guard filter does not assemble: {e}")))
}

fn to_sock_filter(i: &Insn) -> libc::sock_filter {
    libc::sock_filter {
        code: i.code,
        jt: i.jt,
        jf: i.jf,
        k: i.k,
    }
}

fn attach_raw(fd: RawFd, prog: &[libc::sock_filter]) -> io::Result<()> {
    let fprog = libc::sock_fprog {
        len: u16::try_from(prog.len()).map_err(|_| io::Error::other("filter too long"))?,
        filter: prog.as_ptr().cast_mut(),
    };
    // SAFETY: `fprog` points at `prog`, which outlives the call; the kernel copies the
    // program. A bad `fd` makes setsockopt fail with EBADF/ENOTSOCK, which we return.
    let rc = unsafe {
        libc::setsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_ATTACH_FILTER,
            std::ptr::from_ref(&fprog).cast::<c_void>(),
            std::mem::size_of::<libc::sock_fprog>() as libc::socklen_t,
        )
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Attaches the guard filter to any UDP socket: it then receives only datagrams that
/// liblcm can parse safely. (spine attaches it to liblcm's own socket; this is for tests
/// and for other receivers of LCM traffic.)
pub fn attach_guard(socket: &impl AsFd) -> io::Result<()> {
    attach_raw(socket.as_fd().as_raw_fd(), filter(Verdicts::GUARD)?)
}

/// The local IPv4 port of `fd` if it is a UDP socket, else `None`.
fn udp_port(fd: RawFd) -> Option<u16> {
    let mut ty: libc::c_int = 0;
    let mut len = std::mem::size_of::<libc::c_int>() as libc::socklen_t;
    // SAFETY: `ty` and `len` are valid for writes of the sizes given; a non-socket fd
    // makes getsockopt fail (ENOTSOCK) without touching them.
    let rc = unsafe {
        libc::getsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_TYPE,
            std::ptr::from_mut(&mut ty).cast::<c_void>(),
            &mut len,
        )
    };
    if rc != 0 || ty != libc::SOCK_DGRAM {
        return None;
    }
    // SAFETY: all-zero is a valid sockaddr_in.
    let mut addr: libc::sockaddr_in = unsafe { std::mem::zeroed() };
    let mut alen = std::mem::size_of::<libc::sockaddr_in>() as libc::socklen_t;
    // SAFETY: `addr` has room for `alen` bytes; the kernel writes at most that many.
    let rc = unsafe {
        libc::getsockname(
            fd,
            std::ptr::from_mut(&mut addr).cast::<libc::sockaddr>(),
            &mut alen,
        )
    };
    if rc != 0 || i32::from(addr.sin_family) != libc::AF_INET {
        return None;
    }
    Some(u16::from_be(addr.sin_port))
}

/// The sockets open in this process: (descriptor, `socket:[inode]`). The inode tells a
/// new socket from an old one whose descriptor number was reused.
fn open_sockets() -> HashSet<(RawFd, String)> {
    std::fs::read_dir("/proc/self/fd")
        .map(|rd| {
            rd.filter_map(|e| {
                let e = e.ok()?;
                let fd = e.file_name().to_str()?.parse().ok()?;
                let target = std::fs::read_link(e.path()).ok()?;
                let target = target.to_str()?;
                target
                    .starts_with("socket:")
                    .then(|| (fd, target.to_owned()))
            })
            .collect()
        })
        .unwrap_or_default()
}

/// Reads and discards whatever is queued on `fd` (datagrams that arrived before its
/// filter), without blocking. Returns how many.
fn drain(fd: RawFd) -> usize {
    let mut buf = vec![0u8; 65_536];
    let mut n = 0;
    while n < 100_000 {
        // SAFETY: `buf` is valid for writes of its length; MSG_DONTWAIT never blocks.
        let rc = unsafe {
            libc::recv(
                fd,
                buf.as_mut_ptr().cast::<c_void>(),
                buf.len(),
                libc::MSG_DONTWAIT,
            )
        };
        if rc < 0 {
            break;
        }
        n += 1;
    }
    n
}

/// Serialises guard set-up across threads, so that the descriptors that appear during one
/// instance's set-up are its own.
static SETUP: Mutex<()> = Mutex::new(());

/// What the caller does to make liblcm open its receive socket (`lcm_get_fileno`);
/// returns false when liblcm failed.
pub(super) fn install(
    endpoint: (Ipv4Addr, u16),
    open_receive: impl FnOnce() -> bool,
) -> io::Result<()> {
    let _one_at_a_time = SETUP.lock().unwrap_or_else(|p| p.into_inner());
    let before = open_sockets();
    if !open_receive() {
        return Err(io::Error::other(
            "liblcm could not open its receive socket (is a multicast route set up?)",
        ));
    }
    let (group, port) = endpoint;
    let receive_sockets = || {
        let mut fds: Vec<RawFd> = open_sockets()
            .difference(&before)
            .map(|(fd, _)| *fd)
            .filter(|fd| udp_port(*fd) == Some(port))
            .collect();
        fds.sort_unstable();
        fds
    };
    if !enabled() {
        if !WARNED_OFF.swap(true, Ordering::Relaxed) {
            let what = off_value();
            eprintln!(
                "spine: {GUARD_ENV}={what}: liblcm's receive path is NOT guarded against malformed datagrams (benchmarks and tests only)"
            );
        }
        if mode() == Mode::AcceptAll {
            let fds = receive_sockets();
            if fds.is_empty() {
                return Err(io::Error::other(format!(
                    "could not find liblcm's receive socket on port {port} for the {GUARD_ACCEPT_ALL} filter"
                )));
            }
            for fd in fds {
                attach_raw(fd, &ACCEPT_ALL)?;
            }
        }
        return Ok(());
    }
    let fds = receive_sockets();
    if fds.is_empty() {
        return Err(io::Error::other(format!(
            "could not find liblcm's receive socket on port {port} to guard it; refusing to receive unguarded"
        )));
    }
    let prog = filter(Verdicts::GUARD)?;
    let sockets = open_sockets();
    for fd in fds {
        attach_raw(fd, prog)
            .map_err(|e| io::Error::new(e.kind(), format!("guarding liblcm's socket: {e}")))?;
        drain(fd);
        GUARDED_SOCKETS.fetch_add(1, Ordering::Relaxed);
        if let Some((_, id)) = sockets.iter().find(|(f, _)| *f == fd) {
            watch(Guarded {
                fd,
                id: id.clone(),
                group,
                port,
                drops: socket_drops(fd).unwrap_or(0),
            });
        }
    }
    Ok(())
}

/// A guarded liblcm socket, as the watcher knows it.
struct Guarded {
    fd: RawFd,
    /// `socket:[inode]`: the watcher stops when the descriptor is no longer this socket.
    id: String,
    group: Ipv4Addr,
    port: u16,
    /// The kernel's drop count when last read.
    drops: u32,
}

/// `SO_MEMINFO` (asm-generic/socket.h; not in the libc crate).
const SO_MEMINFO: libc::c_int = 55;

/// The kernel's count of datagrams dropped on `fd` (filter and overflow).
fn socket_drops(fd: RawFd) -> Option<u32> {
    let mut info = [0u32; 16];
    let mut len = std::mem::size_of_val(&info) as libc::socklen_t;
    // SAFETY: `info` has room for `len` bytes; the kernel writes at most that many.
    let rc = unsafe {
        libc::getsockopt(
            fd,
            libc::SOL_SOCKET,
            SO_MEMINFO,
            info.as_mut_ptr().cast::<c_void>(),
            &mut len,
        )
    };
    let at = libc::SK_MEMINFO_DROPS as usize;
    (rc == 0 && (len as usize) > at * 4).then(|| info[at])
}

/// Adds `g` to the watcher's sockets (and starts the watcher once per process).
fn watch(g: Guarded) {
    static WATCHED: Mutex<Vec<Guarded>> = Mutex::new(Vec::new());
    static STARTED: AtomicBool = AtomicBool::new(false);
    WATCHED.lock().unwrap_or_else(|p| p.into_inner()).push(g);
    if STARTED.swap(true, Ordering::SeqCst) {
        return;
    }
    let spawned = std::thread::Builder::new()
        .name("lcm-guard-watch".into())
        .spawn(|| loop {
            std::thread::sleep(std::time::Duration::from_millis(100));
            let mut watched = WATCHED.lock().unwrap_or_else(|p| p.into_inner());
            watched.retain_mut(|g| {
                let same = std::fs::read_link(format!("/proc/self/fd/{}", g.fd))
                    .is_ok_and(|t| t.to_str() == Some(g.id.as_str()));
                let Some(now) = socket_drops(g.fd).filter(|_| same) else {
                    return false; // closed with its Lcm
                };
                let new = now.wrapping_sub(g.drops);
                if new > 0 {
                    g.drops = now;
                    SOCKET_DROPS.fetch_add(u64::from(new), Ordering::Relaxed);
                    start_counting(g.group, g.port);
                }
                true
            });
        });
    if let Err(e) = spawned {
        eprintln!("spine: guard watcher not started (drops will not be counted): {e}");
    }
}

/// Starts the counting socket for `group:port` once per process.
fn start_counting(group: Ipv4Addr, port: u16) {
    static STARTED: Mutex<Vec<(Ipv4Addr, u16)>> = Mutex::new(Vec::new());
    let mut started = STARTED.lock().unwrap_or_else(|p| p.into_inner());
    if started.contains(&(group, port)) {
        return;
    }
    match counting_socket(group, port) {
        Ok(sock) => {
            let spawned = std::thread::Builder::new()
                .name("lcm-guard-count".into())
                .spawn(move || count_loop(&sock));
            match spawned {
                Ok(_) => {
                    started.push((group, port));
                    COUNTING.store(true, Ordering::Relaxed);
                }
                Err(e) => eprintln!("spine: guard counting thread not started: {e}"),
            }
        }
        Err(e) => eprintln!(
            "spine: datagrams dropped by the guard on {group}:{port} will not be counted: {e}"
        ),
    }
}

fn set_int(fd: RawFd, level: libc::c_int, name: libc::c_int, v: libc::c_int) -> io::Result<()> {
    // SAFETY: `v` is a valid c_int for the call's duration.
    let rc = unsafe {
        libc::setsockopt(
            fd,
            level,
            name,
            std::ptr::from_ref(&v).cast::<c_void>(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// A UDP socket on `group:port` (shared with liblcm's, as every LCM receiver shares it)
/// that receives exactly the datagrams the guard drops.
fn counting_socket(group: Ipv4Addr, port: u16) -> io::Result<UdpSocket> {
    // SAFETY: plain socket creation; the result is checked before use.
    let raw = unsafe { libc::socket(libc::AF_INET, libc::SOCK_DGRAM | libc::SOCK_CLOEXEC, 0) };
    if raw < 0 {
        return Err(io::Error::last_os_error());
    }
    // SAFETY: `raw` is a fresh descriptor that nothing else owns.
    let fd = unsafe { OwnedFd::from_raw_fd(raw) };
    let r = fd.as_raw_fd();
    set_int(r, libc::SOL_SOCKET, libc::SO_REUSEADDR, 1)?;
    set_int(r, libc::SOL_SOCKET, libc::SO_REUSEPORT, 1)?;
    // the complement goes on before bind, so nothing well formed is ever queued here
    attach_raw(r, filter(Verdicts::COUNT_REJECTS)?)?;
    let addr = libc::sockaddr_in {
        sin_family: libc::AF_INET as libc::sa_family_t,
        sin_port: port.to_be(),
        sin_addr: libc::in_addr { s_addr: 0 },
        sin_zero: [0; 8],
    };
    // SAFETY: `addr` is a valid sockaddr_in of the length given.
    let rc = unsafe {
        libc::bind(
            r,
            std::ptr::from_ref(&addr).cast::<libc::sockaddr>(),
            std::mem::size_of::<libc::sockaddr_in>() as libc::socklen_t,
        )
    };
    if rc != 0 {
        return Err(io::Error::last_os_error());
    }
    let sock = UdpSocket::from(fd);
    sock.join_multicast_v4(&group, &Ipv4Addr::UNSPECIFIED)?;
    Ok(sock)
}

fn count_loop(sock: &UdpSocket) {
    let mut buf = vec![0u8; 65_536];
    loop {
        match sock.recv(&mut buf) {
            Ok(n) => {
                let d = buf.get(..n).unwrap_or(&[]);
                // the complement only lets malformed datagrams through; should a
                // well-formed one arrive, it is not a drop and is not counted
                if let Err(r) = classify(d) {
                    DROPPED[r.index()].fetch_add(1, Ordering::Relaxed);
                }
            }
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(_) => {
                COUNTING.store(false, Ordering::Relaxed);
                return;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counter_names_follow_the_reasons() {
        for (r, n) in Reject::ALL.iter().zip(DROPPED_NAMES) {
            assert_eq!(n, format!("guard_dropped_{}", r.name()));
        }
        let c = counters();
        let names: HashSet<_> = c.iter().map(|(n, _)| *n).collect();
        assert_eq!(names.len(), c.len(), "distinct names");
    }

    #[test]
    fn endpoints_of_urls() {
        let g = Ipv4Addr::new(239, 255, 76, 67);
        assert_eq!(udpm_endpoint(Some("udpm://")), Ok(Some((g, 7667))));
        assert_eq!(
            udpm_endpoint(Some("udpm://239.255.76.68:7700?ttl=1")),
            Ok(Some((Ipv4Addr::new(239, 255, 76, 68), 7700)))
        );
        assert_eq!(
            udpm_endpoint(Some("udpm://239.255.76.67?ttl=0")),
            Ok(Some((g, 7667)))
        );
        assert_eq!(udpm_endpoint(Some("memq://")), Ok(None));
        assert_eq!(udpm_endpoint(Some("file:///tmp/x.lcmlog")), Ok(None));
        assert!(udpm_endpoint(Some("udpm://1.2.3.4:notaport")).is_err());
    }
}
