//! A played or planned episode drawn as the hierarchy sees it (the paper's
//! `fig:pp_EM`, `fig:exa1_EM_fig` and `fig:exa2_EM_fig`): the region's
//! cells around the base in top view, metres, each cell's key point, the
//! envelope of manipulation through them, the trees, the head's real path
//! along π_MA's trajectories, the clusters as yellow rectangles, and the
//! crane at its first cut.

use std::path::Path;

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;
use tandem_env::arm::{Joints, Site};
use tandem_env::{GridWorld, Operation, OptionPlan};

use super::{PALETTE, ReportError, font_available};

/// Ground position of a pose's head in the figure's frame: sector 0 up,
/// `left` (counter-clockwise) to the left, as on the page.
fn ground(site: &Site, q: &Joints) -> (f64, f64) {
    let p = site.machine().crane.forward(q);
    rotate(p.x, p.y)
}

/// Turns the machine's frame (slew 0 along +x) so slew 0 points up.
fn rotate(x: f64, y: f64) -> (f64, f64) {
    (-y, x)
}

/// The chart every part of the figure is drawn on (metres both ways).
type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// What drawing one part gives back.
type Drawn = DrawResult<(), BitMapBackend<'static>>;

/// What the figure draws from: the episode, where it starts, the site it
/// plays on and its cells' bounds.
struct Figure<'a> {
    start: &'a GridWorld,
    site: &'a Site,
    episode: &'a OptionPlan,
    /// Whether text can be drawn (a font is available).
    labels: bool,
    /// The inner edge of the first ring and each ring's width, in metres.
    inner: f64,
    width: f64,
    /// The region's sweep and one sector's angle, in radians.
    sweep: f64,
    step: f64,
}

/// The colour of the envelope of manipulation (and the storage).
const ENVELOPE: RGBColor = RGBColor(90, 150, 210);

impl<'a> Figure<'a> {
    fn new(start: &'a GridWorld, site: &'a Site, episode: &'a OptionPlan) -> Self {
        let grid = *start.config();
        let width = site.ring_radius(1.min(grid.n_r - 1)) - site.ring_radius(0);
        let width = if grid.n_r > 1 { width } else { 2.0 };
        let sweep = site.machine().region.sweep;
        Self {
            start,
            site,
            episode,
            labels: font_available(),
            inner: site.ring_radius(0) - width / 2.0,
            width,
            sweep,
            step: sweep / f64::from(grid.n_c),
        }
    }

    fn grid(&self) -> tandem_env::GridConfig {
        *self.start.config()
    }

    /// The outer edge of the last ring.
    fn outer(&self) -> f64 {
        self.inner + self.width * f64::from(self.grid().n_r)
    }

    /// The ring edges and sector edges, and the envelope of manipulation
    /// through each ring's key points.
    fn cells(&self, chart: &mut Chart) -> Drawn {
        let grid = self.grid();
        let line = RGBColor(200, 196, 186);
        for r in 0..=grid.n_r {
            let radius = self.inner + self.width * f64::from(r);
            let edge = arc(radius, -self.step / 2.0, self.sweep - self.step / 2.0);
            chart.draw_series(LineSeries::new(edge, line))?;
        }
        let (inner, outer) = (self.inner, self.outer());
        for s in 0..grid.n_c {
            let a = (f64::from(s) - 0.5) * self.step;
            let edge = [
                rotate(inner * a.cos(), inner * a.sin()),
                rotate(outer * a.cos(), outer * a.sin()),
            ];
            chart.draw_series(LineSeries::new(edge, line))?;
        }
        for r in 0..grid.n_r {
            chart.draw_series(DashedLineSeries::new(
                arc(self.site.ring_radius(r), 0.0, self.sweep),
                6,
                4,
                ENVELOPE.stroke_width(1),
            ))?;
        }
        Ok(())
    }

    /// Each cluster as a yellow rectangle around its cells' key points.
    fn clusters(&self, chart: &mut Chart) -> Drawn {
        let pad = 0.7;
        for (k, c) in self.episode.clusters.iter().enumerate() {
            let points: Vec<(f64, f64)> = c
                .cells
                .iter()
                .map(|cell| {
                    let p = self.site.key_point(cell.sector, cell.ring);
                    rotate(p.x, p.y)
                })
                .collect();
            if points.is_empty() {
                continue;
            }
            let (x0, x1, y0, y1) = points.iter().fold(
                (
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                    f64::INFINITY,
                    f64::NEG_INFINITY,
                ),
                |(a, b, c, d), &(x, y)| (a.min(x), b.max(x), c.min(y), d.max(y)),
            );
            let corners = [(x0 - pad, y0 - pad), (x1 + pad, y1 + pad)];
            let yellow = RGBColor(250, 215, 60);
            chart.draw_series([Rectangle::new(corners, yellow.mix(0.3).filled())])?;
            chart.draw_series([Rectangle::new(
                corners,
                RGBColor(220, 160, 0).stroke_width(2),
            )])?;
            if self.labels {
                let text = format!(
                    "C{}: {} trees, {:.1} s, R {}",
                    k + 1,
                    c.trees,
                    c.time_s,
                    c.reward
                );
                let at = (x0 - pad, y1 + pad + 0.35);
                chart.draw_series([Text::new(text, at, ("sans-serif", 14))])?;
            }
        }
        Ok(())
    }

    /// Every cell's key point, the storage, and the trees at the start.
    fn key_points(&self, chart: &mut Chart) -> Drawn {
        let grid = self.grid();
        for s in 0..grid.n_c {
            for r in 0..grid.n_r {
                let p = self.site.key_point(s, r);
                let (x, y) = rotate(p.x, p.y);
                let trees = self.start.trees_at(s, r);
                if (s, r) == (0, 0) {
                    let square = [(x - 0.35, y - 0.35), (x + 0.35, y + 0.35)];
                    chart.draw_series([Rectangle::new(square, ENVELOPE.filled())])?;
                    if self.labels {
                        let at = (x - 0.5, y - 0.5);
                        chart.draw_series([Text::new("storage", at, ("sans-serif", 13))])?;
                    }
                } else if trees > 0 {
                    chart.draw_series([Circle::new((x, y), 9, RGBColor(60, 140, 60).filled())])?;
                    if self.labels {
                        let at = (x + 0.25, y + 0.45);
                        chart.draw_series([Text::new(
                            trees.to_string(),
                            at,
                            ("sans-serif", 14),
                        )])?;
                    }
                }
                chart.draw_series([Circle::new((x, y), 2, BLACK.filled())])?;
            }
        }
        Ok(())
    }

    /// The head's path: every step's trajectory, coloured by its cluster.
    fn head_path(&self, chart: &mut Chart) -> Drawn {
        let cluster_of = |i: usize| {
            self.episode
                .clusters
                .iter()
                .position(|c| (c.first_step..=c.last_step).contains(&i))
                .unwrap_or(0)
        };
        for (i, s) in self.episode.steps.iter().enumerate() {
            if s.from == s.to {
                continue;
            }
            let colour = PALETTE[cluster_of(i) % PALETTE.len()];
            let t = self.site.trajectory(s.from, s.to);
            let path: Vec<(f64, f64)> = t
                .samples(24)
                .iter()
                .map(|p| ground(self.site, &p.q))
                .collect();
            chart.draw_series(LineSeries::new(path.clone(), colour.stroke_width(2)))?;
            if let Some(&end) = path.last() {
                chart.draw_series([Circle::new(end, 4, colour.filled())])?;
            }
        }
        Ok(())
    }

    /// The crane at its first cut (or at the start): base, boom, stick, head.
    fn crane(&self, chart: &mut Chart) -> Drawn {
        let first_cut = self
            .episode
            .steps
            .iter()
            .find(|s| matches!(s.operation, Operation::Cut { .. }))
            .map_or((0, 0), |s| s.to);
        let q = self.site.pose(first_cut.0, first_cut.1);
        let crane = self.site.machine().crane;
        let (pin, _) = crane.planar_links(q[1], q[2]);
        let along = |radius: f64| rotate(radius * q[0].cos(), radius * q[0].sin());
        let foot = along(crane.boom_foot_offset);
        let pin = along(crane.boom_foot_offset + pin.x);
        let head = ground(self.site, &q);
        let arm = RGBColor(52, 68, 76);
        chart.draw_series([Circle::new((0.0, 0.0), 22, arm.filled())])?;
        chart.draw_series(LineSeries::new([foot, pin], arm.stroke_width(7)))?;
        chart.draw_series(LineSeries::new(
            [pin, head],
            RGBColor(85, 101, 109).stroke_width(5),
        ))?;
        chart.draw_series([Circle::new(head, 7, RGBColor(240, 180, 41).filled())])?;
        Ok(())
    }

    /// Every part, then the legend in the corner at `-lim`.
    fn draw(&self, chart: &mut Chart, lim: f64) -> Drawn {
        self.cells(chart)?;
        self.clusters(chart)?;
        self.key_points(chart)?;
        self.head_path(chart)?;
        self.crane(chart)?;
        if self.labels {
            chart.draw_series([Text::new(
                "key points · - - envelope E^M · yellow: clusters · the crane at its first cut",
                (-lim + 0.2, -lim + 0.3),
                ("sans-serif", 13),
            )])?;
        }
        Ok(())
    }
}

/// Points along the arc of `radius` from angle `from` to `to`.
fn arc(radius: f64, from: f64, to: f64) -> impl Iterator<Item = (f64, f64)> + Clone {
    (0..=60).map(move |k| {
        let a = from + (to - from) * f64::from(k) / 60.0;
        rotate(radius * a.cos(), radius * a.sin())
    })
}

/// Draws `episode`, played from `start` on `site`, into a PNG.
///
/// # Errors
/// [`ReportError::Write`] if drawing or encoding fails.
pub fn plot_episode(
    path: &Path,
    title: &str,
    start: &GridWorld,
    site: &Site,
    episode: &OptionPlan,
) -> Result<(), ReportError> {
    let err = |e: &dyn std::fmt::Display| ReportError::Write {
        path: path.display().to_string(),
        message: e.to_string(),
    };
    let figure = Figure::new(start, site, episode);
    let lim = figure.outer() + 0.8;
    let root = BitMapBackend::new(path, (900, 960)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut builder = ChartBuilder::on(&root);
    builder.margin(20);
    if figure.labels {
        let caption = format!(
            "{title}: return {}, {} steps, {:.1} s of machine time, {} cluster(s)",
            episode.return_,
            episode.steps.len(),
            episode.time_s,
            episode.clusters.len()
        );
        builder.caption(caption, ("sans-serif", 18));
    }
    let mut chart = builder
        .build_cartesian_2d(-lim..lim, -lim..lim)
        .map_err(|e| err(&e))?;
    figure.draw(&mut chart, lim).map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))
}
