//! The crane as the page draws it: its geometry once per trial, its pose in
//! every frame, and each step's joint motion sampled from π_MA's trajectory,
//! so the page animates the arm without any kinematics of its own.

use serde::Serialize;
use tandem_env::arm::{MachineConfig, Site};
use tandem_proto::v1;
use tandem_wire::struct_to_json;

/// Samples of one step's motion sent to the page (end points included).
pub const MOTION_SAMPLES: usize = 24;

/// What the page needs to draw the crane from its joint angles.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CraneView {
    /// Height of the boom's foot above the ground, metres.
    pub boom_foot_height: f64,
    /// Horizontal offset of the boom's foot from the slew axis, metres.
    pub boom_foot_offset: f64,
    /// Boom length, metres.
    pub boom: f64,
    /// Stick length, metres.
    pub stick: f64,
    /// Felling height of the head at the key points, metres.
    pub head_height: f64,
    /// Ground radius of ring 0's key points, metres.
    pub ring0_m: f64,
    /// Ring width, metres (ring `r`'s key points lie at
    /// `ring0_m + r · ring_width_m`).
    pub ring_width_m: f64,
    /// The slew angle all sectors span, radians.
    pub sweep: f64,
}

/// A step's options as the page shows them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OptionsView {
    /// Seconds of O1, the crane's motion.
    pub motion_s: f64,
    /// O2: `none`, `cut` or `deposit`.
    pub operation: String,
    /// Trees cut or deposited.
    pub trees: u32,
    /// Seconds of O2.
    pub operation_s: f64,
}

impl OptionsView {
    /// The view of a step's wire options.
    pub fn new(o: &v1::StepOptions) -> Self {
        Self {
            motion_s: o.motion_s,
            operation: tandem_proto::names::name_of::<v1::Operation>(o.operation),
            trees: o.operation_trees,
            operation_s: o.operation_s,
        }
    }
}

/// The machine of a trial, on its grid; none when the trial's machine does
/// not fit its grid (the orchestrator refuses such trials, so only a
/// foreign or corrupt trial has none, and the page then draws no crane).
pub fn site_of(trial: &v1::Trial, grid: &tandem_env::GridConfig) -> Option<Site> {
    let spec = trial.spec.as_ref()?;
    let machine = match &spec.machine {
        None => MachineConfig::default(),
        Some(m) => serde_json::from_value(struct_to_json(m)).ok()?,
    };
    Site::new(grid, machine).ok()
}

/// The crane's drawing geometry on `site`.
pub fn crane_view(site: &Site) -> CraneView {
    let c = site.machine().crane;
    CraneView {
        boom_foot_height: c.boom_foot_height,
        boom_foot_offset: c.boom_foot_offset,
        boom: c.boom,
        stick: c.stick,
        head_height: c.head_height,
        ring0_m: site.ring_radius(0),
        ring_width_m: site.ring_radius(1) - site.ring_radius(0),
        sweep: site.machine().region.sweep,
    }
}

/// `[t, slew, boom, stick]` samples of the motion from cell `from` to cell
/// `to` (empty when the head stayed).
pub fn motion(site: &Site, from: (u16, u16), to: (u16, u16)) -> Vec<[f64; 4]> {
    if from == to {
        return Vec::new();
    }
    site.trajectory(from, to)
        .samples(MOTION_SAMPLES - 1)
        .iter()
        .map(|s| [s.t, s.q[0], s.q[1], s.q[2]])
        .collect()
}
