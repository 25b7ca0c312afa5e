//! Pictures of the grid for `render_mode="rgb_array"`: the web page's
//! drawing (`web/js/grid.js`) rasterised — the same geometry (sector 0, the
//! storage, at the top; "left" counter-clockwise), the same colours per
//! cell kind, trees as dots, shadowed cells hatched, the arm from the base
//! to the head, and the head orange when full.

use numpy::{PyArray3, PyArrayMethods};
use pyo3::prelude::*;
use tandem_env::{CellKind, GridWorld};

use crate::error::value_error;

type Rgb = [u8; 3];

const fn hex(v: u32) -> Rgb {
    [(v >> 16) as u8, (v >> 8) as u8, v as u8]
}

const BACKGROUND: Rgb = hex(0xffffff);
const LINE: Rgb = hex(0xc9c5ba);
const HATCH: Rgb = hex(0xa9a7a0);
const ARM: Rgb = hex(0x34444c);
const HEAD: Rgb = hex(0xf0b429);
const HEAD_FULL: Rgb = hex(0xc0501f);

/// The page's fill of a cell kind.
fn fill(kind: CellKind) -> Rgb {
    match kind {
        CellKind::Empty => hex(0xfaf8f3),
        CellKind::Storage => hex(0xd4e3f2),
        CellKind::Subgoal => hex(0xcfe8c8),
        CellKind::Shadowed => hex(0xe3e1da),
        CellKind::Full => hex(0xf1cdb8),
    }
}

/// The page's ink of the trees in a cell of a kind.
fn tree_ink(kind: CellKind) -> Rgb {
    match kind {
        CellKind::Subgoal => hex(0x2f6b2f),
        CellKind::Shadowed => hex(0x8d9a8a),
        CellKind::Full => hex(0x9a4a20),
        CellKind::Empty | CellKind::Storage => hex(0x555555),
    }
}

/// The page's geometry at one size: the centre, the base's radius, a ring's
/// width and a sector's angle.
struct Geometry {
    c: f64,
    r0: f64,
    ring: f64,
    step: f64,
    scale: f64,
}

impl Geometry {
    fn new(size: usize, n_c: u16, n_r: u16) -> Self {
        let size = size as f64;
        let r0 = size * 0.13;
        Self {
            c: size / 2.0,
            r0,
            ring: (size * 0.44 - r0) / f64::from(n_r),
            step: std::f64::consts::TAU / f64::from(n_c),
            scale: size / 468.0,
        }
    }

    fn angle(&self, sector: f64) -> f64 {
        -std::f64::consts::FRAC_PI_2 - sector * self.step
    }

    fn centre(&self, sector: u16, ring: u16) -> (f64, f64) {
        let rad = self.r0 + (f64::from(ring) + 0.5) * self.ring;
        let a = self.angle(f64::from(sector));
        (self.c + rad * a.cos(), self.c + rad * a.sin())
    }
}

/// The cell kinds' names, in code order.
#[pyfunction]
pub fn cell_kinds() -> Vec<String> {
    CellKind::ALL
        .iter()
        .map(|k| {
            serde_json::to_value(k)
                .ok()
                .and_then(|v| v.as_str().map(str::to_owned))
                .unwrap_or_default()
        })
        .collect()
}

/// Distance from `p` to the segment `a`–`b`.
fn segment_distance(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len2 = dx * dx + dy * dy;
    let t = if len2 == 0.0 {
        0.0
    } else {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / len2).clamp(0.0, 1.0)
    };
    (p.0 - a.0 - t * dx).hypot(p.1 - a.1 - t * dy)
}

/// The colour of one pixel.
fn pixel(world: &GridWorld, g: &Geometry, x: f64, y: f64, head: (f64, f64)) -> Rgb {
    let config = world.config();
    let (dx, dy) = (x - g.c, y - g.c);
    let rad = dx.hypot(dy);
    let head_r = 15.0 * g.scale;
    let to_head = (x - head.0).hypot(y - head.1);
    if to_head <= head_r {
        return if to_head > head_r - 3.0 * g.scale {
            ARM
        } else if world.payload() >= config.p_max {
            HEAD_FULL
        } else {
            HEAD
        };
    }
    if rad <= g.r0 * 0.62 || segment_distance((x, y), (g.c, g.c), head) <= 3.5 * g.scale {
        return ARM;
    }
    let outer = g.r0 + f64::from(config.n_r) * g.ring;
    if rad < g.r0 || rad >= outer {
        return BACKGROUND;
    }
    // Sector s is centred at angle(s); the nearest centre names the sector.
    let turns = (-std::f64::consts::FRAC_PI_2 - dy.atan2(dx)) / g.step;
    let sector = turns.round().rem_euclid(f64::from(config.n_c)) as u16;
    let ring_f = (rad - g.r0) / g.ring;
    let ring = (ring_f as u16).min(config.n_r - 1);
    // Borders: one pixel wide along rings and sector edges.
    let across = (turns - turns.round()).abs() * g.step * rad;
    let along = (ring_f - ring_f.round()).abs() * g.ring;
    if across > g.step * rad / 2.0 - 0.75 || along < 0.75 {
        return LINE;
    }
    let kind = world.cell_kind(sector, ring);
    let trees = world.trees_at(sector, ring);
    if trees > 0 {
        let (cx, cy) = g.centre(sector, ring);
        let shown = trees.min(6);
        let spread = if shown == 1 { 0.0 } else { 11.0 * g.scale };
        for k in 0..shown {
            let a = f64::from(k) / f64::from(shown) * std::f64::consts::TAU;
            let (tx, ty) = (cx + spread * a.cos(), cy + spread * a.sin() * 0.7);
            if (x - tx).hypot(y - ty) <= 5.0 * g.scale {
                return tree_ink(kind);
            }
        }
    }
    if kind == CellKind::Shadowed && ((x + y) / (7.0 * g.scale)).fract() < 0.15 {
        return HATCH;
    }
    fill(kind)
}

/// An `size × size × 3` RGB picture of the world.
pub fn rgb<'py>(
    py: Python<'py>,
    world: &GridWorld,
    size: usize,
) -> PyResult<Bound<'py, PyArray3<u8>>> {
    if !(32..=4096).contains(&size) {
        return Err(value_error(format!(
            "a picture of {size} pixels: take 32 to 4096"
        )));
    }
    let config = world.config();
    let g = Geometry::new(size, config.n_c, config.n_r);
    let (s, r) = world.position();
    let head = g.centre(s, r);
    let mut data = vec![0u8; size * size * 3];
    for (i, px) in data.chunks_exact_mut(3).enumerate() {
        let (x, y) = ((i % size) as f64 + 0.5, (i / size) as f64 + 0.5);
        px.copy_from_slice(&pixel(world, &g, x, y, head));
    }
    let flat = numpy::PyArray1::from_vec(py, data);
    flat.reshape([size, size, 3])
}
