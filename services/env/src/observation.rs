//! The paper's observation `s_RP = (s1, s2, s3)` and the network features.
//!
//! `s3` (the paper's `z0`, the goal-space encoding) holds, for every cell in
//! sector-major order, the counter-clockwise sector distance from the end
//! effector to the cell if it is a subgoal, else -1. Because each sector has at
//! most one accessible tree cell, at most `n_c + 1` entries are set; the
//! writers below fill -1 and then visit only those.

use serde::{Deserialize, Serialize};

use crate::config::GridConfig;
use crate::grid::GridWorld;

/// `s_RP`, as recorded in trials and keyed by replay humans.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Observation {
    /// `s1`: the end effector's `[sector, ring]`.
    pub pos: [u16; 2],
    /// `s2`: the payload.
    pub payload: u8,
    /// `s3`: per cell, the CCW sector distance to it if it is a subgoal, else -1.
    pub s3: Vec<i16>,
}

impl Observation {
    /// Observes a world.
    pub fn of(world: &GridWorld) -> Self {
        let mut s3 = vec![0; world.config().cells()];
        write_s3(world, &mut s3);
        let (s, r) = world.position();
        Self {
            pos: [s, r],
            payload: world.payload(),
            s3,
        }
    }
}

impl Observation {
    /// The network features of this observation (the same vector
    /// [`write_features`] computes from the world: features depend on `s_RP`
    /// alone), e.g. for recorded trials.
    pub fn write_features(&self, config: &GridConfig, out: &mut [f32]) {
        let n_c = usize::from(config.n_c);
        let n_r = usize::from(config.n_r);
        let head = n_c + n_r + usize::from(config.p_max) + 1;
        let (onehots, s3) = out.split_at_mut(head);
        onehots.fill(0.0);
        onehots[usize::from(self.pos[0])] = 1.0;
        onehots[n_c + usize::from(self.pos[1])] = 1.0;
        onehots[n_c + n_r + usize::from(self.payload)] = 1.0;
        let scale = 1.0 / f32::from(config.n_c);
        for (dst, &v) in s3.iter_mut().zip(&self.s3) {
            *dst = if v < 0 { -1.0 } else { f32::from(v) * scale };
        }
    }
}

/// Calls `f(cell_index, ccw_distance)` for every subgoal cell.
fn for_each_subgoal(world: &GridWorld, mut f: impl FnMut(usize, u16)) {
    let config = world.config();
    let n_c = config.n_c;
    let (s_ee, _) = world.position();
    let distance = |s: u16| (s + n_c - s_ee) % n_c;
    if world.payload() > 0 {
        f(0, distance(0));
    }
    if world.payload() < config.p_max {
        for s in 0..n_c {
            let r = world.first_tree_ring(s);
            if r < config.n_r {
                f(config.cell_index(s, r), distance(s));
            }
        }
    }
}

/// Writes `s3` into `out` (length `n_c * n_r`).
pub fn write_s3(world: &GridWorld, out: &mut [i16]) {
    out.fill(-1);
    for_each_subgoal(world, |i, d| out[i] = d as i16);
}

/// Writes the network features into `out` (length
/// [`GridConfig::feature_len`](crate::GridConfig::feature_len)):
/// `onehot(sector, n_c) ++ onehot(ring, n_r) ++ onehot(payload, p_max + 1) ++ s3'`
/// with `s3' = -1` where `s3 = -1` and `s3 / n_c` elsewhere.
pub fn write_features(world: &GridWorld, out: &mut [f32]) {
    let config = world.config();
    let n_c = usize::from(config.n_c);
    let n_r = usize::from(config.n_r);
    let head = n_c + n_r + usize::from(config.p_max) + 1;
    let (s, r) = world.position();
    let (onehots, s3) = out.split_at_mut(head);
    onehots.fill(0.0);
    onehots[usize::from(s)] = 1.0;
    onehots[n_c + usize::from(r)] = 1.0;
    onehots[n_c + n_r + usize::from(world.payload())] = 1.0;
    s3.fill(-1.0);
    let scale = 1.0 / f32::from(config.n_c);
    for_each_subgoal(world, |i, d| s3[i] = f32::from(d) * scale);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Action, GridConfig, Layout};

    fn world(text: &str) -> GridWorld {
        let config = GridConfig::default();
        GridWorld::new(config, &Layout::from_json(&config, text).unwrap())
    }

    #[test]
    fn s3_marks_accessible_trees_with_their_ccw_distance() {
        // Sector 1 ring 0 (accessible), sector 3 ring 1 behind ring 0 (shadowed
        // by sector 3 ring 0), sector 6 ring 2 (accessible: nothing inside it).
        let w = world(
            r#"{"trees": [[0,0,0],[2,0,0],[0,0,0],[1,3,0],[0,0,0],[0,0,0],[0,0,4],[0,0,0]]}"#,
        );
        let obs = Observation::of(&w);
        assert_eq!(obs.pos, [0, 0]);
        assert_eq!(obs.payload, 0);
        let mut want = vec![-1i16; 24];
        want[3] = 1; // (1,0)
        want[9] = 3; // (3,0)
        want[20] = 6; // (6,2)
        assert_eq!(obs.s3, want, "storage is not a subgoal with payload 0");
    }

    #[test]
    fn distances_are_relative_to_the_end_effector_and_storage_joins_when_carrying() {
        let mut w = world(
            r#"{"trees": [[0,0,0],[2,0,0],[0,0,0],[1,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0]]}"#,
        );
        w.step(Action::Left).unwrap(); // cut 2 at (1,0)
        let obs = Observation::of(&w);
        assert_eq!(obs.payload, 2);
        let mut want = vec![-1i16; 24];
        want[0] = 7; // storage, (0 - 1) mod 8
        want[9] = 2; // (3,0)
        assert_eq!(obs.s3, want);
    }

    #[test]
    fn full_payload_turns_trees_into_non_subgoals() {
        let mut w = world(
            r#"{"trees": [[0,0,0],[4,0,0],[0,0,0],[1,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0]]}"#,
        );
        w.step(Action::Left).unwrap(); // payload 4 = p_max
        let obs = Observation::of(&w);
        let mut want = vec![-1i16; 24];
        want[0] = 7;
        assert_eq!(obs.s3, want);
    }

    #[test]
    fn features_are_the_onehots_and_scaled_s3() {
        let mut w = world(
            r#"{"trees": [[0,0,0],[2,0,0],[0,0,0],[1,0,0],[0,0,0],[0,0,0],[0,0,0],[0,0,0]]}"#,
        );
        w.step(Action::Left).unwrap();
        w.step(Action::Front).unwrap(); // (1,1), payload 2
        let mut f = vec![9.0f32; 40];
        write_features(&w, &mut f);
        let mut want = [0.0f32; 16];
        want[1] = 1.0; // sector 1
        want[8 + 1] = 1.0; // ring 1
        want[8 + 3 + 2] = 1.0; // payload 2
        assert_eq!(&f[..16], &want[..]);
        let s3 = Observation::of(&w).s3;
        for (i, &v) in s3.iter().enumerate() {
            let expect = if v < 0 { -1.0 } else { f32::from(v) / 8.0 };
            assert_eq!(f[16 + i], expect, "cell {i}");
        }
        assert_eq!(f[16], 7.0 / 8.0);
        let mut from_obs = vec![0.0f32; 40];
        Observation::of(&w).write_features(w.config(), &mut from_obs);
        assert_eq!(from_obs, f, "features are a function of s_RP");
    }
}
