//! PNG line figures with plotters (bitmap backend). Text uses DejaVuSans loaded at run time
//! from /usr/share/fonts/truetype/dejavu/DejaVuSans.ttf; if it is missing or unreadable the
//! figure is still written, without any text (no captions, tick labels or legends).

use anyhow::{anyhow, Context, Result};
use plotters::prelude::*;
use plotters_backend::DrawingErrorKind;
use plotters_bitmap::BitMapBackendError;
use std::path::Path;
use std::sync::OnceLock;

const FONT_PATH: &str = "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf";

/// Registers the font once; returns whether text can be drawn.
pub fn font_available() -> bool {
    static OK: OnceLock<bool> = OnceLock::new();
    *OK.get_or_init(|| match std::fs::read(FONT_PATH) {
        Ok(bytes) => {
            let leaked: &'static [u8] = Box::leak(bytes.into_boxed_slice());
            plotters::style::register_font("sans-serif", FontStyle::Normal, leaked).is_ok()
        }
        Err(_) => false,
    })
}

/// One curve.
#[derive(Clone, Debug)]
pub struct Series {
    /// Its name in the legend.
    pub label: String,
    /// (x, y) in the panel's units, in drawing order.
    pub points: Vec<(f64, f64)>,
    /// A reference (desired path, computed-torque baseline): drawn dashed, black then grey,
    /// on top, so that a run lying on it still shows.
    pub reference: bool,
}

impl Series {
    /// A curve named `label` through `points`, drawn in colour.
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            label: label.into(),
            points,
            reference: false,
        }
    }
    /// This series as a reference curve (dashed, black or grey, drawn last).
    pub fn reference(mut self) -> Self {
        self.reference = true;
        self
    }
}

/// One chart of a figure.
#[derive(Clone, Debug)]
pub struct Panel {
    /// Caption above the chart.
    pub title: String,
    /// Caption of the x axis (with its unit).
    pub x_label: String,
    /// Caption of the y axis (with its unit).
    pub y_label: String,
    /// The curves, in legend order.
    pub series: Vec<Series>,
}

impl Panel {
    /// A chart of `series` with these captions.
    pub fn new(title: &str, x_label: &str, y_label: &str, series: Vec<Series>) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series,
        }
    }
}

/// Distinct colours for the runs of a panel (Tableau 10 without its grey, which reads as
/// a reference); references are black, then grey. A panel with more runs than colours repeats them.
pub const COLORS: [RGBColor; 9] = [
    RGBColor(31, 119, 180),  // blue
    RGBColor(255, 127, 14),  // orange
    RGBColor(44, 160, 44),   // green
    RGBColor(214, 39, 40),   // red
    RGBColor(148, 103, 189), // purple
    RGBColor(140, 86, 75),   // brown
    RGBColor(227, 119, 194), // pink
    RGBColor(188, 189, 34),  // olive
    RGBColor(23, 190, 207),  // cyan
];
/// Colours of the references of a panel, in order (black, then grey): a panel may hold
/// two (the computed-torque run and the desired path).
const REFERENCE_COLORS: [RGBColor; 2] = [RGBColor(0, 0, 0), RGBColor(128, 128, 128)];

/// A tick label for `v` on an axis spanning `span`: as many decimals as the ticks' step
/// needs (about a tenth of the span), and never "-0" or "-0.0".
pub fn tick_label(v: f64, span: f64) -> String {
    let step = (span.abs() / 10.0).max(1e-12);
    let decimals = (-step.log10().floor()).clamp(0.0, 9.0) as usize;
    let text = format!("{v:.decimals$}");
    if text
        .trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        text.trim_start_matches('-').to_owned()
    } else {
        text
    }
}

/// Whether a panel needs a legend: more than one curve, or one whose name the panel's
/// title does not already give.
pub fn needs_legend(panel: &Panel) -> bool {
    match panel.series.as_slice() {
        [] => false,
        [one] => one.label != panel.title,
        _ => true,
    }
}

/// Keeps at most `max` points (every k-th) so that figures stay light.
pub fn thin(points: &[(f64, f64)], max: usize) -> Vec<(f64, f64)> {
    let k = points.len().div_ceil(max.max(1)).max(1);
    points
        .iter()
        .enumerate()
        .filter(|(i, _)| i % k == 0 || *i + 1 == points.len())
        .map(|(_, p)| *p)
        .collect()
}

fn range(series: &[Series], pick: impl Fn(&(f64, f64)) -> f64) -> (f64, f64) {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for s in series {
        for p in &s.points {
            let v = pick(p);
            if v.is_finite() {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
    }
    if !lo.is_finite() || !hi.is_finite() {
        return (0.0, 1.0);
    }
    if hi - lo < 1e-12 {
        return (lo - 0.5, hi + 0.5);
    }
    let pad = 0.05 * (hi - lo);
    (lo - pad, hi + pad)
}

/// A plotters error as a sentence naming the file: plotters' bitmap errors display as
/// their Debug value, so the I/O or image error inside is displayed instead.
fn plot_error(path: &Path, err: DrawingAreaErrorKind<BitMapBackendError>) -> anyhow::Error {
    let why = match &err {
        DrawingAreaErrorKind::BackendError(DrawingErrorKind::DrawingError(b)) => match b {
            BitMapBackendError::IOError(io) => io.to_string(),
            BitMapBackendError::ImageError(img) => img.to_string(),
            _ => "the bitmap could not be encoded".to_owned(),
        },
        DrawingAreaErrorKind::BackendError(DrawingErrorKind::FontError(f)) => {
            format!("font error: {f}")
        }
        DrawingAreaErrorKind::SharingError => "the drawing area is shared".to_owned(),
        DrawingAreaErrorKind::LayoutError => "layout error".to_owned(),
    };
    anyhow!("writing the figure {}: {why}", path.display())
}

/// Writes a figure of `panels` in a grid with `cols` columns.
pub fn write_figure(path: &Path, title: &str, panels: &[Panel], cols: usize) -> Result<()> {
    write_figure_opts(path, title, panels, cols, font_available())
}

/// As [`write_figure`], with text explicitly on or off.
pub fn write_figure_opts(
    path: &Path,
    title: &str,
    panels: &[Panel],
    cols: usize,
    text: bool,
) -> Result<()> {
    let cols = cols.max(1);
    let rows = panels.len().div_ceil(cols).max(1);
    let size = (
        520 * cols as u32,
        360 * rows as u32 + if text { 40 } else { 0 },
    );
    // plotters writes the PNG only at the end, and words its I/O errors as Debug values:
    // find out first whether the file can be written at all
    std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let root = BitMapBackend::new(path, size).into_drawing_area();
    let e = |err: DrawingAreaErrorKind<BitMapBackendError>| plot_error(path, err);
    root.fill(&WHITE).map_err(e)?;
    let body = if text {
        root.titled(title, ("sans-serif", 24)).map_err(e)?
    } else {
        root.clone()
    };
    let areas = body.split_evenly((rows, cols));
    for (panel, area) in panels.iter().zip(areas.iter()) {
        let (x0, x1) = range(&panel.series, |p| p.0);
        let (y0, y1) = range(&panel.series, |p| p.1);
        let mut b = ChartBuilder::on(area);
        b.margin(12);
        if text {
            b.caption(&panel.title, ("sans-serif", 18))
                .x_label_area_size(36)
                .y_label_area_size(60);
        }
        let mut chart = b.build_cartesian_2d(x0..x1, y0..y1).map_err(e)?;
        let (x_span, y_span) = (x1 - x0, y1 - y0);
        let x_fmt = move |v: &f64| tick_label(*v, x_span);
        let y_fmt = move |v: &f64| tick_label(*v, y_span);
        if text {
            chart
                .configure_mesh()
                .x_desc(panel.x_label.as_str())
                .y_desc(panel.y_label.as_str())
                .x_label_formatter(&x_fmt)
                .y_label_formatter(&y_fmt)
                .label_style(("sans-serif", 13))
                .draw()
                .map_err(e)?;
        } else {
            chart
                .configure_mesh()
                .x_labels(0)
                .y_labels(0)
                .draw()
                .map_err(e)?;
        }
        // runs first, each its own colour; references last, dashed black on top
        let runs = panel.series.iter().filter(|s| !s.reference);
        let refs = panel.series.iter().filter(|s| s.reference);
        let n_runs = panel.series.iter().filter(|s| !s.reference).count();
        for (i, s) in runs.chain(refs).enumerate() {
            let pts: Vec<(f64, f64)> = thin(&s.points, 2500)
                .into_iter()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .collect();
            let (color, style) = if s.reference {
                let c = REFERENCE_COLORS[(i - n_runs) % REFERENCE_COLORS.len()];
                (c, c.stroke_width(1))
            } else {
                let c = COLORS[i % COLORS.len()];
                (c, c.stroke_width(2))
            };
            let drawn = if s.reference {
                chart
                    .draw_series(DashedLineSeries::new(pts, 6, 4, style))
                    .map_err(e)?
            } else {
                chart.draw_series(LineSeries::new(pts, style)).map_err(e)?
            };
            if text {
                let width = if s.reference { 1 } else { 2 };
                drawn.label(s.label.as_str()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(width))
                });
            }
        }
        if text && needs_legend(panel) {
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 13))
                .draw()
                .map_err(e)?;
        }
    }
    root.present().map_err(e)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_have_no_negative_zero_and_enough_decimals() {
        assert_eq!(tick_label(-0.0, 1.0), "0.0");
        assert_eq!(tick_label(-1e-17, 0.2), "0.00");
        assert_eq!(tick_label(-0.02, 0.2), "-0.02");
        assert_eq!(tick_label(0.25, 1.0), "0.2"); // one decimal for steps of 0.1
        assert_eq!(tick_label(150.0, 400.0), "150");
        assert_eq!(tick_label(-0.0, 400.0), "0");
    }

    #[test]
    fn a_single_curve_gets_a_legend_unless_the_title_names_it() {
        let one = |label: &str| Panel::new("q1", "t [s]", "rad", vec![Series::new(label, vec![])]);
        assert!(!needs_legend(&one("q1")));
        assert!(needs_legend(&one("position[0]")));
        let two = Panel::new(
            "q1",
            "t [s]",
            "rad",
            vec![
                Series::new("q1", vec![]),
                Series::new("desired", vec![]).reference(),
            ],
        );
        assert!(needs_legend(&two));
    }

    #[test]
    fn palette_colours_are_distinct_and_not_the_reference_black() {
        for (i, a) in COLORS.iter().enumerate() {
            assert!(!REFERENCE_COLORS.contains(a));
            for b in &COLORS[i + 1..] {
                assert_ne!(a, b);
            }
        }
    }

    #[test]
    fn figure_is_written_with_and_without_text() {
        let dir = std::env::temp_dir().join(format!("spine-plot-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = Panel::new(
            "sine",
            "t [s]",
            "y",
            vec![
                Series::new(
                    "a",
                    (0..100)
                        .map(|i| (i as f64, (i as f64 * 0.1).sin()))
                        .collect(),
                ),
                Series::new("b", vec![(0.0, 0.0), (99.0, 1.0)]),
            ],
        );
        for text in [false, font_available()] {
            let f = dir.join(format!("f{text}.png"));
            write_figure_opts(&f, "test", &[p.clone(), p.clone()], 2, text).unwrap();
            assert!(std::fs::metadata(&f).unwrap().len() > 1000);
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
