//! The machine at one base location: the crane, the operation region it
//! divides into cells, the key point `E_i` of every cell, and the times of
//! the operations inside a cell.

use std::f64::consts::PI;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::ArmError;
use super::crane::{CraneConfig, Joints};
use super::trajectory::Trajectory;
use crate::GridConfig;

/// How the operation region around the base maps onto the grid's rings.
///
/// The paper bounds the region by the end effector's minimum and maximum
/// reach around the base (`CfM_arm`); that is the default here: the band the
/// crane reaches at the felling height, less a margin at each end, divided
/// into the grid's `n_r` rings. An explicit `inner_radius` and `ring_width`
/// place the rings instead, and a ring the crane cannot reach is refused.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RegionConfig {
    /// Ground radius of ring 0's inner edge, metres (absent: the crane's
    /// minimum reach plus `margin`).
    pub inner_radius: Option<f64>,
    /// Radial width of a ring, metres (absent: the reach band divided by
    /// `n_r`).
    pub ring_width: Option<f64>,
    /// Metres kept clear of the reach limits when the region is derived.
    pub margin: f64,
    /// The angle all sectors span together, radians (`2π`: the whole
    /// circle); sector `s`'s key point is at `s · sweep / n_c`, sector 0
    /// (the storage's) at slew 0, counter-clockwise = `left`.
    pub sweep: f64,
}

impl Default for RegionConfig {
    fn default() -> Self {
        Self {
            inner_radius: None,
            ring_width: None,
            margin: 0.25,
            sweep: 2.0 * PI,
        }
    }
}

/// The machine: crane, region and operation times.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct MachineConfig {
    /// The crane.
    pub crane: CraneConfig,
    /// The region.
    pub region: RegionConfig,
    /// The operation times of O2.
    pub operations: OperationTimes,
}

/// How long O2 takes inside a cell (assumptions of the machine class: an
/// accumulating felling head cuts and grabs a stem in about two seconds and
/// lays a bunch down in about four).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OperationTimes {
    /// Seconds to cut and grab one tree.
    pub cut_per_tree: f64,
    /// Seconds to deposit the head's bunch at storage.
    pub deposit: f64,
}

impl Default for OperationTimes {
    fn default() -> Self {
        Self {
            cut_per_tree: 2.0,
            deposit: 4.0,
        }
    }
}

impl MachineConfig {
    /// Ring 0's inner radius and the ring width on a grid of `n_r` rings,
    /// metres.
    pub fn rings(&self, n_r: u16) -> (f64, f64) {
        let (near, far) = self.crane.reach_band();
        let inner = self
            .region
            .inner_radius
            .unwrap_or(near + self.region.margin);
        let width = self
            .region
            .ring_width
            .unwrap_or_else(|| (far - self.region.margin - inner) / f64::from(n_r.max(1)));
        (inner, width)
    }

    /// How many rings, from ring 0 outwards, have key points the crane
    /// reaches, on a grid of `n_r` rings: the radial extent `CfM_arm`
    /// allows (all of them where the region is derived from the reach).
    pub fn reachable_rings(&self, n_r: u16) -> u16 {
        let (inner, width) = self.rings(n_r);
        (0..=u16::MAX)
            .take_while(|&r| self.crane.reaches(ring_radius(inner, width, r)))
            .count() as u16
    }
}

/// Ground radius of ring `r`'s key points (the ring's middle), metres.
fn ring_radius(inner: f64, width: f64, r: u16) -> f64 {
    inner + (f64::from(r) + 0.5) * width
}

/// A validated machine on a grid: every key point's pose, ready for π_MA.
#[derive(Debug, Clone)]
pub struct Site {
    machine: MachineConfig,
    n_r: u16,
    /// Ring 0's inner radius and the ring width, metres.
    rings: (f64, f64),
    /// Poses in sector-major order (`s * n_r + r`).
    poses: Vec<Joints>,
}

impl Site {
    /// Maps every cell of `grid` to its key point and pose.
    ///
    /// # Errors
    /// [`ArmError::Config`] for a nonsense crane or region;
    /// [`ArmError::Unreachable`] naming the first ring whose key points the
    /// crane cannot reach.
    pub fn new(grid: &GridConfig, machine: MachineConfig) -> Result<Self, ArmError> {
        machine.crane.validate()?;
        let region = machine.region;
        let (inner, width) = machine.rings(grid.n_r);
        let ok = inner.is_finite()
            && inner >= 0.0
            && width.is_finite()
            && width > 0.0
            && region.margin.is_finite()
            && region.sweep.is_finite()
            && region.sweep > 0.0
            && region.sweep <= 2.0 * PI + 1e-12;
        if !ok {
            return Err(ArmError::Config(format!(
                "region: needs inner_radius ≥ 0, ring_width > 0 and 0 < sweep ≤ 2π (here {inner:.2} m, {width:.2} m, {:.3} rad)",
                region.sweep
            )));
        }
        let times = machine.operations;
        let times_ok = [times.cut_per_tree, times.deposit]
            .iter()
            .all(|t| t.is_finite() && *t >= 0.0);
        if !times_ok {
            return Err(ArmError::Config(
                "operations: times must be finite and not negative".to_owned(),
            ));
        }
        let mut poses = Vec::with_capacity(usize::from(grid.n_c) * usize::from(grid.n_r));
        for s in 0..grid.n_c {
            let angle = f64::from(s) * region.sweep / f64::from(grid.n_c);
            for r in 0..grid.n_r {
                let radius = ring_radius(inner, width, r);
                let point = Vector3::new(
                    radius * angle.cos(),
                    radius * angle.sin(),
                    machine.crane.head_height,
                );
                let pose = machine
                    .crane
                    .inverse(&point)
                    .map_err(|_| ArmError::Unreachable {
                        ring: r,
                        radius,
                        reachable: machine.reachable_rings(grid.n_r),
                    })?;
                poses.push(pose);
            }
        }
        Ok(Self {
            machine,
            n_r: grid.n_r,
            rings: (inner, width),
            poses,
        })
    }

    /// The machine.
    pub fn machine(&self) -> &MachineConfig {
        &self.machine
    }

    /// Ground radius of ring `r`'s key points, metres.
    pub fn ring_radius(&self, r: u16) -> f64 {
        ring_radius(self.rings.0, self.rings.1, r)
    }

    /// The pose at cell `(s, r)`'s key point.
    pub fn pose(&self, s: u16, r: u16) -> Joints {
        self.poses[usize::from(s) * usize::from(self.n_r) + usize::from(r)]
    }

    /// The key point of cell `(s, r)`: `(x, y, z)` metres.
    pub fn key_point(&self, s: u16, r: u16) -> Vector3<f64> {
        self.machine.crane.forward(&self.pose(s, r))
    }

    /// π_MA: the motion from one cell's key point to another's.
    pub fn trajectory(&self, from: (u16, u16), to: (u16, u16)) -> Trajectory {
        Trajectory::plan(
            &self.pose(from.0, from.1),
            &self.pose(to.0, to.1),
            &self.machine.crane.limits(),
        )
    }
}
