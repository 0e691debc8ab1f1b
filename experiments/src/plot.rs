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
    pub label: String,
    pub points: Vec<(f64, f64)>,
}

impl Series {
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Self {
            label: label.into(),
            points,
        }
    }
}

/// One chart of a figure.
#[derive(Clone, Debug)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
}

impl Panel {
    pub fn new(title: &str, x_label: &str, y_label: &str, series: Vec<Series>) -> Self {
        Self {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            series,
        }
    }
}

const COLORS: [RGBColor; 6] = [
    RGBColor(220, 40, 40),
    RGBColor(30, 90, 200),
    RGBColor(20, 150, 60),
    RGBColor(150, 50, 170),
    RGBColor(0, 0, 0),
    RGBColor(230, 140, 0),
];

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
        if text {
            chart
                .configure_mesh()
                .x_desc(panel.x_label.as_str())
                .y_desc(panel.y_label.as_str())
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
        for (i, s) in panel.series.iter().enumerate() {
            let color = COLORS[i % COLORS.len()];
            let pts: Vec<(f64, f64)> = thin(&s.points, 2500)
                .into_iter()
                .filter(|p| p.0.is_finite() && p.1.is_finite())
                .collect();
            let drawn = chart
                .draw_series(LineSeries::new(pts, color.stroke_width(2)))
                .map_err(e)?;
            if text {
                drawn.label(s.label.as_str()).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
                });
            }
        }
        if text && panel.series.len() > 1 {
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
