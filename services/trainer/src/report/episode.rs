//! A played or planned episode drawn as the hierarchy sees it (the paper's
//! `fig:pp_EM`, `fig:exa1_EM_fig` and `fig:exa2_EM_fig`): the region's
//! cells around the base in top view, metres, each cell's key point, the
//! envelope of manipulation through them, the trees, the head's real path
//! along π_MA's trajectories, the clusters as yellow rectangles, and the
//! crane at its first cut.

use std::path::Path;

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
    let labels = font_available();
    let grid = *start.config();
    let width = site.ring_radius(1.min(grid.n_r - 1)) - site.ring_radius(0);
    let width = if grid.n_r > 1 { width } else { 2.0 };
    let inner = site.ring_radius(0) - width / 2.0;
    let outer = inner + width * f64::from(grid.n_r);
    let lim = outer + 0.8;
    let root = BitMapBackend::new(path, (900, 960)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut builder = ChartBuilder::on(&root);
    builder.margin(20);
    if labels {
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
    let sweep = site.machine().region.sweep;
    let step = sweep / f64::from(grid.n_c);
    let arc = |radius: f64, from: f64, to: f64| {
        (0..=60).map(move |k| {
            let a = from + (to - from) * f64::from(k) / 60.0;
            rotate(radius * a.cos(), radius * a.sin())
        })
    };
    let line = RGBColor(200, 196, 186);
    // Cells: ring edges and sector edges.
    for r in 0..=grid.n_r {
        let radius = inner + width * f64::from(r);
        chart
            .draw_series(LineSeries::new(
                arc(radius, -step / 2.0, sweep - step / 2.0),
                line,
            ))
            .map_err(|e| err(&e))?;
    }
    for s in 0..grid.n_c {
        let a = (f64::from(s) - 0.5) * step;
        let edge = [
            rotate(inner * a.cos(), inner * a.sin()),
            rotate(outer * a.cos(), outer * a.sin()),
        ];
        chart
            .draw_series(LineSeries::new(edge, line))
            .map_err(|e| err(&e))?;
    }
    // The envelope of manipulation through each ring's key points.
    let envelope = RGBColor(90, 150, 210);
    for r in 0..grid.n_r {
        chart
            .draw_series(DashedLineSeries::new(
                arc(site.ring_radius(r), 0.0, sweep),
                6,
                4,
                envelope.stroke_width(1),
            ))
            .map_err(|e| err(&e))?;
    }
    // Clusters: yellow rectangles around the key points of their cells.
    for (k, c) in episode.clusters.iter().enumerate() {
        let points: Vec<(f64, f64)> = c
            .cells
            .iter()
            .map(|cell| {
                let p = site.key_point(cell.sector, cell.ring);
                rotate(p.x, p.y)
            })
            .collect();
        if points.is_empty() {
            continue;
        }
        let pad = 0.7;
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
        chart
            .draw_series([Rectangle::new(corners, yellow.mix(0.3).filled())])
            .map_err(|e| err(&e))?;
        chart
            .draw_series([Rectangle::new(
                corners,
                RGBColor(220, 160, 0).stroke_width(2),
            )])
            .map_err(|e| err(&e))?;
        if labels {
            let text = format!(
                "C{}: {} trees, {:.1} s, R {}",
                k + 1,
                c.trees,
                c.time_s,
                c.reward
            );
            chart
                .draw_series([Text::new(
                    text,
                    (x0 - pad, y1 + pad + 0.35),
                    ("sans-serif", 14),
                )])
                .map_err(|e| err(&e))?;
        }
    }
    // Key points, the storage and the trees at the start.
    for s in 0..grid.n_c {
        for r in 0..grid.n_r {
            let p = site.key_point(s, r);
            let (x, y) = rotate(p.x, p.y);
            let trees = start.trees_at(s, r);
            if (s, r) == (0, 0) {
                chart
                    .draw_series([Rectangle::new(
                        [(x - 0.35, y - 0.35), (x + 0.35, y + 0.35)],
                        envelope.filled(),
                    )])
                    .map_err(|e| err(&e))?;
                if labels {
                    chart
                        .draw_series([Text::new("storage", (x - 0.5, y - 0.5), ("sans-serif", 13))])
                        .map_err(|e| err(&e))?;
                }
            } else if trees > 0 {
                chart
                    .draw_series([Circle::new((x, y), 9, RGBColor(60, 140, 60).filled())])
                    .map_err(|e| err(&e))?;
                if labels {
                    chart
                        .draw_series([Text::new(
                            trees.to_string(),
                            (x + 0.25, y + 0.45),
                            ("sans-serif", 14),
                        )])
                        .map_err(|e| err(&e))?;
                }
            }
            chart
                .draw_series([Circle::new((x, y), 2, BLACK.filled())])
                .map_err(|e| err(&e))?;
        }
    }
    // The head's path: every step's trajectory, coloured by cluster.
    let cluster_of = |i: usize| {
        episode
            .clusters
            .iter()
            .position(|c| (c.first_step..=c.last_step).contains(&i))
            .unwrap_or(0)
    };
    for (i, s) in episode.steps.iter().enumerate() {
        if s.from == s.to {
            continue;
        }
        let colour = PALETTE[cluster_of(i) % PALETTE.len()];
        let t = site.trajectory(s.from, s.to);
        let path: Vec<(f64, f64)> = t.samples(24).iter().map(|p| ground(site, &p.q)).collect();
        chart
            .draw_series(LineSeries::new(path.clone(), colour.stroke_width(2)))
            .map_err(|e| err(&e))?;
        if let Some(&end) = path.last() {
            chart
                .draw_series([Circle::new(end, 4, colour.filled())])
                .map_err(|e| err(&e))?;
        }
    }
    // The crane at its first cut (or at the start): base, boom, stick, head.
    let first_cut = episode
        .steps
        .iter()
        .find(|s| matches!(s.operation, Operation::Cut { .. }))
        .map_or((0, 0), |s| s.to);
    let q = site.pose(first_cut.0, first_cut.1);
    let crane = site.machine().crane;
    let (pin, _) = crane.planar_links(q[1], q[2]);
    let along = |radius: f64| rotate(radius * q[0].cos(), radius * q[0].sin());
    let foot = along(crane.boom_foot_offset);
    let pin = along(crane.boom_foot_offset + pin.x);
    let head = ground(site, &q);
    let arm = RGBColor(52, 68, 76);
    chart
        .draw_series([Circle::new((0.0, 0.0), 22, arm.filled())])
        .map_err(|e| err(&e))?;
    chart
        .draw_series(LineSeries::new([foot, pin], arm.stroke_width(7)))
        .map_err(|e| err(&e))?;
    chart
        .draw_series(LineSeries::new(
            [pin, head],
            RGBColor(85, 101, 109).stroke_width(5),
        ))
        .map_err(|e| err(&e))?;
    chart
        .draw_series([Circle::new(head, 7, RGBColor(240, 180, 41).filled())])
        .map_err(|e| err(&e))?;
    if labels {
        chart
            .draw_series([Text::new(
                "key points · - - envelope E^M · yellow: clusters · the crane at its first cut",
                (-lim + 0.2, -lim + 0.3),
                ("sans-serif", 13),
            )])
            .map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))
}
