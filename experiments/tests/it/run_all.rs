//! `spine_experiments::run("all")` writes every experiment's CSV, PNG and summary, with progress.
#[test]
fn run_all_writes_outputs() {
    let dir = std::env::temp_dir().join(format!("spine-exp-{}", std::process::id()));
    let mut msgs = Vec::new();
    let s =
        spine_experiments::run("all", &dir, &mut |m: &str| msgs.push(m.to_string())).expect("run");
    assert!(msgs.len() >= 10, "{} progress messages", msgs.len());
    for name in spine_experiments::NAMES {
        assert!(dir.join(name).join("summary.md").exists(), "{name}");
    }
    assert!(dir.join("summary.md").exists());
    let pngs = s
        .files
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .count();
    let csvs = s
        .files
        .iter()
        .filter(|p| p.extension().is_some_and(|e| e == "csv"))
        .count();
    assert!(pngs >= 10 && csvs >= 15, "{pngs} png, {csvs} csv");
    for p in &s.files {
        assert!(
            std::fs::metadata(p).map(|m| m.len() > 0).unwrap_or(false),
            "{}",
            p.display()
        );
    }
    assert!(s.metric("seed001.derived, tuned Q.max_tilt_deg").unwrap() >= 28.66);
    assert!(spine_experiments::run("nope", &dir, &mut |_: &str| {}).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}
