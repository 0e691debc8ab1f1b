//! `spine log plot`: numeric fields of one channel against log time, as a PNG; field
//! paths like `position[1]`, axis labels with the field's unit from its `.lcm` comment.

use anyhow::Context;
use spine_lcmgen::dynamic::Value;
use spine_lcmgen::TypeDb;

use std::collections::BTreeSet;

use spine::inspect::{type_db, unwrap_decode};

use super::{damage_code, open, PlotArgs};

/// A parsed field path: member names, each with indices.
pub(super) fn parse_field(s: &str) -> anyhow::Result<Vec<(String, Vec<usize>)>> {
    let mut out = Vec::new();
    for part in s.split('.') {
        let (name, mut rest) = match part.find('[') {
            Some(i) => (&part[..i], &part[i..]),
            None => (part, ""),
        };
        if name.is_empty() {
            anyhow::bail!("--field {s:?}: empty member name");
        }
        let mut idx = Vec::new();
        while !rest.is_empty() {
            let close = rest
                .find(']')
                .filter(|_| rest.starts_with('['))
                .ok_or_else(|| anyhow::anyhow!("--field {s:?}: expected name[index]"))?;
            let i: usize = rest[1..close]
                .trim()
                .parse()
                .map_err(|_| anyhow::anyhow!("--field {s:?}: bad index {:?}", &rest[1..close]))?;
            idx.push(i);
            rest = &rest[close + 1..];
        }
        out.push((name.to_owned(), idx));
    }
    Ok(out)
}

pub(super) fn field_value(v: &Value, path: &[(String, Vec<usize>)]) -> Option<f64> {
    let mut cur = v;
    for (name, idx) in path {
        cur = cur.get(name)?;
        for &i in idx {
            match cur {
                Value::Array(a) => cur = a.get(i)?,
                _ => return None,
            }
        }
    }
    match cur {
        Value::Int(i) => Some(*i as f64),
        Value::Float(f) => Some(*f),
        Value::Bool(b) => Some(f64::from(u8::from(*b))),
        _ => None,
    }
}

/// The unit of a field as its .lcm file gives it: the last line of the member's comment
/// (the one trailing on its line), e.g. "rad (m for the balancer's axle position "x")".
fn field_unit(db: &TypeDb, type_name: &str, path: &[(String, Vec<usize>)]) -> Option<String> {
    let mut ty = db.get(type_name)?;
    let mut doc = None;
    for (k, (name, _)) in path.iter().enumerate() {
        let m = ty.members.iter().find(|m| &m.name == name)?;
        doc = m.doc.as_deref();
        if k + 1 < path.len() {
            match &m.ty {
                spine_lcmgen::MemberType::Struct(t) => {
                    ty = db
                        .get(t)
                        .or_else(|| db.get(&format!("{}.{t}", ty.package)))?;
                }
                spine_lcmgen::MemberType::Prim(_) => return None,
            }
        }
    }
    let line = doc?.lines().last()?.trim();
    (!line.is_empty()).then(|| line.to_owned())
}

/// The joint a field's first index names in a message with a `names` array (joint states),
/// e.g. "theta1" for `position[1]`.
fn joint_name(v: &Value, path: &[(String, Vec<usize>)]) -> Option<String> {
    let i = *path.first()?.1.first()?;
    match v.get("names")? {
        Value::Array(a) => match a.get(i)? {
            Value::String(n) => Some(n.clone()),
            _ => None,
        },
        _ => None,
    }
}

/// The y axis of `log plot`: the fields with their units, one unit when they share it
/// ("position[1], position[2] [rad (m for …)]").
fn plot_y_label(fields: &[String], units: &[Option<String>]) -> String {
    let mut distinct: Vec<&str> = units.iter().flatten().map(String::as_str).collect();
    distinct.dedup();
    let fields = fields.join(", ");
    match (distinct.as_slice(), units.iter().all(Option::is_some)) {
        ([one], true) => format!("{fields} [{one}]"),
        _ => fields
            .split(", ")
            .zip(units)
            .map(|(f, u)| match u {
                Some(u) => format!("{f} [{u}]"),
                None => f.to_owned(),
            })
            .collect::<Vec<_>>()
            .join(", "),
    }
}

pub(super) fn run_plot(a: &PlotArgs) -> anyhow::Result<i32> {
    use spine_experiments::plot::{thin, write_figure, Panel, Series};
    let db = type_db(&a.types)?;
    let paths: Vec<_> = a
        .field
        .iter()
        .map(|f| parse_field(f))
        .collect::<anyhow::Result<_>>()?;
    let mut r = open(&a.log)?;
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
    let all: Vec<Series> = series
        .iter()
        .zip(&labels)
        .map(|(s, l)| Series::new(l.clone(), thin(s, 4000)))
        .collect();
    let units: Vec<Option<String>> = paths
        .iter()
        .map(|p| field_unit(&db, &type_name, p))
        .collect();
    let y_label = plot_y_label(&a.field, &units);
    let panel = Panel::new(&a.channel, "log receive time (s)", &y_label, all);
    write_figure(&a.out, &format!("{} ({type_name})", a.channel), &[panel], 1)?;
    spine::outln!(
        "{} points of {} field(s) from {seen} events written to {}",
        series.iter().map(Vec::len).sum::<usize>(),
        a.field.len(),
        a.out.display()
    )?;
    Ok(damage_code("plot", &a.log, &r))
}

#[cfg(test)]
mod tests {
    use super::*;
    use spine::inspect::type_db;

    #[test]
    fn plot_axis_names_the_field_and_its_unit() {
        let db = type_db(&[]).expect("types");
        let unit = |f: &str| field_unit(&db, "spine.joint_state_t", &parse_field(f).expect("path"));
        assert_eq!(
            unit("position[1]").as_deref(),
            Some("rad (m for the balancer's axle position \"x\")")
        );
        assert_eq!(
            unit("effort[0]").as_deref(),
            Some("applied torque N*m (balancer: axle force N)")
        );
        assert_eq!(unit("nope[0]"), None);
        let f = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let rad = Some("rad".to_owned());
        assert_eq!(
            plot_y_label(
                &f(&["position[0]", "position[1]"]),
                &[rad.clone(), rad.clone()]
            ),
            "position[0], position[1] [rad]"
        );
        assert_eq!(
            plot_y_label(&f(&["position[0]", "effort[0]"]), &[rad, Some("N".into())]),
            "position[0] [rad], effort[0] [N]"
        );
        assert_eq!(plot_y_label(&f(&["x"]), &[None]), "x");
    }

    #[test]
    fn field_paths() {
        let p = parse_field("position[1]").expect("path");
        assert_eq!(p, vec![("position".to_owned(), vec![1])]);
        let p = parse_field("a.b[2][3]").expect("path");
        assert_eq!(p[1], ("b".to_owned(), vec![2, 3]));
        for bad in ["", "x[", "x[a]", "x]1[", ".x", "x[1]y"] {
            assert!(parse_field(bad).is_err(), "{bad:?} accepted");
        }
    }
}
