//! The feller-buncher's crane: a slewing base, a boom and a stick in the
//! vertical plane through the slew axis, and the felling head at the stick's
//! tip. Forward and inverse kinematics of the head's working point.

use std::f64::consts::PI;

use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::ArmError;

/// Joint angles, radians: `[slew, boom, stick]`.
///
/// - `slew`: rotation of the upper structure about the vertical axis,
///   counter-clockwise seen from above, 0 towards sector 0; continuous
///   (a tracked feller-buncher slews without stop).
/// - `boom`: elevation of the boom above the horizontal.
/// - `stick`: angle of the stick relative to the boom; negative folds the
///   stick down, the working pose of the machine class.
pub type Joints = Vector3<f64>;

/// A joint's range of motion and its rate limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointLimits {
    /// Lowest angle, radians (ignored for the continuous slew).
    pub min: f64,
    /// Highest angle, radians (ignored for the continuous slew).
    pub max: f64,
    /// Largest speed, radians per second.
    pub speed: f64,
    /// Largest acceleration (and deceleration), radians per second squared.
    pub accel: f64,
}

/// The crane's geometry and joint limits.
///
/// The defaults describe a tracked, fixed-head feller-buncher of the 25–30 t
/// class, whose cranes reach roughly 8–9 m: a 4.8 m boom and a 3.9 m stick
/// reach 2.2–8.7 m at the felling height. They are **assumptions** of that
/// order, not a manufacturer's data sheet: joint ranges that keep the head
/// low in front of the cab, and rates that make a cell-to-cell slew take one
/// to two seconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CraneConfig {
    /// Height of the boom's foot pin above the ground, metres.
    pub boom_foot_height: f64,
    /// Horizontal offset of the boom's foot pin from the slew axis, metres.
    pub boom_foot_offset: f64,
    /// Boom length, foot pin to stick pin, metres.
    pub boom: f64,
    /// Stick length, stick pin to the head's working point, metres.
    pub stick: f64,
    /// Height of the head's working point above the ground at every key
    /// point (the felling height), metres.
    pub head_height: f64,
    /// The slew joint (only `speed` and `accel` apply).
    pub slew: JointLimits,
    /// The boom joint.
    pub boom_joint: JointLimits,
    /// The stick joint.
    pub stick_joint: JointLimits,
}

impl Default for CraneConfig {
    fn default() -> Self {
        let deg = PI / 180.0;
        Self {
            boom_foot_height: 2.0,
            boom_foot_offset: 0.3,
            boom: 4.8,
            stick: 3.9,
            head_height: 0.5,
            slew: JointLimits {
                min: -PI,
                max: PI,
                speed: 0.9,
                accel: 0.9,
            },
            boom_joint: JointLimits {
                min: -20.0 * deg,
                max: 75.0 * deg,
                speed: 0.35,
                accel: 0.7,
            },
            stick_joint: JointLimits {
                min: -150.0 * deg,
                max: -20.0 * deg,
                speed: 0.5,
                accel: 1.0,
            },
        }
    }
}

impl CraneConfig {
    /// Checks that lengths are positive and limits are ordered and finite.
    ///
    /// # Errors
    /// [`ArmError::Config`] naming the field.
    pub fn validate(&self) -> Result<(), ArmError> {
        let bad = |what: &str| Err(ArmError::Config(what.to_owned()));
        let lengths = [self.boom, self.stick];
        if lengths.iter().any(|l| !(l.is_finite() && *l > 0.0)) {
            return bad("boom and stick lengths must be positive");
        }
        let heights = [
            self.boom_foot_height,
            self.boom_foot_offset,
            self.head_height,
        ];
        if heights.iter().any(|h| !h.is_finite()) {
            return bad("heights and offsets must be finite");
        }
        for (name, j) in [
            ("slew", self.slew),
            ("boom_joint", self.boom_joint),
            ("stick_joint", self.stick_joint),
        ] {
            let rates_ok =
                j.speed.is_finite() && j.speed > 0.0 && j.accel.is_finite() && j.accel > 0.0;
            if !rates_ok {
                return bad(&format!("{name}: speed and accel must be positive"));
            }
            if !(j.min.is_finite() && j.max.is_finite() && j.min < j.max) {
                return bad(&format!("{name}: min must be below max"));
            }
        }
        if self.stick_joint.max >= 0.0 || self.stick_joint.min <= -PI {
            return bad("stick_joint: the range must lie inside (-π, 0), the folded-down pose");
        }
        Ok(())
    }

    /// The head's working point for joint angles `q`: `(x, y, z)` metres,
    /// `x` towards slew 0, `z` up from the ground.
    pub fn forward(&self, q: &Joints) -> Vector3<f64> {
        let planar = self.planar_forward(q[1], q[2]);
        let radius = self.boom_foot_offset + planar.x;
        Vector3::new(
            radius * q[0].cos(),
            radius * q[0].sin(),
            self.boom_foot_height + planar.y,
        )
    }

    /// The stick pin and the head in the boom's vertical plane, relative to
    /// the boom's foot: `(horizontal, vertical)` metres.
    pub fn planar_links(&self, boom: f64, stick: f64) -> (Vector2<f64>, Vector2<f64>) {
        let pin = Vector2::new(boom.cos(), boom.sin()) * self.boom;
        let head = pin + Vector2::new((boom + stick).cos(), (boom + stick).sin()) * self.stick;
        (pin, head)
    }

    fn planar_forward(&self, boom: f64, stick: f64) -> Vector2<f64> {
        self.planar_links(boom, stick).1
    }

    /// The joint angles that put the head's working point at `p`, in the
    /// folded-down pose (`stick < 0`), slew in `(-π, π]`.
    ///
    /// # Errors
    /// [`ArmError::OutOfReach`] when no pose reaches `p`, or only one
    /// outside the boom's or the stick's range.
    pub fn inverse(&self, p: &Vector3<f64>) -> Result<Joints, ArmError> {
        let horizontal = p.x.hypot(p.y);
        let slew = p.y.atan2(p.x);
        let target = Vector2::new(
            horizontal - self.boom_foot_offset,
            p.z - self.boom_foot_height,
        );
        let unreachable = || ArmError::OutOfReach {
            radius: horizontal,
            height: p.z,
        };
        let d2 = target.norm_squared();
        let (l1, l2) = (self.boom, self.stick);
        let cos_stick = (d2 - l1 * l1 - l2 * l2) / (2.0 * l1 * l2);
        if !(-1.0..=1.0).contains(&cos_stick) {
            return Err(unreachable());
        }
        let stick = -cos_stick.acos();
        let boom = target.y.atan2(target.x) - (l2 * stick.sin()).atan2(l1 + l2 * stick.cos());
        let within = |j: &JointLimits, v: f64| (j.min - 1e-12..=j.max + 1e-12).contains(&v);
        if !(within(&self.boom_joint, boom) && within(&self.stick_joint, stick)) {
            return Err(unreachable());
        }
        Ok(Joints::new(slew, boom, stick))
    }

    /// Whether a head at ground radius `radius` (at the felling height)
    /// is reachable.
    pub fn reaches(&self, radius: f64) -> bool {
        self.inverse(&Vector3::new(radius, 0.0, self.head_height))
            .is_ok()
    }

    /// The band of ground radii `(nearest, farthest)` the head reaches at
    /// the felling height, metres (to 1e-9 m).
    pub fn reach_band(&self) -> (f64, f64) {
        let far_bound = self.boom_foot_offset + self.boom + self.stick;
        // A coarse scan finds the band (an interval of radii), bisection its
        // edges: cheap enough for every trial start (the bench `site/new`).
        let steps = 256;
        let at = |k: usize| far_bound * k as f64 / steps as f64;
        let Some(first) = (0..=steps).find(|&k| self.reaches(at(k))) else {
            return (f64::NAN, f64::NAN);
        };
        let last = (first..=steps)
            .take_while(|&k| self.reaches(at(k)))
            .last()
            .unwrap_or(first);
        // Bisect each edge between a reachable and an unreachable radius.
        let edge = |mut inside: f64, mut outside: f64| {
            while (inside - outside).abs() > 1e-10 {
                let mid = 0.5 * (inside + outside);
                if self.reaches(mid) {
                    inside = mid;
                } else {
                    outside = mid;
                }
            }
            inside
        };
        let near = if first == 0 {
            0.0
        } else {
            edge(at(first), at(first - 1))
        };
        let far = if last == steps {
            at(steps)
        } else {
            edge(at(last), at(last + 1))
        };
        (near, far)
    }

    /// The joints' limits in order `[slew, boom, stick]`.
    pub fn limits(&self) -> [JointLimits; 3] {
        [self.slew, self.boom_joint, self.stick_joint]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_crane_is_valid_and_reaches_about_eight_and_a_half_metres() {
        let c = CraneConfig::default();
        c.validate().unwrap();
        assert!(c.reaches(8.5) && !c.reaches(9.5));
        assert!(c.reaches(2.5) && !c.reaches(0.5));
        let (near, far) = c.reach_band();
        assert!(c.reaches(near) && !c.reaches(near - 1e-6), "{near}");
        assert!(c.reaches(far) && !c.reaches(far + 1e-6), "{far}");
        assert!((8.5..9.0).contains(&far) && (0.5..2.5).contains(&near));
    }

    #[test]
    fn nonsense_cranes_are_refused_naming_the_field() {
        let c = CraneConfig {
            boom: 0.0,
            ..CraneConfig::default()
        };
        assert!(matches!(c.validate(), Err(ArmError::Config(m)) if m.contains("lengths")));
        let mut c = CraneConfig::default();
        c.stick_joint.max = 0.5;
        assert!(matches!(c.validate(), Err(ArmError::Config(m)) if m.contains("stick_joint")));
        let mut c = CraneConfig::default();
        c.slew.speed = f64::NAN;
        assert!(matches!(c.validate(), Err(ArmError::Config(m)) if m.contains("slew")));
    }
}
