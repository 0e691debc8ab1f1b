//! `spine log plot`: numeric fields of one channel against log time, as a PNG; field
//! paths like `position[1]`, axis labels with the field's unit from its `.lcm` comment.
//! This module reads the log; the paths, units and drawing are [`spine::plot`]'s.

use std::collections::BTreeSet;

use anyhow::Context;
use spine::inspect::{type_db, unwrap_decode};
use spine::plot::{field_unit, field_value, joint_name, parse_field, write_field_figure, y_label};
use spine::selection::open_log;

use super::{damage_code, PlotArgs};

pub(super) fn run_plot(a: &PlotArgs) -> anyhow::Result<i32> {
    let db = type_db(&a.types)?;
    let paths: Vec<_> = a
        .field
        .iter()
        .map(|f| parse_field(f))
        .collect::<anyhow::Result<_>>()?;
    let mut r = open_log(&a.log)?;
    let mut series: Vec<Vec<(f64, f64)>> = vec![Vec::new(); paths.len()];
    let mut first: Option<i64> = None;
    let (mut seen, mut undecodable) = (0u64, 0u64);
    let mut type_name = String::new();
    let mut labels: Vec<String> = Vec::new();
    let mut channels = BTreeSet::new();
    while let Some(ev) = r.next_event().context("reading the log")? {
        let t0 = *first.get_or_insert(ev.utime);
        if ev.channel != a.channel {
            if !channels.contains(&ev.channel) {
                channels.insert(ev.channel);
            }
            continue;
        }
        seen += 1;
        let Ok((t, v)) = unwrap_decode(&db, &ev.data).decoded else {
            undecodable += 1;
            continue;
        };
        if labels.is_empty() {
            labels = paths
                .iter()
                .zip(&a.field)
                .map(|(p, f)| match joint_name(&v, p) {
                    Some(n) => format!("{f} ({n})"),
                    None => f.clone(),
                })
                .collect();
        }
        type_name = t;
        let x = (ev.utime - t0) as f64 * 1e-6;
        for (k, p) in paths.iter().enumerate() {
            if let Some(y) = field_value(&v, p) {
                series[k].push((x, y));
            }
        }
    }
    if seen == 0 {
        let list: Vec<&str> = channels.iter().map(String::as_str).collect();
        anyhow::bail!(
            "{}: no events on --channel {:?} (an exact name); its channels are: {}",
            a.log.display(),
            a.channel,
            if list.is_empty() {
                "none (the log has no events)".to_owned()
            } else {
                list.join(", ")
            }
        );
    }
    if seen == undecodable {
        anyhow::bail!(
            "none of the {seen} events on {:?} could be decoded (add --types FILE.lcm?)",
            a.channel
        );
    }
    for (k, s) in series.iter().enumerate() {
        if s.is_empty() {
            anyhow::bail!(
                "--field {:?} is not a numeric field of {type_name}",
                a.field[k]
            );
        }
    }
    let units: Vec<Option<String>> = paths
        .iter()
        .map(|p| field_unit(&db, &type_name, p))
        .collect();
    let points: usize = series.iter().map(Vec::len).sum();
    let labelled: Vec<(String, Vec<(f64, f64)>)> = labels.into_iter().zip(series).collect();
    let y = y_label(&a.field, &units);
    write_field_figure(&a.out, &a.channel, &type_name, &labelled, &y)?;
    spine::outln!(
        "{points} points of {} field(s) from {seen} events written to {}",
        a.field.len(),
        a.out.display()
    )?;
    Ok(damage_code("plot", &a.log, &r))
}
