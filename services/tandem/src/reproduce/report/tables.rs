//! The report's cells: its CSV files, numbers as text, and mean ± SD
//! bands over seeds for its figures.

use std::path::Path;

use anyhow::{Context, Result};
use tandem_proto::v1::JobProgress;
use tandem_trainer::report::{Band, RGBColor};

use crate::reproduce::stats::mean_sd;

/// A CSV file under the report.
pub(super) struct Csv {
    writer: csv::Writer<std::fs::File>,
    path: String,
}

impl Csv {
    pub(super) fn create(dir: &Path, name: &str, header: &[&str]) -> Result<Self> {
        let path = dir.join(name);
        let mut writer = csv::Writer::from_path(&path)
            .with_context(|| format!("creating {}", path.display()))?;
        writer.write_record(header)?;
        Ok(Self {
            writer,
            path: path.display().to_string(),
        })
    }

    pub(super) fn row<I: IntoIterator<Item = String>>(&mut self, fields: I) -> Result<()> {
        self.writer
            .write_record(fields.into_iter().collect::<Vec<_>>())
            .with_context(|| format!("writing {}", self.path))
    }

    /// One row per update of a training curve: `lead` (which run it is),
    /// then the step, the mean reward and the success rate.
    pub(super) fn curve(&mut self, lead: &[String], curve: &[JobProgress]) -> Result<()> {
        for p in curve {
            let point = [p.step.to_string(), num(p.mean_reward), num(p.spr)];
            self.row(lead.iter().cloned().chain(point))?;
        }
        Ok(())
    }

    pub(super) fn finish(mut self) -> Result<()> {
        self.writer
            .flush()
            .with_context(|| format!("writing {}", self.path))
    }
}

/// A number for a CSV cell or a table (NaN: empty).
pub(super) fn num(v: f64) -> String {
    if v.is_nan() {
        String::new()
    } else {
        format!("{v}")
    }
}

/// [`num`] of a number that may be missing.
pub(super) fn opt(v: Option<f64>) -> String {
    v.map_or_else(String::new, num)
}

/// Mean and SD over seeds of curves with the same update schedule.
pub(super) fn band(
    label: &str,
    color: RGBColor,
    curves: &[&[JobProgress]],
    f: fn(&JobProgress) -> f64,
) -> Band {
    let len = curves.iter().map(|c| c.len()).min().unwrap_or(0);
    let points = (0..len)
        .map(|i| {
            let ys: Vec<f64> = curves.iter().map(|c| f(&c[i])).collect();
            let (m, s) = mean_sd(&ys);
            (curves[0][i].step as f64, m, s)
        })
        .collect();
    Band {
        label: label.to_owned(),
        color,
        points,
    }
}

/// Text for a Markdown table cell (a `|` would end the cell).
pub(super) fn cell(text: &str) -> String {
    text.replace('|', "\\|")
}

/// An action sequence, space-separated.
pub(super) fn sequence(v: &[i8]) -> String {
    v.iter().map(i8::to_string).collect::<Vec<_>>().join(" ")
}
