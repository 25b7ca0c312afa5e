//! Draws the radial grid as text, for `tandem env play`.
//!
//! Each character of a disc is mapped back to polar coordinates and so to its
//! cell (terminal cells are about twice as tall as wide, hence the x scale of
//! 2). Sector 0 starts at the 3 o'clock direction and sectors grow
//! counter-clockwise, as `left` does. Each cell's label sits at its centre:
//! `S` storage, `@` the end effector, a digit for trees (`T` accessible,
//! `x` an obstacle because the head is full, `%` shadowed under the arm).

use std::f64::consts::TAU;

use tandem_env::GridWorld;

/// Radius of the machine's base, in character rows.
const BASE: f64 = 2.5;

/// The kind of a character of the drawing, which the player colours.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ink {
    /// Background, boundaries and the base.
    Plain,
    /// The end effector's cell.
    EndEffector,
    /// Trees that are a subgoal now.
    Subgoal,
    /// Trees that block: an obstacle or shadowed under the arm.
    Blocked,
    /// The storage cell.
    Storage,
}

/// A drawn frame: rows of characters with their ink.
pub type Frame = Vec<Vec<(char, Ink)>>;

/// Draws the world; `ring_width` is the width of a ring in rows.
pub fn draw(world: &GridWorld, ring_width: f64) -> Frame {
    let config = world.config();
    let (n_c, n_r) = (f64::from(config.n_c), f64::from(config.n_r));
    let radius = BASE + n_r * ring_width;
    // Odd sizes put the base on a character, so the 0° and 180° lines are drawn.
    let half = radius.ceil() as usize;
    let (rows, cols) = (2 * half + 1, 4 * half + 1);
    let (cy, cx) = (half as f64, 2.0 * half as f64);
    let (ee_s, ee_r) = world.position();
    let mut frame = vec![vec![(' ', Ink::Plain); cols]; rows];
    for (y, row) in frame.iter_mut().enumerate() {
        for (x, px) in row.iter_mut().enumerate() {
            let dx = (x as f64 - cx) / 2.0;
            let dy = cy - y as f64;
            let rho = dx.hypot(dy);
            if rho <= BASE - 1.0 {
                *px = ('o', Ink::Plain);
                continue;
            }
            if rho < BASE || rho > radius {
                continue;
            }
            let theta = dy.atan2(dx).rem_euclid(TAU);
            let sector_f = theta / TAU * n_c;
            let ring_f = (rho - BASE) / ring_width;
            let (s, r) = (
                sector_f as u16 % config.n_c,
                (ring_f as u16).min(config.n_r - 1),
            );
            // Distances to the nearest boundaries, in rows, so lines stay one
            // character thick at every radius.
            let to_sector_edge = sector_f.fract().min(1.0 - sector_f.fract()) * TAU / n_c * rho;
            let to_ring_edge = (ring_f - ring_f.round()).abs() * ring_width;
            let on_edge = to_sector_edge < 0.5 || to_ring_edge < 0.5;
            *px = if on_edge {
                ('.', Ink::Plain)
            } else if (s, r) == (ee_s, ee_r) {
                (':', Ink::EndEffector)
            } else {
                (' ', Ink::Plain)
            };
        }
    }
    for s in 0..config.n_c {
        for r in 0..config.n_r {
            let theta = (f64::from(s) + 0.5) / n_c * TAU;
            let rho = BASE + (f64::from(r) + 0.5) * ring_width;
            let y = (cy - rho * theta.sin()).round() as usize;
            let x = (cx + 2.0 * rho * theta.cos()).round() as usize;
            let (label, ink) = label(world, s, r);
            let start = x.saturating_sub(label.len() / 2);
            for (i, ch) in label.chars().enumerate() {
                if let Some(px) = frame.get_mut(y).and_then(|row| row.get_mut(start + i)) {
                    *px = (ch, ink);
                }
            }
        }
    }
    frame
}

fn label(world: &GridWorld, s: u16, r: u16) -> (String, Ink) {
    let trees = world.trees_at(s, r);
    let here = world.position() == (s, r);
    let mut text = String::new();
    let mut ink = Ink::Plain;
    if (s, r) == (0, 0) {
        text.push('S');
        ink = Ink::Storage;
    }
    if trees > 0 {
        let (mark, tree_ink) = if world.is_subgoal(s, r) {
            ('T', Ink::Subgoal)
        } else if world.arm_blocked(s, r) {
            ('%', Ink::Blocked)
        } else {
            ('x', Ink::Blocked)
        };
        text.push(mark);
        text.push_str(&trees.to_string());
        ink = tree_ink;
    }
    if here {
        text.insert(0, '@');
        ink = Ink::EndEffector;
    }
    (text, ink)
}

/// The frame as plain lines (tests, and the reproduction report's drawings).
pub fn to_lines(frame: &Frame) -> Vec<String> {
    frame
        .iter()
        .map(|row| {
            row.iter()
                .map(|&(c, _)| c)
                .collect::<String>()
                .trim_end()
                .to_owned()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use tandem_env::{Action, GridConfig, Layout};

    #[test]
    fn labels_show_storage_trees_and_the_end_effector() {
        let config = GridConfig::default();
        let layout = Layout::from_json(
            &config,
            r#"{"trees": [[0,0,0],[2,0,0],[0,0,0],[1,3,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0]]}"#,
        )
        .unwrap();
        let mut world = GridWorld::new(config, &layout);
        let text = to_lines(&draw(&world, 4.0)).join("\n");
        assert!(text.contains("@S"), "{text}");
        assert!(text.contains("T2"), "{text}");
        assert!(text.contains("T1"), "{text}");
        assert!(text.contains("%3"), "shadowed trees behind (3,0): {text}");
        world.step(Action::Left).unwrap();
        let text = to_lines(&draw(&world, 4.0)).join("\n");
        assert!(text.contains('@') && !text.contains("@S"), "{text}");
        assert!(!text.contains("T2"), "the cell was cut: {text}");
    }
}
