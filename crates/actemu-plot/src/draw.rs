//! Drawing a [`Figure`] with plotters, on the SVG or the bitmap backend.

use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::figure::{Band, Corner, Figure, NOTE_PX, Scale, Style, TITLE_PX};

/// DejaVu Sans cut to Latin-1, Greek, combining dots and a few signs (see
/// `fonts/LICENSE` and `tools/subset-plot-font.sh`).
static FONT: &[u8] = include_bytes!("../fonts/DejaVuSans-subset.ttf");

/// The tab10 palette: series colours by label, in order of first use.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Band colours (drawn translucent), distinct from the first series'.
const BAND_COLOURS: [RGBColor; 8] = [
    RGBColor(255, 165, 0),
    RGBColor(220, 20, 60),
    RGBColor(128, 128, 128),
    RGBColor(199, 21, 133),
    RGBColor(139, 0, 0),
    RGBColor(0, 128, 128),
    RGBColor(106, 90, 205),
    RGBColor(0, 0, 0),
];

/// Why a figure could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlotError {
    /// The output path ends in neither `.svg` nor `.png`.
    #[error("{path}: the picture's name must end in .svg or .png")]
    Format {
        /// The path given.
        path: String,
    },
    /// The figure has nothing finite to draw in some panel.
    #[error("panel \"{panel}\": no finite point to draw")]
    Empty {
        /// The panel's y label.
        panel: String,
    },
    /// The backend failed (drawing, or writing the file).
    #[error("drawing {what}: {message}")]
    Draw {
        /// The picture (file name or "SVG").
        what: String,
        /// The backend's message.
        message: String,
    },
    /// Writing the SVG file failed.
    #[error("writing {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        source: std::io::Error,
    },
}

/// Draws `fig` into the file `path`: SVG if it ends in `.svg`, PNG if it
/// ends in `.png` (case-insensitive).
///
/// # Errors
/// Another extension, a panel with nothing to draw, or a failure to draw or
/// write the file.
pub fn render(fig: &Figure, path: &Path) -> Result<(), PlotError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("svg") => {
            let svg = render_svg(fig)?;
            std::fs::write(path, svg).map_err(|source| PlotError::Io {
                path: path.display().to_string(),
                source,
            })
        }
        Some("png") => render_png(fig, path),
        _ => Err(PlotError::Format {
            path: path.display().to_string(),
        }),
    }
}

/// Draws `fig` as an SVG document.
///
/// # Errors
/// A panel with nothing to draw, or a drawing failure.
pub fn render_svg(fig: &Figure) -> Result<String, PlotError> {
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, fig.size_px()).into_drawing_area();
        draw(&root, fig, "SVG")?;
        root.present().map_err(|e| failed("SVG", e))?;
    }
    Ok(s)
}

/// Draws `fig` into the PNG file `path` (RGB, [`Figure::size_px`]).
///
/// # Errors
/// A panel with nothing to draw, or a failure to draw or write the file.
pub fn render_png(fig: &Figure, path: &Path) -> Result<(), PlotError> {
    let what = path.display().to_string();
    let root = BitMapBackend::new(path, fig.size_px()).into_drawing_area();
    draw(&root, fig, &what)?;
    root.present().map_err(|e| failed(&what, e))
}

fn failed<E: std::error::Error + Send + Sync>(what: &str, e: DrawingAreaErrorKind<E>) -> PlotError {
    PlotError::Draw {
        what: what.to_string(),
        message: e.to_string(),
    }
}

fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is this crate's own file: it parses, or no test passes.
        plotters::style::register_font("sans-serif", FontStyle::Normal, FONT)
            .unwrap_or_else(|_| panic!("the embedded font does not parse"));
    });
}

/// x as drawn: log10 on a log axis, `None` if it cannot be drawn.
fn x_of(scale: Scale, x: f64) -> Option<f64> {
    match scale {
        Scale::Linear if x.is_finite() => Some(x),
        Scale::Log10 if x.is_finite() && x > 0.0 => Some(x.log10()),
        _ => None,
    }
}

/// The range of `values` padded by 5 % (or ±1 around a single value).
fn padded(values: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if lo > hi {
        return None;
    }
    if hi - lo <= f64::EPSILON * hi.abs().max(lo.abs()).max(1e-300) {
        let d = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        return Some((lo - d, hi + d));
    }
    let pad = 0.05 * (hi - lo);
    Some((lo - pad, hi + pad))
}

/// A tick label on a log axis: the frequency 10^v.
fn log_label(v: f64) -> String {
    let x = 10f64.powf(v);
    if (1e-3..1e5).contains(&x) {
        let s = format!("{x:.3}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        format!("{x:.0e}")
    }
}

/// A tick label on a linear axis whose ticks are about `step` apart: as
/// many decimals as the step needs, no more (and no "-0").
fn tick_label(v: f64, step: f64) -> String {
    let decimals = if step > 0.0 && step.is_finite() {
        (-step.log10().floor()).clamp(0.0, 12.0) as usize
    } else {
        3
    };
    let big = v.abs() >= 1e6 || (v != 0.0 && v.abs() < 1e-4 && decimals > 6);
    let s = if big {
        format!("{v:.2e}")
    } else {
        format!("{v:.decimals$}")
    };
    if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
        s[1..].to_string()
    } else {
        s
    }
}

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    fig: &Figure,
    what: &str,
) -> Result<(), PlotError> {
    register_font();
    let err = |e| failed(what, e);
    root.fill(&WHITE).map_err(err)?;
    let (title, rest) = root.split_vertically(TITLE_PX);
    title
        .draw_text(
            &fig.title,
            &("sans-serif", 20).into_font().color(&BLACK),
            (12, 8),
        )
        .map_err(err)?;
    let panels_px = fig.panel_height_px * fig.panels.len().max(1) as u32;
    let (plots, notes) = rest.split_vertically(panels_px);
    let note_font = ("sans-serif", 14).into_font().color(&BLACK);
    for (i, n) in fig.notes.iter().enumerate() {
        notes
            .draw_text(n, &note_font, (12, 2 + i as i32 * NOTE_PX as i32))
            .map_err(err)?;
    }

    let scale = fig.x_scale;
    let xs = fig.panels.iter().flat_map(|p| {
        p.series
            .iter()
            .flat_map(|s| s.points.iter().map(|q| q.0))
            .chain(p.vlines.iter().map(|m| m.at))
    });
    let (mut x0, mut x1) = match scale {
        Scale::Linear => {
            // Time axes start where the data start, unpadded.
            let (lo, hi) = xs
                .filter(|x| x.is_finite())
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                    (a.min(v), b.max(v))
                });
            if lo < hi {
                (lo, hi)
            } else {
                padded([lo].into_iter()).unwrap_or((0.0, 1.0))
            }
        }
        // Whole decades.
        Scale::Log10 => {
            let (lo, hi) = xs
                .filter_map(|x| x_of(scale, x))
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                    (a.min(v), b.max(v))
                });
            if lo <= hi {
                (lo.floor(), hi.ceil().max(lo.floor() + 1.0))
            } else {
                (0.0, 1.0)
            }
        }
    };
    let labels = first_seen(fig.panels.iter().flat_map(|p| {
        p.series
            .iter()
            .filter(|s| s.colour_of.is_none())
            .map(|s| s.label.as_str())
    }));
    let colour = |label: &str| pick(&PALETTE, &labels, label);
    let band_labels = first_seen(
        fig.panels
            .iter()
            .flat_map(|p| p.bands.iter().map(|b| b.label.as_str())),
    );
    let band_colour = |label: &str| pick(&BAND_COLOURS, &band_labels, label);

    let areas = plots.split_evenly((fig.panels.len().max(1), 1));
    let n = fig.panels.len();
    for (i, (area, panel)) in areas.iter().zip(&fig.panels).enumerate() {
        let last = i + 1 == n;
        let ys = panel
            .series
            .iter()
            .flat_map(|s| {
                s.points
                    .iter()
                    .filter(|q| x_of(scale, q.0).is_some())
                    .map(|q| q.1)
            })
            .chain(panel.hlines.iter().map(|m| m.at));
        let (mut y0, mut y1) = padded(ys).ok_or_else(|| PlotError::Empty {
            panel: panel.y_label.clone(),
        })?;
        let (w, h) = area.dim_in_pixel();
        let (label_x_px, label_y_px) = (if last { 50 } else { 28 }, 90);
        if panel.equal_aspect {
            let (pw, ph) = (
                (w as f64 - label_y_px as f64 - 20.0).max(1.0),
                (h as f64 - label_x_px as f64 - 20.0).max(1.0),
            );
            let per_px = ((x1 - x0) / pw).max((y1 - y0) / ph);
            let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
            (x0, x1) = (cx - 0.5 * per_px * pw, cx + 0.5 * per_px * pw);
            (y0, y1) = (cy - 0.5 * per_px * ph, cy + 0.5 * per_px * ph);
        }
        let mut chart = ChartBuilder::on(area)
            .margin_left(8)
            .margin_right(24)
            .margin_top(10)
            .margin_bottom(4)
            .x_label_area_size(label_x_px)
            .y_label_area_size(label_y_px)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(err)?;
        let decades = (x1 - x0).round().max(1.0) as usize;
        let log_fmt = |v: &f64| log_label(*v);
        let x_fmt = |v: &f64| tick_label(*v, (x1 - x0) / 10.0);
        let y_fmt = |v: &f64| tick_label(*v, (y1 - y0) / 10.0);
        let mut mesh = chart.configure_mesh();
        mesh.y_desc(panel.y_label.as_str())
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 15))
            .max_light_lines(4)
            .y_label_formatter(&y_fmt)
            .light_line_style(RGBColor(238, 238, 238));
        if last {
            mesh.x_desc(fig.x_label.as_str());
        }
        match scale {
            Scale::Log10 => {
                mesh.x_labels(decades + 1).x_label_formatter(&log_fmt);
            }
            Scale::Linear => {
                mesh.x_labels(10).x_label_formatter(&x_fmt);
            }
        }
        mesh.draw().map_err(err)?;

        for b in &panel.bands {
            draw_band(&mut chart, b, scale, (y0, y1), band_colour(&b.label)).map_err(err)?;
        }
        for m in &panel.hlines {
            let c = RGBColor(90, 90, 90);
            chart
                .draw_series(LineSeries::new([(x0, m.at), (x1, m.at)], c.stroke_width(1)))
                .map_err(err)?;
            chart
                .draw_series(std::iter::once(
                    EmptyElement::at((x0, m.at))
                        + Text::new(
                            m.label.clone(),
                            (6, -16),
                            ("sans-serif", 12).into_font().color(&c),
                        ),
                ))
                .map_err(err)?;
        }
        for s in &panel.series {
            let c = colour(s.colour_of.as_deref().unwrap_or(&s.label));
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter_map(|&(x, y)| Some((x_of(scale, x)?, y)).filter(|_| y.is_finite()))
                .collect();
            let anno = match s.style {
                Style::Line => chart
                    .draw_series(LineSeries::new(pts, c.stroke_width(2)))
                    .map_err(err)?,
                Style::Crosses => chart
                    .draw_series(pts.into_iter().map(|p| Cross::new(p, 6, c.stroke_width(2))))
                    .map_err(err)?,
                Style::Circles => chart
                    .draw_series(
                        pts.into_iter()
                            .map(|p| Circle::new(p, 5, c.stroke_width(2))),
                    )
                    .map_err(err)?,
            };
            if !s.label.is_empty() {
                let style = s.style;
                anno.label(s.label.clone())
                    .legend(move |(x, y)| match style {
                        Style::Line => {
                            PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2))
                                .into_dyn()
                        }
                        Style::Crosses => Cross::new((x + 10, y), 5, c.stroke_width(2)).into_dyn(),
                        Style::Circles => Circle::new((x + 10, y), 4, c.stroke_width(2)).into_dyn(),
                    });
            }
        }
        for (k, m) in panel.vlines.iter().enumerate() {
            let Some(x) = x_of(scale, m.at) else { continue };
            let c = m.colour_of.as_deref().map_or(RGBColor(60, 60, 60), colour);
            chart
                .draw_series(DashedLineSeries::new(
                    [(x, y0), (x, y1)],
                    6,
                    4,
                    c.stroke_width(1),
                ))
                .map_err(err)?;
            chart
                .draw_series(std::iter::once(
                    EmptyElement::at((x, y1))
                        + Text::new(
                            m.label.clone(),
                            (4, 4 + 15 * k as i32),
                            ("sans-serif", 12).into_font().color(&c),
                        ),
                ))
                .map_err(err)?;
        }
        if panel.series.iter().any(|s| !s.label.is_empty()) || !panel.bands.is_empty() {
            chart
                .configure_series_labels()
                .label_font(("sans-serif", 13))
                .background_style(WHITE.mix(0.85))
                .border_style(RGBColor(160, 160, 160))
                .position(match panel.legend {
                    Corner::UpperRight => SeriesLabelPosition::UpperRight,
                    Corner::UpperLeft => SeriesLabelPosition::UpperLeft,
                    Corner::LowerLeft => SeriesLabelPosition::LowerLeft,
                    Corner::LowerRight => SeriesLabelPosition::LowerRight,
                })
                .draw()
                .map_err(err)?;
        }
    }
    Ok(())
}

/// The distinct labels, in order of first appearance.
fn first_seen<'a>(labels: impl Iterator<Item = &'a str>) -> Vec<&'a str> {
    let mut v: Vec<&str> = Vec::new();
    for l in labels {
        if !v.contains(&l) {
            v.push(l);
        }
    }
    v
}

/// The colour of `label`: its place among `labels`, around `colours`.
fn pick(colours: &[RGBColor], labels: &[&str], label: &str) -> RGBColor {
    let i = labels.iter().position(|l| *l == label).unwrap_or(0);
    colours[i % colours.len()]
}

fn draw_band<DB: DrawingBackend>(
    chart: &mut ChartContext<
        '_,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
    b: &Band,
    scale: Scale,
    (y0, y1): (f64, f64),
    c: RGBColor,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let spans: Vec<(f64, f64)> = b
        .spans
        .iter()
        .filter_map(|&(a, z)| Some((x_of(scale, a)?, x_of(scale, z)?)))
        .collect();
    if spans.is_empty() {
        return Ok(());
    }
    let fill = c.mix(0.22).filled();
    chart
        .draw_series(
            spans
                .into_iter()
                .map(move |(a, z)| Rectangle::new([(a, y0), (z, y1)], fill)),
        )?
        .label(b.label.clone())
        .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 20, y + 6)], c.mix(0.35).filled()));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_labels_are_plain_numbers_in_the_usual_range() {
        assert_eq!(log_label(0.0), "1");
        assert_eq!(log_label(-1.0), "0.1");
        assert_eq!(log_label(3.0), "1000");
        assert_eq!(log_label(6.0), "1e6");
    }

    #[test]
    fn linear_labels_have_the_decimals_of_their_step() {
        assert_eq!(tick_label(0.15000000000000002, 0.05), "0.15");
        assert_eq!(tick_label(0.4, 0.05), "0.40");
        assert_eq!(tick_label(-0.0, 0.1), "0.0");
        assert_eq!(tick_label(-1e-17, 0.1), "0.0");
        assert_eq!(tick_label(20.0, 5.0), "20");
        assert_eq!(tick_label(2.5e7, 1e6), "2.50e7");
    }

    #[test]
    fn padding_widens_a_flat_range() {
        assert_eq!(padded([0.0, 0.0].into_iter()), Some((-1.0, 1.0)));
        assert_eq!(padded([f64::NAN].into_iter()), None);
        let (a, b) = padded([0.0, 10.0].into_iter()).unwrap();
        assert!((a + 0.5).abs() < 1e-12 && (b - 10.5).abs() < 1e-12);
    }
}
