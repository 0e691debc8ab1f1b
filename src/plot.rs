//! Figures, drawn with `spine_experiments::plot` (PNG): the joint states of a run (the
//! figure `spine launch` writes next to its summary) and numeric fields of logged
//! messages against log time (`spine log plot`), with what their axes need: field paths
//! such as `position[1]`, the values they pick from a decoded message, and units from the
//! fields' `.lcm` comments.

use std::path::Path;

use spine_experiments::plot::{thin, write_figure, Panel, Series};
use spine_lcmgen::dynamic::Value;
use spine_lcmgen::TypeDb;

use crate::analysis::Run;

/// One step of a field path: a member name and the indices into it (`b[2][3]` is
/// `("b", [2, 3])`).
pub type FieldStep = (String, Vec<usize>);

/// A parsed field path (`a.b[2]`): its steps, outermost first.
pub type FieldPath = Vec<FieldStep>;

/// The unit of `joint_state_t.effort` for a robot with these joints: the balancer (joint
/// "x", the axle) reports its axle force in N, the arms joint torques in N·m.
pub fn effort_unit(names: &[String]) -> &'static str {
    if names.iter().any(|n| n == "x") {
        "axle force (N)"
    } else {
        "torque (N·m)"
    }
}

/// One panel per joint position, plus a panel of efforts.
pub fn write_states_figure(run: &Run, path: &Path, title: &str) -> anyhow::Result<()> {
    write_tracking_figure(run, None, path, title)
}

/// [`write_states_figure`] with each joint's desired angle from `desired` (the brain's
/// scenario) drawn beside the actual one.
pub fn write_tracking_figure(
    run: &Run,
    desired: Option<&mut spine_controllers::scenario::Scenario>,
    path: &Path,
    title: &str,
) -> anyhow::Result<()> {
    let mut panels = Vec::new();
    let times: Vec<f64> = run.active().map(|s| s.t_s).collect();
    let mut wanted: Vec<Vec<f64>> = Vec::with_capacity(times.len());
    if let Some(sc) = desired {
        for &t in &times {
            wanted.push(sc.at(t)?.q);
        }
    }
    for (j, n) in run.names.iter().enumerate() {
        let pts: Vec<(f64, f64)> = run
            .active()
            .filter_map(|s| s.q.get(j).map(|q| (s.t_s, *q)))
            .collect();
        let unit = if n == "x" { "m" } else { "rad" };
        let mut series = vec![Series::new(n.clone(), thin(&pts, 2000))];
        if !wanted.is_empty() {
            let want: Vec<(f64, f64)> = times
                .iter()
                .zip(&wanted)
                .filter_map(|(t, q)| q.get(j).map(|q| (*t, *q)))
                .collect();
            series.push(Series::new(format!("{n} desired"), thin(&want, 2000)));
        }
        panels.push(Panel::new(n, "t (s)", unit, series));
    }
    // Only the actuated joints: the balancer's tilts and heading carry effort 0 always.
    let effort: Vec<Series> = run
        .names
        .iter()
        .enumerate()
        .filter_map(|(j, n)| {
            let pts: Vec<(f64, f64)> = run
                .active()
                .filter_map(|s| s.effort.get(j).map(|e| (s.t_s, *e)))
                .collect();
            pts.iter()
                .any(|(_, e)| *e != 0.0)
                .then(|| Series::new(n.clone(), thin(&pts, 2000)))
        })
        .collect();
    panels.push(Panel::new(
        "effort",
        "t (s)",
        effort_unit(&run.names),
        effort,
    ));
    write_figure(path, title, &panels, 2)
}

/// A parsed field path: member names, each with indices.
pub fn parse_field(s: &str) -> anyhow::Result<FieldPath> {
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

/// The number at `path` in a decoded message (booleans as 0 or 1); `None` when a member
/// or index is missing or the value is no number.
pub fn field_value(v: &Value, path: &[FieldStep]) -> Option<f64> {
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
pub fn field_unit(db: &TypeDb, type_name: &str, path: &[FieldStep]) -> Option<String> {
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
pub fn joint_name(v: &Value, path: &[FieldStep]) -> Option<String> {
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
/// (`"position[1], position[2] [rad (m for …)]"`).
pub fn y_label(fields: &[String], units: &[Option<String>]) -> String {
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

/// Draws `series` (label, (log time s, value) points) of `channel`'s `type_name` messages
/// into one panel at `out`, with `y_label` on the y axis; long series are thinned to 4000
/// points.
pub fn write_field_figure(
    out: &Path,
    channel: &str,
    type_name: &str,
    series: &[(String, Vec<(f64, f64)>)],
    y_label: &str,
) -> anyhow::Result<()> {
    let all: Vec<Series> = series
        .iter()
        .map(|(l, s)| Series::new(l.clone(), thin(s, 4000)))
        .collect();
    let panel = Panel::new(channel, "log receive time (s)", y_label, all);
    write_figure(out, &format!("{channel} ({type_name})"), &[panel], 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::inspect::type_db;

    #[test]
    fn effort_units_follow_the_robot() {
        let names = |v: &[&str]| v.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert_eq!(
            effort_unit(&names(&["x", "theta1", "theta2", "psi"])),
            "axle force (N)"
        );
        assert_eq!(effort_unit(&names(&["q1", "q2", "q3"])), "torque (N·m)");
    }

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
            y_label(
                &f(&["position[0]", "position[1]"]),
                &[rad.clone(), rad.clone()]
            ),
            "position[0], position[1] [rad]"
        );
        assert_eq!(
            y_label(&f(&["position[0]", "effort[0]"]), &[rad, Some("N".into())]),
            "position[0] [rad], effort[0] [N]"
        );
        assert_eq!(y_label(&f(&["x"]), &[None]), "x");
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
