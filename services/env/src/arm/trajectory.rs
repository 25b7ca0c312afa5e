//! π_MA's motion: a time-optimal, synchronised trapezoidal profile in joint
//! space between two poses.
//!
//! Each joint alone would move fastest on a trapezoid (or triangle) at its
//! speed and acceleration limits; the slowest joint sets the duration `T`,
//! and every other joint is re-timed onto a slower trapezoid with its own
//! acceleration limit that ends at the same `T`. All joints start and stop
//! together at rest; positions and velocities are continuous, accelerations
//! are piecewise constant. A pure slew keeps the boom and stick still, so the
//! head follows the envelope's circular arc between two key points of a ring.

use std::f64::consts::PI;

use super::crane::{JointLimits, Joints};

/// One joint's profile: accelerate at `accel` to `cruise`, hold, decelerate.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Profile {
    /// Signed displacement, radians.
    delta: f64,
    /// Cruise speed (unsigned), radians per second.
    cruise: f64,
    /// Acceleration magnitude used, radians per second squared.
    accel: f64,
}

impl Profile {
    /// Time at full speed `v` and acceleration `a` for distance `d`.
    fn min_time(d: f64, v: f64, a: f64) -> f64 {
        if d * a <= v * v {
            2.0 * (d / a).sqrt()
        } else {
            d / v + v / a
        }
    }

    /// The profile covering `delta` in exactly `t` (≥ its minimum time).
    fn timed(delta: f64, limits: &JointLimits, t: f64) -> Self {
        let d = delta.abs();
        if d == 0.0 || t == 0.0 {
            return Self {
                delta,
                cruise: 0.0,
                accel: limits.accel,
            };
        }
        let a = limits.accel;
        // Cruise v solves t = d / v + v / a; the smaller root keeps v ≤ the
        // limit (t is at least the joint's own minimum time).
        let disc = (a * a * t * t - 4.0 * a * d).max(0.0);
        let cruise = ((a * t - disc.sqrt()) / 2.0).min(limits.speed);
        Self {
            delta,
            cruise,
            accel: a,
        }
    }

    /// Displacement and velocity (signed) at `t` of a profile lasting `total`.
    fn at(&self, t: f64, total: f64) -> (f64, f64) {
        if self.cruise == 0.0 {
            return (0.0, 0.0);
        }
        let sign = self.delta.signum();
        let ramp = self.cruise / self.accel;
        let t = t.clamp(0.0, total);
        let (s, v) = if t < ramp {
            (0.5 * self.accel * t * t, self.accel * t)
        } else if t <= total - ramp {
            (
                0.5 * self.accel * ramp * ramp + self.cruise * (t - ramp),
                self.cruise,
            )
        } else {
            let left = total - t;
            (
                self.delta.abs() - 0.5 * self.accel * left * left,
                self.accel * left,
            )
        };
        (sign * s, sign * v)
    }
}

/// A planned motion between two poses.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    start: Joints,
    profiles: [Profile; 3],
    duration: f64,
}

/// One sample of a trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    /// Seconds from the start.
    pub t: f64,
    /// Joint angles.
    pub q: Joints,
    /// Joint velocities.
    pub dq: Joints,
}

/// The shortest signed slew from `from` to `to`, in `(-π, π]`.
pub fn slew_delta(from: f64, to: f64) -> f64 {
    let d = (to - from).rem_euclid(2.0 * PI);
    if d > PI { d - 2.0 * PI } else { d }
}

impl Trajectory {
    /// Plans the motion from `from` to `to` under `limits` (`[slew, boom,
    /// stick]`); the slew takes the shorter way round.
    pub fn plan(from: &Joints, to: &Joints, limits: &[JointLimits; 3]) -> Self {
        let delta = [slew_delta(from[0], to[0]), to[1] - from[1], to[2] - from[2]];
        let duration = (0..3)
            .map(|i| Profile::min_time(delta[i].abs(), limits[i].speed, limits[i].accel))
            .fold(0.0, f64::max);
        let profiles = std::array::from_fn(|i| Profile::timed(delta[i], &limits[i], duration));
        Self {
            start: *from,
            profiles,
            duration,
        }
    }

    /// Seconds from start to rest at the goal.
    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// The pose and joint velocities at `t` seconds (clamped to the motion).
    pub fn at(&self, t: f64) -> Sample {
        let mut q = self.start;
        let mut dq = Joints::zeros();
        for (i, p) in self.profiles.iter().enumerate() {
            let (s, v) = p.at(t, self.duration);
            q[i] += s;
            dq[i] = v;
        }
        Sample {
            t: t.clamp(0.0, self.duration),
            q,
            dq,
        }
    }

    /// `n + 1` samples evenly spaced from start to end (`n ≥ 1`).
    pub fn samples(&self, n: usize) -> Vec<Sample> {
        let n = n.max(1);
        (0..=n)
            .map(|k| self.at(self.duration * k as f64 / n as f64))
            .collect()
    }
}
