//! Training records: a CSV row per update and a PNG of the curves; and
//! episodes drawn as the hierarchy sees them ([`plot_episode`]).

mod episode;

use std::ops::Range;
use std::path::Path;
use std::sync::OnceLock;

pub use episode::plot_episode;
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
pub use plotters::style::{BLUE, RED, RGBColor};
use serde::Serialize;

use crate::ppo::Progress;

/// Fonts tried for the plot's labels (Debian's fonts-dejavu-core first).
const FONT_PATHS: [&str; 3] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
];

/// Colours of lines and paths, in order (matplotlib's, as the paper's
/// figures).
pub const PALETTE: [RGBColor; 8] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
];

/// Errors writing a report.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// Writing the CSV failed.
    #[error("writing {path}: {message}")]
    Write {
        /// The file.
        path: String,
        /// What failed.
        message: String,
    },
}

/// One CSV row.
#[derive(Debug, Serialize)]
struct Row {
    steps: u64,
    wall_s: f64,
    spr: f64,
    episodes: u64,
    mean_return: f32,
    success_rate: f32,
    mean_length: f32,
    policy_loss: f32,
    value_loss: f32,
    entropy: f32,
    approx_kl: f32,
    clip_fraction: f32,
}

/// Writes `metrics.csv`-style rows, one per update.
///
/// # Errors
/// [`ReportError::Write`] if the file cannot be written.
pub fn write_csv(path: &Path, curve: &[Progress]) -> Result<(), ReportError> {
    write_rows(
        path,
        curve.iter().map(|p| Row {
            steps: p.steps,
            wall_s: p.wall_s,
            spr: p.spr,
            episodes: p.episodes,
            mean_return: p.mean_return,
            success_rate: p.success_rate,
            mean_length: p.mean_length,
            policy_loss: p.loss.policy_loss,
            value_loss: p.loss.value_loss,
            entropy: p.loss.entropy,
            approx_kl: p.loss.approx_kl,
            clip_fraction: p.loss.clip_fraction,
        }),
    )
}

/// Writes `rows` as CSV with a header from their fields (e.g. a run's
/// [`crate::shared::Checkpoint`]s).
///
/// # Errors
/// [`ReportError::Write`] if the file cannot be written.
pub fn write_rows<T: Serialize>(
    path: &Path,
    rows: impl IntoIterator<Item = T>,
) -> Result<(), ReportError> {
    let err = |e: &dyn std::fmt::Display| ReportError::Write {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let mut w = csv::Writer::from_path(path).map_err(|e| err(&e))?;
    for row in rows {
        w.serialize(row).map_err(|e| err(&e))?;
    }
    w.flush().map_err(|e| err(&e))
}

/// Registers a system font for labels once; `false` if none was found (the
/// plot is then drawn without text).
fn font_available() -> bool {
    static FONT: OnceLock<bool> = OnceLock::new();
    *FONT.get_or_init(|| {
        FONT_PATHS.iter().any(|path| {
            std::fs::read(path).is_ok_and(|bytes| {
                // The registry wants 'static bytes: one font, once per process.
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok()
            })
        })
    })
}

/// One panel of a plot: a titled line.
#[derive(Debug, Clone)]
pub struct Panel {
    /// What the line shows.
    pub title: String,
    /// `(x, y)` points in order.
    pub points: Vec<(f64, f64)>,
    /// Line colour.
    pub color: RGBColor,
}

/// Draws mean episode return and SPR against steps into a PNG.
///
/// # Errors
/// [`ReportError::Write`] if drawing or encoding fails.
pub fn plot_curves(path: &Path, title: &str, curve: &[Progress]) -> Result<(), ReportError> {
    let series = |f: fn(&Progress) -> f64| curve.iter().map(|p| (p.steps as f64, f(p))).collect();
    let panels = [
        Panel {
            title: "mean episode return (last 100)".to_owned(),
            points: series(|p| f64::from(p.mean_return)),
            color: RED,
        },
        Panel {
            title: "samples per second (SPR)".to_owned(),
            points: series(|p| p.spr),
            color: BLUE,
        },
    ];
    plot(path, title, "environment steps", &panels)
}

/// Draws panels stacked vertically into a 1000-pixel-wide PNG.
///
/// # Errors
/// [`ReportError::Write`] if drawing or encoding fails.
pub fn plot(path: &Path, title: &str, x_desc: &str, panels: &[Panel]) -> Result<(), ReportError> {
    let err = |e: &dyn std::fmt::Display| ReportError::Write {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let labels = font_available();
    let height = 350 * panels.len().max(1) as u32;
    let root = BitMapBackend::new(path, (1000, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    for (area, panel) in root
        .split_evenly((panels.len().max(1), 1))
        .iter()
        .zip(panels)
    {
        let xs = panel.points.iter().map(|p| p.0);
        let x_hi = xs.fold(1.0f64, f64::max);
        let ys: Vec<f64> = panel.points.iter().map(|p| p.1).collect();
        let lo = ys.iter().copied().fold(f64::INFINITY, f64::min).min(0.0);
        let hi = ys
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max)
            .max(lo + 1.0);
        let mut builder = ChartBuilder::on(area);
        builder
            .margin(15)
            .x_label_area_size(35)
            .y_label_area_size(70);
        if labels {
            builder.caption(format!("{title}: {}", panel.title), ("sans-serif", 20));
        }
        let mut chart = builder
            .build_cartesian_2d(0.0..x_hi, lo..hi + 0.05 * (hi - lo))
            .map_err(|e| err(&e))?;
        if labels {
            chart
                .configure_mesh()
                .x_desc(x_desc)
                .draw()
                .map_err(|e| err(&e))?;
        }
        chart
            .draw_series(LineSeries::new(
                panel.points.iter().copied(),
                panel.color.stroke_width(2),
            ))
            .map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))
}

/// Writes the cVAE's losses per epoch.
///
/// # Errors
/// [`ReportError::Write`] if the file cannot be written.
pub fn write_loss_csv(path: &Path, train: &[f64], val: &[f64]) -> Result<(), ReportError> {
    let err = |e: &dyn std::fmt::Display| ReportError::Write {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let mut w = csv::Writer::from_path(path).map_err(|e| err(&e))?;
    w.write_record(["epoch", "train_loss", "val_loss"])
        .map_err(|e| err(&e))?;
    for (epoch, (t, v)) in train.iter().zip(val).enumerate() {
        w.write_record([(epoch + 1).to_string(), t.to_string(), v.to_string()])
            .map_err(|e| err(&e))?;
    }
    w.flush().map_err(|e| err(&e))
}

/// One line of a multi-line plot: a mean with a band of ± one standard
/// deviation around it.
#[derive(Debug, Clone)]
pub struct Band {
    /// The legend's label.
    pub label: String,
    /// Colour of the line (the band is a light shade of it).
    pub color: RGBColor,
    /// `(x, mean, sd)` points in order.
    pub points: Vec<(f64, f64, f64)>,
}

/// The x range of `bands` (from 0 or below) and their y range with a
/// margin, every mean ± spread in it.
fn band_ranges(bands: &[Band]) -> (Range<f64>, Range<f64>) {
    let all = || bands.iter().flat_map(|b| b.points.iter());
    let x_hi = all().map(|p| p.0).fold(1.0f64, f64::max);
    let x_lo = all().map(|p| p.0).fold(x_hi, f64::min).min(0.0);
    let lo = all()
        .map(|p| p.1 - p.2)
        .filter(|v| v.is_finite())
        .fold(f64::INFINITY, f64::min);
    let hi = all()
        .map(|p| p.1 + p.2)
        .filter(|v| v.is_finite())
        .fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = if lo.is_finite() && hi.is_finite() {
        (lo, hi.max(lo + 1e-6))
    } else {
        (0.0, 1.0)
    };
    let pad = 0.05 * (hi - lo);
    (x_lo..x_hi, (lo - pad)..(hi + pad))
}

/// Each band as its shaded spread and its mean's line (labelled for the
/// legend when `labels`).
fn draw_bands<'b>(
    chart: &mut ChartContext<'_, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    bands: &[Band],
    labels: bool,
) -> DrawResult<(), BitMapBackend<'b>> {
    for band in bands {
        let shade = band.color.mix(0.2);
        let upper = band.points.iter().map(|p| (p.0, p.1 + p.2));
        let lower = band.points.iter().rev().map(|p| (p.0, p.1 - p.2));
        chart.draw_series(std::iter::once(Polygon::new(
            upper.chain(lower).collect::<Vec<_>>(),
            shade.filled(),
        )))?;
        let color = band.color;
        let series = chart.draw_series(LineSeries::new(
            band.points.iter().map(|p| (p.0, p.1)),
            color.stroke_width(2),
        ))?;
        if labels {
            series
                .label(band.label.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
        }
    }
    Ok(())
}

/// Draws bands over one axis into a 1000 × 450 PNG, with a legend.
///
/// # Errors
/// [`ReportError::Write`] if drawing or encoding fails.
pub fn plot_bands(
    path: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    bands: &[Band],
) -> Result<(), ReportError> {
    let err = |e: &dyn std::fmt::Display| ReportError::Write {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let labels = font_available();
    let (x, y) = band_ranges(bands);
    let root = BitMapBackend::new(path, (1000, 450)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut builder = ChartBuilder::on(&root);
    builder
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(80);
    if labels {
        builder.caption(title, ("sans-serif", 20));
    }
    let mut chart = builder.build_cartesian_2d(x, y).map_err(|e| err(&e))?;
    if labels {
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc(y_desc)
            .draw()
            .map_err(|e| err(&e))?;
    }
    draw_bands(&mut chart, bands, labels).map_err(|e| err(&e))?;
    if labels {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))
}

/// Points of one colour and legend entry in a scatter plot.
#[derive(Debug, Clone)]
pub struct Group {
    /// The legend's label.
    pub label: String,
    /// Their colour.
    pub color: RGBColor,
    /// `(x, y)` points.
    pub points: Vec<(f64, f64)>,
}

/// Draws labelled groups of points into an 800 × 700 PNG, with a legend.
///
/// # Errors
/// [`ReportError::Write`] if drawing or encoding fails.
pub fn plot_scatter(
    path: &Path,
    title: &str,
    axes: (&str, &str),
    groups: &[Group],
) -> Result<(), ReportError> {
    let err = |e: &dyn std::fmt::Display| ReportError::Write {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let labels = font_available();
    let all = || groups.iter().flat_map(|g| g.points.iter());
    let range = |f: fn(&(f64, f64)) -> f64| {
        let lo = all().map(f).fold(f64::INFINITY, f64::min);
        let hi = all().map(f).fold(f64::NEG_INFINITY, f64::max);
        if lo.is_finite() && hi > lo {
            let pad = 0.05 * (hi - lo);
            (lo - pad)..(hi + pad)
        } else {
            -1.0..1.0
        }
    };
    let root = BitMapBackend::new(path, (800, 700)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut builder = ChartBuilder::on(&root);
    builder
        .margin(15)
        .x_label_area_size(40)
        .y_label_area_size(60);
    if labels {
        builder.caption(title, ("sans-serif", 20));
    }
    let mut chart = builder
        .build_cartesian_2d(range(|p| p.0), range(|p| p.1))
        .map_err(|e| err(&e))?;
    if labels {
        chart
            .configure_mesh()
            .x_desc(axes.0)
            .y_desc(axes.1)
            .draw()
            .map_err(|e| err(&e))?;
    }
    for Group {
        label,
        color,
        points,
    } in groups
    {
        let color = *color;
        let series = chart
            .draw_series(
                points
                    .iter()
                    .map(move |&p| Circle::new(p, 2, color.mix(0.5).filled())),
            )
            .map_err(|e| err(&e))?;
        if labels {
            series
                .label(label.clone())
                .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
        }
    }
    if labels {
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))
}
