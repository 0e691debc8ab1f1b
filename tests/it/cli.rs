//! The command line as a new user meets it (issue 15): every subcommand's help has
//! examples, the examples in help and README.md parse, every repository path named in
//! help or README.md exists, and no hostile value on any option or argument makes
//! `spine` panic. The command tree is read from the binary's own `--help` output, so
//! new subcommands, options and arguments are covered without editing this file.

use crate::common;

use std::collections::{BTreeSet, VecDeque};
use std::ffi::{OsStr, OsString};
use std::os::unix::ffi::OsStrExt;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use common::spine_bin;

/// One option of a subcommand, as its help lists it.
#[derive(Clone, Debug)]
struct Opt {
    long: String,
    short: Option<char>,
    takes_value: bool,
    /// `<V>...`: takes several values per occurrence.
    multi: bool,
    /// The help says what it is (text after the option's name).
    described: bool,
}

/// One positional argument, as its help lists it.
#[derive(Clone, Debug)]
struct Positional {
    /// The name shown, e.g. `<LOG>`.
    shown: String,
    described: bool,
}

/// A (sub)command: its path from the root and what its help says.
#[derive(Clone, Debug)]
struct Node {
    path: Vec<String>,
    short_help: String,
    long_help: String,
    subcommands: Vec<String>,
    options: Vec<Opt>,
    positionals: Vec<Positional>,
}

impl Node {
    fn name(&self) -> String {
        std::iter::once("spine".to_owned())
            .chain(self.path.iter().cloned())
            .collect::<Vec<_>>()
            .join(" ")
    }
    fn option(&self, long: &str) -> Option<&Opt> {
        self.options.iter().find(|o| o.long == long)
    }
    fn short(&self, c: char) -> Option<&Opt> {
        self.options.iter().find(|o| o.short == Some(c))
    }
}

fn help_text(path: &[String], flag: &str) -> String {
    let out = Command::new(spine_bin())
        .args(path)
        .arg(flag)
        .output()
        .expect("run spine --help");
    assert!(
        out.status.success(),
        "spine {} {flag} failed: {}",
        path.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("help is UTF-8")
}

/// The indented lines of the section whose heading starts with `heading` (e.g.
/// "Options:", "Examples"), up to the next unindented line.
fn section<'a>(text: &'a str, heading: &str) -> Vec<&'a str> {
    let mut lines = text.lines();
    let mut out = Vec::new();
    for l in lines.by_ref() {
        if l.starts_with(heading) {
            break;
        }
    }
    for l in lines {
        if !l.is_empty() && !l.starts_with(' ') {
            break;
        }
        out.push(l);
    }
    out
}

fn indent(l: &str) -> usize {
    l.len() - l.trim_start().len()
}

/// Whether a one-line `-h` entry has a description after its name (two spaces apart).
fn described(line: &str) -> bool {
    line.trim()
        .split_once("  ")
        .is_some_and(|(_, d)| !d.trim().is_empty())
}

fn parse_node(path: Vec<String>) -> Node {
    let short_help = help_text(&path, "-h");
    let long_help = help_text(&path, "--help");
    let subcommands = section(&short_help, "Commands:")
        .iter()
        .filter(|l| indent(l) == 2)
        .filter_map(|l| l.split_whitespace().next())
        .filter(|n| *n != "help")
        .map(str::to_owned)
        .collect();
    let mut options = Vec::new();
    for l in section(&short_help, "Options:") {
        // option lines are indented 2 ("-o, --out") or 6 ("--robot"); deeper lines are
        // wrapped descriptions
        if indent(l) > 6 {
            continue;
        }
        let mut t = l.trim_start();
        let mut short = None;
        if let Some(rest) = t.strip_prefix('-').filter(|r| !r.starts_with('-')) {
            short = rest.chars().next();
            t = rest
                .get(1..)
                .unwrap_or("")
                .trim_start_matches(',')
                .trim_start();
        }
        let Some(rest) = t.strip_prefix("--") else {
            continue;
        };
        let long: String = rest
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '-')
            .collect();
        let after = &rest[long.len()..];
        let takes_value = after.starts_with(" <") || after.starts_with("=<");
        let multi = takes_value
            && after
                .split_whitespace()
                .next()
                .is_some_and(|v| v.ends_with("..."));
        if long == "help" || long == "version" {
            continue;
        }
        options.push(Opt {
            long,
            short,
            takes_value,
            multi,
            described: described(l),
        });
    }
    let positionals = section(&short_help, "Arguments:")
        .iter()
        .filter(|l| indent(l) == 2)
        .filter_map(|l| {
            l.split_whitespace().next().map(|w| Positional {
                shown: w.trim_end_matches("...").to_owned(),
                described: described(l),
            })
        })
        .collect();
    Node {
        path,
        short_help,
        long_help,
        subcommands,
        options,
        positionals,
    }
}

/// Every command of the tree, root first, read from `--help` (cached).
fn tree() -> &'static [Node] {
    static TREE: OnceLock<Vec<Node>> = OnceLock::new();
    TREE.get_or_init(|| {
        let mut out = Vec::new();
        let mut todo = VecDeque::from([Vec::<String>::new()]);
        while let Some(path) = todo.pop_front() {
            let node = parse_node(path);
            for s in &node.subcommands {
                let mut p = node.path.clone();
                p.push(s.clone());
                todo.push_back(p);
            }
            out.push(node);
        }
        assert!(out.len() > 20, "the tree has only {} commands", out.len());
        out
    })
}

/// Splits one shell command line into words: quotes and backslashes as the shell
/// reads them; stops at an unquoted comment, `&`, `|`, `;` or redirection, and at a
/// run of two spaces (help examples put their description after one).
fn shell_words(line: &str) -> Vec<String> {
    let mut words = Vec::new();
    let mut cur = String::new();
    let mut in_word = false;
    let mut chars = line.trim().chars().peekable();
    let mut quote: Option<char> = None;
    while let Some(c) = chars.next() {
        match quote {
            Some(q) if c == q => quote = None,
            Some('"') if c == '\\' => {
                if let Some(n) = chars.next() {
                    cur.push(n);
                }
            }
            Some(_) => cur.push(c),
            None => match c {
                '\'' | '"' => {
                    quote = Some(c);
                    in_word = true;
                }
                '\\' => {
                    if let Some(n) = chars.next() {
                        cur.push(n);
                        in_word = true;
                    }
                }
                ' ' | '\t' => {
                    if in_word {
                        words.push(std::mem::take(&mut cur));
                        in_word = false;
                    }
                    if chars.peek() == Some(&' ') {
                        break;
                    }
                }
                '#' if !in_word => break,
                '&' | '|' | ';' | '>' | '<' => break,
                _ => {
                    cur.push(c);
                    in_word = true;
                }
            },
        }
    }
    if in_word {
        words.push(cur);
    }
    words
}

/// The `spine …` command lines among `lines` (continuations joined, leading
/// `VAR=value` assignments dropped), as words.
fn spine_commands<'a>(lines: impl IntoIterator<Item = &'a str>) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let mut joined = String::new();
    for l in lines {
        let t = l.trim();
        if let Some(head) = t.strip_suffix('\\') {
            joined.push_str(head.trim_end());
            joined.push(' ');
            continue;
        }
        joined.push_str(t);
        let words: Vec<String> = shell_words(&joined)
            .into_iter()
            .skip_while(|w| {
                w.split_once('=').is_some_and(|(k, _)| {
                    !k.is_empty()
                        && k.chars()
                            .all(|c| c.is_ascii_uppercase() || c.is_ascii_digit() || c == '_')
                })
            })
            .collect();
        joined.clear();
        if words.first().is_some_and(|w| w == "spine") {
            out.push(words);
        }
    }
    out
}

/// The example command lines of a help text (every section headed "Examples…").
fn help_examples(help: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    let mut rest = help;
    while let Some(at) = rest.find("\nExamples") {
        rest = &rest[at + 1..];
        out.extend(spine_commands(section(rest, "Examples")));
        rest = &rest[1..];
    }
    out
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The top-level entries of the repository: what is there, less hidden entries and
/// what .gitignore keeps out at the top (`/target`, `/runs`, `/out`: a checkout's
/// build and run output).
fn repo_entries() -> BTreeSet<String> {
    let ignored: BTreeSet<String> = std::fs::read_to_string(repo().join(".gitignore"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| l.trim().strip_prefix('/'))
        .map(|l| l.trim_end_matches('/').to_owned())
        .chain(["target".to_owned()])
        .collect();
    std::fs::read_dir(repo())
        .expect("read the repository root")
        .filter_map(Result::ok)
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| !n.starts_with('.') && !ignored.contains(n))
        .collect()
}

fn readme() -> String {
    std::fs::read_to_string(repo().join("README.md")).expect("README.md")
}

/// The command lines inside README.md's code blocks.
fn readme_commands() -> Vec<Vec<String>> {
    let text = readme();
    let mut in_code = false;
    let mut lines = Vec::new();
    for l in text.lines() {
        if l.trim_start().starts_with("```") {
            in_code = !in_code;
            continue;
        }
        if in_code {
            lines.push(l);
        }
    }
    spine_commands(lines)
}

#[test]
fn every_subcommand_has_examples_in_its_help() {
    let mut missing = Vec::new();
    for node in tree() {
        let prefix: Vec<String> = std::iter::once("spine".to_owned())
            .chain(node.path.iter().cloned())
            .collect();
        for (flag, text) in [("-h", &node.short_help), ("--help", &node.long_help)] {
            let own = help_examples(text)
                .into_iter()
                .filter(|w| w.starts_with(&prefix) && w.len() > 1)
                .count();
            if own == 0 {
                missing.push(format!("{} {flag}", node.name()));
            }
        }
    }
    assert!(
        missing.is_empty(),
        "no `Examples:` section with an example of the command itself in: {missing:#?}"
    );
}

#[test]
fn every_option_and_argument_is_described() {
    let mut bare = Vec::new();
    for node in tree() {
        for o in node.options.iter().filter(|o| !o.described) {
            bare.push(format!("{} --{}", node.name(), o.long));
        }
        for p in node.positionals.iter().filter(|p| !p.described) {
            bare.push(format!("{} {}", node.name(), p.shown));
        }
    }
    let options: usize = tree().iter().map(|n| n.options.len()).sum();
    assert!(options > 200, "only {options} options seen");
    assert!(
        bare.is_empty(),
        "options and arguments without a description: {bare:#?}"
    );
}

#[test]
fn every_example_in_help_and_readme_parses() {
    let mut seen = BTreeSet::new();
    let mut bad = Vec::new();
    let mut from_help = 0;
    for node in tree() {
        for w in help_examples(&node.short_help)
            .into_iter()
            .chain(help_examples(&node.long_help))
        {
            from_help += 1;
            seen.insert(w);
        }
    }
    let from_readme = readme_commands();
    assert!(from_readme.len() > 20, "README commands: {from_readme:?}");
    seen.extend(from_readme);
    for w in &seen {
        // with --help at the end clap checks every option name and value given, then
        // prints the help instead of running the command
        let out = Command::new(spine_bin())
            .args(&w[1..])
            .arg("--help")
            .output()
            .expect("run spine");
        if !out.status.success() {
            bad.push(format!(
                "{}: {}",
                w.join(" "),
                String::from_utf8_lossy(&out.stderr).trim()
            ));
        }
    }
    assert!(from_help > 60, "only {from_help} examples in help");
    assert!(bad.is_empty(), "examples that do not parse: {bad:#?}");
}

/// Options after which a path is where something will be written, so need not exist.
const OUTPUT_FLAGS: &[&str] = &[
    "-o",
    "--out",
    "--output",
    "--run-dir",
    "--run-folder",
    "--log-dir",
    "--link",
];

fn wildcard(pattern: &str, name: &str) -> bool {
    match pattern.split_once('*') {
        None => pattern == name,
        Some((head, tail)) => {
            let Some(rest) = name.strip_prefix(head) else {
                return false;
            };
            (0..=rest.len())
                .filter(|&i| rest.is_char_boundary(i))
                .any(|i| wildcard(tail, &rest[i..]))
        }
    }
}

/// The paths under `root` that `pattern` (components with `*`) names.
fn glob(root: &Path, pattern: &str) -> Vec<PathBuf> {
    let mut found = vec![root.to_path_buf()];
    for comp in pattern.split('/').filter(|c| !c.is_empty()) {
        let mut next = Vec::new();
        for dir in &found {
            if comp.contains('*') {
                let Ok(rd) = std::fs::read_dir(dir) else {
                    continue;
                };
                let mut names: Vec<PathBuf> = rd
                    .filter_map(Result::ok)
                    .filter(|e| wildcard(comp, &e.file_name().to_string_lossy()))
                    .map(|e| dir.join(e.file_name()))
                    .collect();
                names.sort();
                next.extend(names);
            } else if dir.join(comp).exists() {
                next.push(dir.join(comp));
            }
        }
        found = next;
    }
    found
}

/// The repository paths a text names: words whose first component is a top-level entry
/// of the repository (`config/…`, `launch/…`, `docs/…`) or that name a top-level
/// `*.md`, with `<placeholders>` read as wildcards; output paths are left out.
fn named_repo_paths(text: &str) -> Vec<String> {
    let top = repo_entries();
    let mut out = Vec::new();
    for line in text.lines() {
        let words: Vec<&str> = line.split_whitespace().collect();
        for (i, raw) in words.iter().enumerate() {
            if i > 0 && OUTPUT_FLAGS.contains(&words[i - 1]) {
                continue;
            }
            let value = raw.rsplit_once('=').map_or(*raw, |(_, v)| v);
            for part in value.split(',') {
                let p = part.trim_matches(|c: char| "`'\"()[],;:.".contains(c));
                let first = p.split('/').next().unwrap_or("");
                // top-level documents are named in capitals (SECURITY.md, BENCHMARKS.md)
                let top_doc = p.strip_suffix(".md").is_some_and(|stem| {
                    !stem.is_empty() && stem.chars().all(|c| c.is_ascii_uppercase() || c == '_')
                });
                let is_repo_path = (p.contains('/') && top.contains(first)) || top_doc;
                if is_repo_path {
                    out.push(p.to_owned());
                }
            }
        }
    }
    out
}

#[test]
fn every_repository_path_in_help_and_readme_exists() {
    let mut texts = vec![("README.md".to_owned(), readme())];
    for node in tree() {
        texts.push((format!("{} -h", node.name()), node.short_help.clone()));
        texts.push((format!("{} --help", node.name()), node.long_help.clone()));
    }
    let mut checked = BTreeSet::new();
    let mut missing = Vec::new();
    for (what, text) in &texts {
        for p in named_repo_paths(text) {
            let mut pattern = String::new();
            let mut in_placeholder = false;
            for c in p.chars() {
                match c {
                    '<' => in_placeholder = true,
                    '>' if in_placeholder => {
                        in_placeholder = false;
                        pattern.push('*');
                    }
                    _ if in_placeholder => {}
                    _ => pattern.push(c),
                }
            }
            if glob(&repo(), &pattern).is_empty() {
                missing.push(format!("{what}: {p}"));
            }
            checked.insert(p);
        }
    }
    // the check itself must see the paths it is about
    for p in [
        "launch/balancer.toml",
        "config/auth/policy.toml",
        "SECURITY.md",
    ] {
        assert!(checked.contains(p), "{p} not seen; saw {checked:?}");
    }
    assert!(
        named_repo_paths("spine launch launch/arm3-u4.toml; see docs/nope.md")
            .iter()
            .all(|p| glob(&repo(), p).is_empty()),
        "the checker must catch missing files"
    );
    assert!(missing.is_empty(), "named but missing: {missing:#?}");
}

// ---------------------------------------------------------------------------------------
// Hostile values

/// A word of a command line: an option (with its value) or a positional.
#[derive(Clone, Debug)]
enum Item {
    Opt(String, Option<OsString>),
    Pos(OsString),
}

/// Splits an example's words (after `spine <path>`) into options and positionals, by
/// what the help says each option takes.
fn items(node: &Node, words: &[String]) -> Vec<Item> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < words.len() {
        let w = &words[i];
        i += 1;
        let opt = if let Some(long) = w.strip_prefix("--") {
            let (name, inline) = match long.split_once('=') {
                Some((n, v)) => (n, Some(v.to_owned())),
                None => (long, None),
            };
            node.option(name).map(|o| (o.clone(), inline))
        } else if let Some(c) = w.strip_prefix('-').and_then(|s| s.chars().next()) {
            node.short(c).map(|o| (o.clone(), None))
        } else {
            None
        };
        match opt {
            Some((o, inline)) if o.takes_value => {
                let v = match inline {
                    Some(v) => v,
                    None => {
                        i += 1;
                        words.get(i - 1).cloned().unwrap_or_default()
                    }
                };
                out.push(Item::Opt(o.long.clone(), Some(v.into())));
                while o.multi && i < words.len() && !words[i].starts_with('-') {
                    out.push(Item::Opt(o.long.clone(), Some(words[i].clone().into())));
                    i += 1;
                }
            }
            Some((o, _)) => out.push(Item::Opt(o.long.clone(), None)),
            None => out.push(Item::Pos(w.into())),
        }
    }
    out
}

/// Keeps a run inside `scratch`: absolute paths move under it (parents created), and
/// `*` patterns are expanded against it, as a shell would.
fn hermetic(value: &str, scratch: &Path) -> Vec<OsString> {
    if value.contains('*') {
        let found = glob(scratch, value);
        if !found.is_empty() {
            return found
                .into_iter()
                .map(|p| {
                    p.strip_prefix(scratch)
                        .map(|r| r.as_os_str().to_owned())
                        .unwrap_or_else(|_| p.into_os_string())
                })
                .collect();
        }
    }
    let parts: Vec<String> = value
        .split(',')
        .map(|p| match p.strip_prefix('/') {
            Some(rel) if !rel.is_empty() => {
                let moved = scratch.join(rel);
                if let Some(parent) = moved.parent() {
                    std::fs::create_dir_all(parent).expect("scratch parent");
                }
                moved.to_string_lossy().into_owned()
            }
            _ => p.to_owned(),
        })
        .collect();
    vec![parts.join(",").into()]
}

fn render(items: &[Item]) -> Vec<OsString> {
    let mut out = Vec::new();
    for it in items {
        match it {
            Item::Opt(name, Some(v)) => {
                let mut a = OsString::from(format!("--{name}="));
                a.push(v);
                out.push(a);
            }
            Item::Opt(name, None) => out.push(format!("--{name}").into()),
            Item::Pos(v) => out.push(v.clone()),
        }
    }
    out
}

/// What is put in place: an option given the value, or the n-th positional.
#[derive(Clone, Debug)]
enum Target {
    Opt(String),
    Pos(usize),
}

/// The base line of a leaf (its first example, kept hermetic and short) with `target`
/// set to `value`. Options are given as `--name value` (two words), the form where a
/// negative number used to be taken for a flag.
fn with_value(node: &Node, base: &[Item], target: &Target, value: &OsStr) -> Vec<OsString> {
    let mut its: Vec<Item> = base
        .iter()
        .filter(|it| !matches!((it, target), (Item::Opt(n, _), Target::Opt(t)) if n == t))
        .cloned()
        .collect();
    // runs that get past parsing stop by themselves when they can
    if node.option("duration-s").is_some() && !matches!(target, Target::Opt(t) if t == "duration-s")
    {
        its.retain(|it| !matches!(it, Item::Opt(n, _) if n == "duration-s"));
        its.push(Item::Opt("duration-s".into(), Some("0.5".into())));
    }
    match target {
        Target::Opt(name) => {
            let mut args = render(&its);
            args.push(format!("--{name}").into());
            args.push(value.to_owned());
            args
        }
        Target::Pos(n) => {
            let mut k = 0;
            let mut replaced = false;
            for it in &mut its {
                if let Item::Pos(v) = it {
                    if k == *n {
                        *v = value.to_owned();
                        replaced = true;
                    }
                    k += 1;
                }
            }
            let mut args = render(&its);
            if !replaced {
                args.push(value.to_owned());
            }
            args
        }
    }
}

/// Values no option should panic on. Options whose values are free text (names, paths,
/// regexes) get the last two only.
fn hostile_values() -> Vec<OsString> {
    let mut v: Vec<OsString> = [
        "-5",
        "-1",
        "-1e-3",
        "-inf",
        "0",
        "-0",
        "nan",
        "inf",
        "1e300",
        "-1e300",
        "1e-300",
        "18446744073709551616",
        ",",
        "1,,2",
    ]
    .iter()
    .map(OsString::from)
    .collect();
    v.push(OsString::new());
    v.push(non_utf8());
    v
}

fn non_utf8() -> OsString {
    OsStr::from_bytes(b"bad-\xff\xfe-path").to_owned()
}

/// One run of the binary and how it ended.
struct Outcome {
    args: Vec<OsString>,
    code: Option<i32>,
    killed: bool,
    output: String,
}

/// Runs `spine args` in `cwd` in its own process group; kills the group after `limit`.
fn run_bounded(args: &[OsString], cwd: &Path, out_file: &Path, limit: Duration) -> Outcome {
    let out = std::fs::File::create(out_file).expect("output file");
    let err = out.try_clone().expect("clone output file");
    let mut child = Command::new(spine_bin())
        .args(args)
        .current_dir(cwd)
        .env("LCM_DEFAULT_URL", "memq://")
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err)
        .process_group(0)
        .spawn()
        .expect("spawn spine");
    let t0 = Instant::now();
    let mut killed = false;
    let status = loop {
        if let Some(st) = child.try_wait().expect("wait") {
            break st;
        }
        if t0.elapsed() > limit {
            killed = true;
            let _ = Command::new("kill")
                .args(["-KILL", "--", &format!("-{}", child.id())])
                .status();
            break child.wait().expect("wait after kill");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let bytes = std::fs::read(out_file).unwrap_or_default();
    Outcome {
        args: args.to_vec(),
        code: status.code(),
        killed,
        output: String::from_utf8_lossy(&bytes).into_owned(),
    }
}

/// A small real log (arm2 states, setpoints and commands over 0.2 s) for examples that
/// read `run.lcmlog`.
fn write_fixture_log(path: &Path) {
    use spine::msg::{joint_state_t, motor_command_t, setpoint_t, Message};
    let mut w = spine::eventlog::LogWriter::create(path).expect("create log");
    let t0 = 1_700_000_000_000_000i64;
    for k in 0..200i64 {
        let t = t0 + k * 1000;
        let x = k as f64 * 1e-3;
        let js = joint_state_t {
            utime: t,
            seq: k,
            session_id: 7,
            num_joints: 2,
            names: vec!["q1".into(), "q2".into()],
            position: vec![x, -x],
            velocity: vec![1.0, -1.0],
            acceleration: vec![0.0, 0.0],
            effort: vec![0.0, 0.0],
            status: vec![0, 0],
            ..Default::default()
        };
        w.write_event(t, "ARM2/JOINT_STATE", &js.encode().expect("state"))
            .expect("write");
        let sp = setpoint_t {
            utime: t,
            seq: k,
            t_s: x,
            num_joints: 2,
            names: vec!["q1".into(), "q2".into()],
            q: vec![x, x],
            qd: vec![1.0, 1.0],
            qdd: vec![0.0, 0.0],
            ..Default::default()
        };
        w.write_event(t + 10, "ARM2/SETPOINT", &sp.encode().expect("setpoint"))
            .expect("write");
        let mc = motor_command_t {
            utime: t + 200,
            seq: k,
            session_id: 7,
            state_seq: k,
            mode: 1,
            num_joints: 2,
            value: vec![0.1, -0.1],
            ..Default::default()
        };
        w.write_event(t + 200, "ARM2/MOTOR_COMMAND", &mc.encode().expect("cmd"))
            .expect("write");
    }
    w.flush().expect("flush");
}

/// A command-line error: exit code 1 (as every error; 2 is a damaged log or a diverged
/// replay) with clap's pointer to the help.
fn is_usage_error(o: &Outcome) -> bool {
    o.code == Some(1) && o.output.contains("For more information, try '--help'")
}

fn show(args: &[OsString]) -> String {
    args.iter()
        .map(|a| format!("{:?}", a.to_string_lossy()))
        .collect::<Vec<_>>()
        .join(" ")
}

/// One run of [`no_hostile_value_makes_any_subcommand_panic`]: the leaf (its index),
/// the arguments, whether the value is typed, and whether it is an option's value rather
/// than a positional.
type Job = (usize, Vec<OsString>, bool, bool);

/// Each leaf's base line (its first example, kept hermetic: `dir` for anything it
/// writes), and every (leaf, target) a value can be put in.
fn bases_and_probes(leaves: &[&Node], dir: &Path) -> (Vec<Vec<Item>>, Vec<(usize, Target)>) {
    let mut bases = Vec::new();
    let mut probes = Vec::new();
    for (li, node) in leaves.iter().enumerate() {
        let prefix: Vec<String> = std::iter::once("spine".to_owned())
            .chain(node.path.iter().cloned())
            .collect();
        let example = help_examples(&node.short_help)
            .into_iter()
            .find(|w| w.starts_with(&prefix))
            .unwrap_or_else(|| panic!("{} has no example to start from", node.name()));
        let base: Vec<Item> = items(node, &example[prefix.len()..])
            .into_iter()
            .flat_map(|it| match it {
                Item::Opt(n, Some(v)) => hermetic(&v.to_string_lossy(), dir)
                    .into_iter()
                    .map(|v| Item::Opt(n.clone(), Some(v)))
                    .collect::<Vec<_>>(),
                Item::Pos(v) => hermetic(&v.to_string_lossy(), dir)
                    .into_iter()
                    .map(Item::Pos)
                    .collect(),
                other => vec![other],
            })
            .collect();
        let mut targets: Vec<Target> = node
            .options
            .iter()
            .filter(|o| o.takes_value)
            .map(|o| Target::Opt(o.long.clone()))
            .collect();
        targets.extend((0..node.positionals.len()).map(Target::Pos));
        for t in targets {
            probes.push((li, t));
        }
        bases.push(base);
    }
    (bases, probes)
}

/// Which targets take typed values (numbers, choices): they refuse a word that is no
/// number and no choice, while names and paths take it.
fn typed_targets(
    leaves: &[&Node],
    bases: &[Vec<Item>],
    probes: &[(usize, Target)],
    dir: &Path,
) -> Vec<bool> {
    let mut typed_targets = Vec::new();
    for (li, t) in probes {
        let node = leaves[*li];
        let mut args: Vec<OsString> = node.path.iter().map(OsString::from).collect();
        args.extend(with_value(node, &bases[*li], t, OsStr::new("x@probe")));
        args.push("--help".into());
        let out = Command::new(spine_bin())
            .args(&args)
            .current_dir(dir)
            .output()
            .expect("probe");
        typed_targets.push(!out.status.success());
    }
    typed_targets
}

/// Runs every job on 8 worker threads in `dir` (output of job k in `outs/k.txt`), each
/// stopped after 5 s: (leaf, typed, is an option's value, outcome) per job.
fn run_jobs(jobs: Vec<Job>, dir: &Path, outs: &Path) -> Vec<(usize, bool, bool, Outcome)> {
    let queue = Arc::new(Mutex::new(jobs.into_iter().enumerate().collect::<Vec<_>>()));
    let results = Arc::new(Mutex::new(Vec::new()));
    let workers: Vec<_> = (0..8)
        .map(|_| {
            let queue = Arc::clone(&queue);
            let results = Arc::clone(&results);
            let dir = dir.to_path_buf();
            let outs = outs.to_path_buf();
            std::thread::spawn(move || loop {
                let Some((k, (li, args, typed, is_opt))) = queue.lock().expect("queue").pop()
                else {
                    break;
                };
                let o = run_bounded(
                    &args,
                    &dir,
                    &outs.join(format!("{k}.txt")),
                    Duration::from_secs(5),
                );
                results
                    .lock()
                    .expect("results")
                    .push((li, typed, is_opt, o));
            })
        })
        .collect();
    for w in workers {
        w.join().expect("worker");
    }
    let mut done = results.lock().expect("results");
    std::mem::take(&mut *done)
}

/// Checks one run of a hostile value into `failures`; returns whether the parser refused
/// it (a usage error).
fn check_outcome(
    node: &Node,
    typed: bool,
    is_opt: bool,
    o: &Outcome,
    failures: &mut Vec<String>,
) -> bool {
    let last = o.args.last().cloned().unwrap_or_default();
    let crashed = o.code.is_none() && !o.killed;
    if o.code == Some(101) || o.output.contains("panicked at") || crashed {
        failures.push(format!(
            "PANIC or crash ({:?}): spine {}\n{}",
            o.code,
            show(&o.args),
            o.output
        ));
        return false;
    }
    // an option's negative value is its value (a positional's may still be a flag)
    let taken_for_flag = o.output.contains("unexpected argument '-");
    if is_opt && taken_for_flag {
        failures.push(format!(
            "negative value taken for a flag: spine {}\n{}",
            show(&o.args),
            o.output
        ));
    }
    if o.code == Some(2) && o.output.contains("For more information, try '--help'") {
        failures.push(format!(
            "a command-line error must exit 1, not 2 (damaged log, diverged replay): \
             spine {}\n{}",
            show(&o.args),
            o.output
        ));
    }
    if !is_usage_error(o) {
        return false;
    }
    // a refused typed value is explained: the option and what it allows
    let utf8 = last.to_str().is_some();
    if typed && utf8 && !taken_for_flag {
        let names_it = node.options.iter().any(|op| {
            o.output.contains(&format!("'--{} <", op.long))
                || o.output.contains(&format!("'--{}'", op.long))
        }) || node.positionals.iter().any(|p| o.output.contains(&p.shown));
        let says_range = o.output.contains("must be")
            || o.output.contains("possible values")
            || o.output.contains("cannot be used with");
        if !(names_it && says_range) {
            failures.push(format!(
                "refused without naming the option and its range: spine {}\n{}",
                show(&o.args),
                o.output
            ));
        }
    }
    true
}

#[test]
fn no_hostile_value_makes_any_subcommand_panic() {
    if !common::netns::reexec_in_private_netns(
        module_path!(),
        "no_hostile_value_makes_any_subcommand_panic",
    ) {
        return;
    }
    let started = Instant::now();
    let scratch = tempfile::tempdir().expect("scratch dir");
    let dir = scratch.path();
    // runs start in a folder that links to the repository's files, so examples'
    // relative paths work, and anything a run writes (run folders, logs) lands here
    for name in repo_entries() {
        std::os::unix::fs::symlink(repo().join(&name), dir.join(&name)).expect("link");
    }
    write_fixture_log(&dir.join("run.lcmlog"));
    let outs = dir.join("out");
    std::fs::create_dir(&outs).expect("output folder");

    // every leaf command, with its first example as the base line
    let leaves: Vec<&Node> = tree().iter().filter(|n| n.subcommands.is_empty()).collect();
    let (bases, probes) = bases_and_probes(&leaves, dir);
    let typed_targets = typed_targets(&leaves, &bases, &probes, dir);
    let values = hostile_values();
    let mut jobs: Vec<Job> = Vec::new();
    for ((li, t), typed) in probes.iter().zip(&typed_targets) {
        let node = leaves[*li];
        let vals: &[OsString] = if *typed {
            &values
        } else {
            &values[values.len() - 2..]
        };
        for v in vals {
            let mut args: Vec<OsString> = node.path.iter().map(OsString::from).collect();
            args.extend(with_value(node, &bases[*li], t, v));
            jobs.push((*li, args, *typed, matches!(t, Target::Opt(_))));
        }
    }
    let n_typed = typed_targets.iter().filter(|t| **t).count();
    assert!(n_typed > 60, "only {n_typed} typed options found");

    let total = jobs.len();
    let results = run_jobs(jobs, dir, &outs);
    let mut failures = Vec::new();
    let (mut refused, mut killed) = (0, 0);
    for (li, typed, is_opt, o) in &results {
        let crashed = o.code.is_none() && !o.killed;
        let panicked = o.code == Some(101) || o.output.contains("panicked at") || crashed;
        refused += usize::from(check_outcome(
            leaves[*li],
            *typed,
            *is_opt,
            o,
            &mut failures,
        ));
        if !panicked {
            killed += usize::from(o.killed);
        }
    }
    let wall = started.elapsed();
    eprintln!(
        "hostile values: {total} runs over {} leaf commands in {:.1} s: {refused} refused \
         by the parser, {} ran ({killed} stopped by the test after 5 s)",
        leaves.len(),
        wall.as_secs_f64(),
        total - refused
    );
    assert_eq!(results.len(), total);
    assert!(
        failures.is_empty(),
        "{} of {total} runs failed:\n{}",
        failures.len(),
        failures
            .iter()
            .take(40)
            .cloned()
            .collect::<Vec<_>>()
            .join("\n---\n")
    );
}

#[test]
fn launch_files_cannot_hold_delays_that_would_panic() {
    let dir = tempfile::tempdir().expect("temp dir");
    let file = |stop: &str, delay: &str| {
        let p = dir.path().join("t.toml");
        std::fs::write(
            &p,
            format!(
                "name = \"t\"\nstop_timeout_s = {stop}\n\n[[process]]\nname = \"a\"\n\
                 args = [\"lqr\", \"--model\", \"balancer-paper\"]\nstart_delay_s = {delay}\n"
            ),
        )
        .expect("write launch file");
        spine::node::launch::LaunchFile::load(&p)
    };
    let f = file("0.5", "0.2").expect("a good file loads");
    assert_eq!((f.stop_timeout_s, f.processes[0].start_delay_s), (0.5, 0.2));
    for (stop, delay, field) in [
        ("0.5", "nan", "start_delay_s"),
        ("0.5", "1e300", "start_delay_s"),
        ("0.5", "-1.0", "start_delay_s"),
        ("nan", "0.2", "stop_timeout_s"),
        ("inf", "0.2", "stop_timeout_s"),
    ] {
        let e = format!("{:#}", file(stop, delay).expect_err(field));
        assert!(e.contains(field) && e.contains("must be"), "{e}");
    }
}

#[test]
fn help_lines_are_read_as_clap_writes_them() {
    assert!(!described("      --robot <ROBOT>"));
    assert!(!described("  <LAW>"));
    assert!(described("      --robot <ROBOT>  Which robot"));
    assert!(described("  -o, --out <FILE>  Output file"));
    assert!(wildcard("*-serial.toml", "balancer-serial.toml"));
    assert!(!wildcard("*-serial.toml", "balancer-linux.toml"));
    assert!(glob(&repo(), "launch/*.toml")
        .iter()
        .any(|p| p.ends_with("launch/balancer.toml")));
    assert!(glob(&repo(), "launch/arm3-u4.toml").is_empty());
}

#[test]
fn shell_words_read_examples_as_the_shell_does() {
    assert_eq!(
        shell_words("spine log plot run.lcmlog --field 'position[1]' -o q.png   the tilt"),
        [
            "spine",
            "log",
            "plot",
            "run.lcmlog",
            "--field",
            "position[1]",
            "-o",
            "q.png"
        ]
    );
    assert_eq!(
        shell_words("spine estop assert --reason \"hand on it\" &"),
        ["spine", "estop", "assert", "--reason", "hand on it"]
    );
    assert_eq!(
        shell_words("spine logger --out run.lcmlog # comment"),
        ["spine", "logger", "--out", "run.lcmlog"]
    );
    let cmds = spine_commands([
        "X_URL='udpm://a?ttl=1' spine deputy --host a \\",
        "    --log-dir /var/log/spine",
        "for r in a b; do spine keys generate; done",
    ]);
    assert_eq!(
        cmds,
        [vec![
            "spine",
            "deputy",
            "--host",
            "a",
            "--log-dir",
            "/var/log/spine"
        ]]
    );
}

/// Long commands say each step on stderr (issue 15 scope 6), so that with stdout
/// redirected they never look hung; stdout keeps only their results.
#[test]
fn long_commands_say_their_steps_on_stderr() {
    let out = Command::new(spine_bin())
        .args(["bench", "laws", "--reps", "1", "--law-iters", "10"])
        .env_remove("SPINE_PROGRESS_STEP")
        .stdin(Stdio::null())
        .output()
        .expect("run spine bench laws");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    // not a terminal here: the plain line, without the elapsed time
    assert!(err.lines().any(|l| l == "bench: laws (1/1)"), "{err}");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.lines().count() > 1, "{stdout}");
    for line in stdout.lines() {
        serde_json::from_str::<serde_json::Value>(line)
            .unwrap_or_else(|e| panic!("stdout line is not JSON ({e}): {line}"));
    }

    let dir = tempfile::tempdir().expect("tempdir");
    let out = Command::new(spine_bin())
        .args(["experiment", "seed000", "--out"])
        .arg(dir.path())
        .env_remove("SPINE_PROGRESS_STEP")
        .stdin(Stdio::null())
        .output()
        .expect("run spine experiment");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.lines().any(|l| l == "experiment: seed000 (1/1)"),
        "{err}"
    );
    assert!(err.contains("experiment: seed000: U1\n"), "{err}");
    assert!(err.contains("experiment: done, 1 step in "), "{err}");
}
