//! The reference walking pattern: the teacher that produces the demonstration and the
//! "original movement" for any step length and speed.
//!
//! # Frames
//! - **Hip frame** (what the DMPs encode): origin midway between the hip centres, x forward,
//!   y left, z up; it translates with the pelvis and stays upright. Foot positions are those of
//!   the foot reference point (the sole point below the ankle centre), in metres.
//! - **World frame** (only for [`ReferencePattern::com_at`]): on the ground, origin at the right
//!   foot's foothold during the first step (0 ≤ t < step period), x forward, y left; the
//!   footholds lie at y = ±step_width/2.
//!
//! The hip is assumed to sit above the centre of mass horizontally (hip = CoM in x and y), at a
//! constant height `hip_height` above the sole level. For the project's robot (49 kg, 32 kg of
//! it in the pelvis and torso) the CoM is within a centimetre of the hip centre line, so the
//! error of this assumption is small against the sway itself.
//!
//! # Phase origin
//! The pattern is periodic with the gait cycle, two steps of `step_period` each. **t = 0 is the
//! left foot's lift-off**, with the right foot in stance:
//!
//! | time in the cycle                  | support                | ZMP                      |
//! |------------------------------------|------------------------|--------------------------|
//! | `[0, T_ss)`                        | right (left swings)    | right foothold           |
//! | `[T_ss, T)`                        | double, left in front  | right → left, linearly   |
//! | `[T, T + T_ss)`                    | left (right swings)    | left foothold            |
//! | `[T + T_ss, 2T)`                   | double, right in front | left → right, linearly   |
//!
//! with T = `step_period`, T_ds = `double_support_fraction`·T and T_ss = T − T_ds. The right
//! leg does at t + T exactly what the left leg did at t, mirrored in y; so a DMP phase φ = 0
//! maps to t = 0 for the left leg and the right leg runs at φ + π.
//!
//! # Model
//! The CoM follows the linear inverted pendulum, ẍ = ω₀²(x − p(t)) with ω₀ = √(g/z_c), in x and
//! y independently. The ZMP p(t) is piecewise linear (table above), so on each segment
//! x(t) = p(t) + A·cosh(ω₀(t − t₀)) + B·sinh(ω₀(t − t₀)). The steady-state walk is the solution
//! whose state repeats: forward, x(T) = x(0) + step_length and ẋ(T) = ẋ(0) (the CoM advances a
//! step per step); laterally, y(T) = −y(0) and ẏ(T) = −ẏ(0) (the next step is the mirror image).
//! Propagating the segments makes the state at T an affine map Φ·s₀ + c of the state s₀ at 0,
//! with Φ = [[cosh ω₀T, sinh ω₀T / ω₀], [ω₀ sinh ω₀T, cosh ω₀T]]; the periodic condition is the
//! 2×2 system (Φ ∓ I)·s₀ = (shift, 0) − c, with determinant 2(1 ∓ cosh ω₀T), never zero. It is
//! solved exactly (Cramer's rule); no integration, no tuning. The body mass cancels out of the
//! LIPM: the robot enters through z_c (and through the footholds).
//!
//! By the pattern's symmetry the same solution has closed forms, with a = ω₀T_ss/2,
//! b = ω₀T_ds/2 and sinhc(b) = sinh(b)/b (→ 1 without double support):
//! - lateral sway of the CoM about the midline, reached at mid single support:
//!   `A_y = (w/2)·(1 − sinhc(b)/cosh(ω₀T/2))` ([`lipm_sway_amplitude`]);
//! - stance excursion, the stance foot's hip-frame x at touchdown minus at lift-off:
//!   `E_x = 2s·(1 − sinhc(b)·sinh(a)/(2 sinh(ω₀T/2)))` ([`lipm_stance_excursion`]), = s without
//!   double support.
//!
//! # Feet
//! - Stance foot: foothold − CoM horizontally, z = −hip_height.
//! - Swing foot (single support only): from its previous foothold to the next one (2·step_length
//!   in the world) along the minimum-jerk law m(u) = 10u³ − 15u⁴ + 6u⁵, u = (t − t_lift-off)/T_ss,
//!   so its world velocity and acceleration are zero at lift-off and touchdown; then expressed in
//!   the hip frame, which makes the hip-frame velocity and acceleration continuous there. Since
//!   the world foot starts from rest while the hip moves on, the swing foot in the hip frame
//!   first goes on backwards a little: the X range ([`ReferencePattern::x_range`]) is wider than
//!   the stance excursion. Vertically it rises by `clearance`·64u³(1 − u)³ above the stance sole
//!   level: exactly `clearance` at u = ½ (goal iv), zero velocity and acceleration at lift-off
//!   and touchdown (goal iii).
//! - Feet stay flat (sole level, no yaw); the pattern carries positions only.

use std::fmt;

use serde::{Deserialize, Serialize};

use super::demo_csv::{Demonstration, FootCoordinate};
pub use crate::leg::Leg;
use crate::leg::PerLeg;

/// Gravitational acceleration of the pendulum, m/s² (MuJoCo's default).
pub const GRAVITY: f64 = 9.81;

/// Most samples [`ReferencePattern::sample`] will produce (ten million, 560 MB).
pub const MAX_SAMPLES: usize = 10_000_000;

/// Both feet's reference points in the hip frame (x forward, y left, z up). Used for positions
/// (m), velocities (m/s) and accelerations (m/s²).
pub type Feet = PerLeg<[f64; 3]>;

impl Feet {
    /// One of the six foot coordinates (one DMP each).
    pub const fn get(&self, coordinate: FootCoordinate) -> f64 {
        self.leg(coordinate.leg())[coordinate.axis()]
    }

    /// Sets one of the six foot coordinates.
    pub fn set(&mut self, coordinate: FootCoordinate, value: f64) {
        let foot = match coordinate.leg() {
            Leg::Left => &mut self.left,
            Leg::Right => &mut self.right,
        };
        foot[coordinate.axis()] = value;
    }

    /// The mirror image in the sagittal plane: legs swapped, y negated. For the reference
    /// pattern, `feet_at(t + cycle/2) == feet_at(t).mirrored()`.
    pub const fn mirrored(&self) -> Self {
        let [lx, ly, lz] = self.left;
        let [rx, ry, rz] = self.right;
        Feet {
            left: [rx, -ry, rz],
            right: [lx, -ly, lz],
        }
    }
}

/// Position, velocity and acceleration of both feet in the hip frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FeetMotion {
    pub position: Feet,
    pub velocity: Feet,
    pub acceleration: Feet,
}

/// Which feet carry the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Support {
    /// Single support on the left foot (the right one swings).
    Left,
    /// Single support on the right foot (the left one swings).
    Right,
    /// Both feet flat on the ground.
    Double,
}

/// The centre of mass and the ZMP in the world frame (horizontal components [x, y]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ComState {
    /// CoM position, m.
    pub position: [f64; 2],
    /// CoM velocity, m/s.
    pub velocity: [f64; 2],
    /// CoM acceleration, m/s²; equals ω₀²(position − zmp).
    pub acceleration: [f64; 2],
    /// Zero-moment point, m.
    pub zmp: [f64; 2],
}

/// A gait parameter, as named in error messages and configs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum GaitParameter {
    StepLength,
    StepWidth,
    HipHeight,
    Clearance,
    StepPeriod,
    ForwardSpeed,
    DoubleSupportFraction,
    ComHeight,
}

impl GaitParameter {
    /// The field name, as in [`GaitParameters`] and configs.
    pub const fn name(self) -> &'static str {
        match self {
            GaitParameter::StepLength => "step_length",
            GaitParameter::StepWidth => "step_width",
            GaitParameter::HipHeight => "hip_height",
            GaitParameter::Clearance => "clearance",
            GaitParameter::StepPeriod => "step_period",
            GaitParameter::ForwardSpeed => "forward_speed",
            GaitParameter::DoubleSupportFraction => "double_support_fraction",
            GaitParameter::ComHeight => "com_height",
        }
    }

    /// The unit of the value.
    pub const fn unit(self) -> &'static str {
        match self {
            GaitParameter::StepPeriod => "s",
            GaitParameter::ForwardSpeed => "m/s",
            GaitParameter::DoubleSupportFraction => "(fraction of a step)",
            _ => "m",
        }
    }

    /// The allowed range, inclusive. The lengths bound what a leg of about 0.6 m can do (and
    /// keep the swing sole below the hip: clearance ≤ 0.2 ≤ hip height); the timing keeps ω₀T
    /// below about 14, where the closed forms stay well conditioned.
    pub const fn allowed_range(self) -> (f64, f64) {
        match self {
            GaitParameter::StepLength => (0.0, 0.6),
            GaitParameter::StepWidth => (0.0, 0.6),
            GaitParameter::HipHeight => (0.2, 2.0),
            GaitParameter::Clearance => (0.0, 0.2),
            GaitParameter::StepPeriod => (0.2, 3.0),
            GaitParameter::ForwardSpeed => (0.01, 3.0),
            GaitParameter::DoubleSupportFraction => (0.0, 0.5),
            GaitParameter::ComHeight => (0.2, 2.0),
        }
    }

    fn check(self, value: f64) -> Result<f64, GaitParameterError> {
        let (min, max) = self.allowed_range();
        if (min..=max).contains(&value) {
            Ok(value)
        } else {
            Err(GaitParameterError::OutOfRange {
                parameter: self,
                value,
                min,
                max,
            })
        }
    }
}

impl fmt::Display for GaitParameter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A refused set of gait parameters.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum GaitParameterError {
    #[error(
        "gait parameter `{parameter}` = {value} {} is outside the allowed range [{min}, {max}] {}",
        .parameter.unit(),
        .parameter.unit()
    )]
    OutOfRange {
        parameter: GaitParameter,
        value: f64,
        min: f64,
        max: f64,
    },
    #[error(
        "forward speed {speed} m/s with step length {step_length} m gives a step period of \
         {step_period} s, outside the allowed range [{min}, {max}] s"
    )]
    SpeedOutOfReach {
        speed: f64,
        step_length: f64,
        step_period: f64,
        min: f64,
        max: f64,
    },
}

/// A refused sampling request.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum SamplingError {
    #[error("sampling rate {rate_hz} Hz is not a positive finite number")]
    InvalidRate { rate_hz: f64 },
    #[error("a demonstration needs at least one gait cycle (periods = 0)")]
    NoPeriods,
    #[error("{samples} samples requested, more than the {max} allowed")]
    TooManySamples { samples: f64, max: usize },
}

/// The task variables of a walk (what the user speaks), plus the pendulum height.
///
/// Plain data; [`GaitParameters::validate`] (run by every constructor and by
/// [`ReferencePattern::new`]) checks each field against [`GaitParameter::allowed_range`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaitParameters {
    /// Distance between successive footholds along x, m; the hip advances this much per step.
    pub step_length: f64,
    /// Lateral distance between the left and right footholds, m.
    pub step_width: f64,
    /// Height of the hip-frame origin above the stance sole, m (the feet are at z = −hip_height).
    pub hip_height: f64,
    /// Peak height of the swing sole above the stance sole level, m.
    pub clearance: f64,
    /// Duration of one step (half a gait cycle), s.
    pub step_period: f64,
    /// Fraction of each step spent in double support, in [0, 0.5].
    pub double_support_fraction: f64,
    /// Centre-of-mass height z_c of the linear inverted pendulum, m. The robot model gives it
    /// (hip height plus an offset; for `configs/robot.toml` about the hip height).
    pub com_height: f64,
}

impl GaitParameters {
    /// The walk measured on the project's MuJoCo prototype (open loop, 60 s without a fall).
    pub const PROTOTYPE: GaitParameters = GaitParameters {
        step_length: 0.20,
        step_width: 0.18,
        hip_height: 0.56,
        clearance: 0.04,
        step_period: 0.7,
        double_support_fraction: 0.0,
        com_height: 0.56,
    };

    /// Parameters with the step period given directly.
    pub fn from_step_period(
        step_length: f64,
        step_width: f64,
        hip_height: f64,
        clearance: f64,
        step_period: f64,
        double_support_fraction: f64,
        com_height: f64,
    ) -> Result<Self, GaitParameterError> {
        let params = GaitParameters {
            step_length,
            step_width,
            hip_height,
            clearance,
            step_period,
            double_support_fraction,
            com_height,
        };
        params.validate()?;
        Ok(params)
    }

    /// Parameters with the forward speed given instead: step_period = step_length / speed.
    pub fn from_speed(
        step_length: f64,
        forward_speed: f64,
        step_width: f64,
        hip_height: f64,
        clearance: f64,
        double_support_fraction: f64,
        com_height: f64,
    ) -> Result<Self, GaitParameterError> {
        let params = GaitParameters {
            step_length,
            step_width,
            hip_height,
            clearance,
            step_period: GaitParameters::PROTOTYPE.step_period,
            double_support_fraction,
            com_height,
        };
        params.with_forward_speed(forward_speed)
    }

    /// These parameters with the step period set from a forward speed (step length kept).
    pub fn with_forward_speed(self, forward_speed: f64) -> Result<Self, GaitParameterError> {
        GaitParameter::StepLength.check(self.step_length)?;
        GaitParameter::ForwardSpeed.check(forward_speed)?;
        let step_period = self.step_length / forward_speed;
        let (min, max) = GaitParameter::StepPeriod.allowed_range();
        if !(min..=max).contains(&step_period) {
            return Err(GaitParameterError::SpeedOutOfReach {
                speed: forward_speed,
                step_length: self.step_length,
                step_period,
                min,
                max,
            });
        }
        let params = GaitParameters {
            step_period,
            ..self
        };
        params.validate()?;
        Ok(params)
    }

    /// Checks every field against its allowed range (NaN and infinities are out of range).
    pub fn validate(&self) -> Result<(), GaitParameterError> {
        GaitParameter::StepLength.check(self.step_length)?;
        GaitParameter::StepWidth.check(self.step_width)?;
        GaitParameter::HipHeight.check(self.hip_height)?;
        GaitParameter::Clearance.check(self.clearance)?;
        GaitParameter::StepPeriod.check(self.step_period)?;
        GaitParameter::DoubleSupportFraction.check(self.double_support_fraction)?;
        GaitParameter::ComHeight.check(self.com_height)?;
        Ok(())
    }

    /// Mean forward speed, step_length / step_period, m/s.
    pub fn forward_speed(&self) -> f64 {
        self.step_length / self.step_period
    }

    /// Duration of the gait cycle (two steps), s.
    pub fn cycle_period(&self) -> f64 {
        2.0 * self.step_period
    }
}

/// ω₀ = √(g/z_c), the linear inverted pendulum's rate (1/s; Kajita's 1/T_c).
pub fn pendulum_rate(com_height: f64) -> f64 {
    (GRAVITY / com_height).sqrt()
}

/// Closed-form lateral sway of the CoM about the midline between the feet (m), reached at mid
/// single support: (w/2)·(1 − sinhc(ω₀T_ds/2)/cosh(ω₀T/2)).
pub fn lipm_sway_amplitude(
    step_width: f64,
    step_period: f64,
    double_support_fraction: f64,
    com_height: f64,
) -> f64 {
    let rate = pendulum_rate(com_height);
    let b = 0.5 * rate * double_support_fraction * step_period;
    0.5 * step_width * (1.0 - sinhc(b) / (0.5 * rate * step_period).cosh())
}

/// Closed-form stance excursion (m): how far the stance foot travels backwards in the hip frame
/// from touchdown to lift-off, 2s·(1 − sinhc(b)·sinh(a)/(2 sinh(ω₀T/2))) with a = ω₀T_ss/2,
/// b = ω₀T_ds/2. Equals the step length without double support.
pub fn lipm_stance_excursion(
    step_length: f64,
    step_period: f64,
    double_support_fraction: f64,
    com_height: f64,
) -> f64 {
    let rate = pendulum_rate(com_height);
    let double_support = double_support_fraction * step_period;
    let a = 0.5 * rate * (step_period - double_support);
    let b = 0.5 * rate * double_support;
    2.0 * step_length * (1.0 - sinhc(b) * a.sinh() / (2.0 * (a + b).sinh()))
}

/// sinh(b)/b, with its series near 0.
fn sinhc(b: f64) -> f64 {
    if b.abs() < 1e-3 {
        let b2 = b * b;
        1.0 + b2 / 6.0 * (1.0 + b2 / 20.0)
    } else {
        b.sinh() / b
    }
}

/// sinh(u) − u without cancellation for small u.
fn sinh_minus_identity(u: f64) -> f64 {
    if u.abs() < 0.1 {
        // u³/3! + u⁵/5! + … + u¹¹/11!; the next term is below 1e-19 of the sum.
        let u2 = u * u;
        let mut term = u * u2 / 6.0;
        let mut sum = term;
        for k in [4.0_f64, 6.0, 8.0, 10.0] {
            term *= u2 / (k * (k + 1.0));
            sum += term;
        }
        sum
    } else {
        u.sinh() - u
    }
}

/// One piece of the piecewise-linear ZMP within a step.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ZmpPiece {
    /// Start, s from the beginning of the step.
    start: f64,
    /// ZMP at `start`, m.
    zmp: f64,
    /// ZMP velocity, m/s.
    rate: f64,
}

/// One piece of the ZMP trajectory within a step, with the CoM state at its start.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Segment {
    /// Start, s from the beginning of the step.
    start: f64,
    /// ZMP at `start`, m.
    zmp: f64,
    /// ZMP velocity on the segment, m/s.
    zmp_rate: f64,
    /// CoM position at `start`, m.
    com: f64,
    /// CoM velocity at `start`, m/s.
    com_rate: f64,
}

/// State of one LIPM axis: (position, velocity, acceleration, ZMP).
#[derive(Debug, Clone, Copy, PartialEq)]
struct AxisState {
    x: f64,
    v: f64,
    a: f64,
    zmp: f64,
}

/// The exact periodic solution of one LIPM axis over one step.
#[derive(Debug, Clone, Copy, PartialEq)]
struct AxisMotion {
    rate: f64,
    segments: [Segment; 2],
    count: usize,
}

impl AxisMotion {
    /// CoM state `dt` after the start of a segment with ZMP `zmp + zmp_rate·(t − start)`:
    /// x = p + e·cosh + (v − ṗ)·sinh/ω₀, written so that short segments lose no precision.
    fn propagate(rate: f64, zmp: f64, zmp_rate: f64, x: f64, v: f64, dt: f64) -> (f64, f64) {
        let u = rate * dt;
        let (sinh, cosh) = (u.sinh(), u.cosh());
        let e = x - zmp;
        let half_sinh = (0.5 * u).sinh();
        let x1 = zmp + e * cosh + v * sinh / rate - zmp_rate * sinh_minus_identity(u) / rate;
        let v1 = v * cosh + e * rate * sinh - 2.0 * zmp_rate * half_sinh * half_sinh;
        (x1, v1)
    }

    /// Solves for the initial state such that state(T) = sign·state(0) + (shift, 0), given the
    /// ZMP pieces covering [0, T).
    fn periodic(rate: f64, step_period: f64, zmp: &[ZmpPiece], sign: f64, shift: f64) -> Self {
        let mut motion = AxisMotion {
            rate,
            segments: [Segment::default(); 2],
            count: zmp.len().min(2),
        };
        let free_end = motion.fill(zmp, step_period, 0.0, 0.0);
        let (c, s) = ((rate * step_period).cosh(), (rate * step_period).sinh());
        // (Φ − sign·I)·s₀ = (shift, 0) − free_end, det = (c − sign)² − s² = 2(1 − sign·c).
        let (m00, m01, m10, m11) = (c - sign, s / rate, rate * s, c - sign);
        let (r0, r1) = (shift - free_end.0, -free_end.1);
        let det = 2.0 * (1.0 - sign * c);
        let x0 = (r0 * m11 - m01 * r1) / det;
        let v0 = (m00 * r1 - m10 * r0) / det;
        motion.fill(zmp, step_period, x0, v0);
        motion
    }

    /// Fills the segments from the initial state and returns the state at the end of the step.
    fn fill(&mut self, zmp: &[ZmpPiece], step_period: f64, x0: f64, v0: f64) -> (f64, f64) {
        let (mut x, mut v) = (x0, v0);
        for (i, piece) in zmp.iter().take(2).enumerate() {
            self.segments[i] = Segment {
                start: piece.start,
                zmp: piece.zmp,
                zmp_rate: piece.rate,
                com: x,
                com_rate: v,
            };
            let end = zmp.get(i + 1).map_or(step_period, |next| next.start);
            (x, v) = Self::propagate(self.rate, piece.zmp, piece.rate, x, v, end - piece.start);
        }
        (x, v)
    }

    /// The state at `tau` ∈ [0, T] from the start of the step.
    fn at(&self, tau: f64) -> AxisState {
        let segment = if self.count == 2 && tau >= self.segments[1].start {
            &self.segments[1]
        } else {
            &self.segments[0]
        };
        let dt = tau - segment.start;
        let (x, v) = Self::propagate(
            self.rate,
            segment.zmp,
            segment.zmp_rate,
            segment.com,
            segment.com_rate,
            dt,
        );
        let zmp = segment.zmp + segment.zmp_rate * dt;
        AxisState {
            x,
            v,
            a: self.rate * self.rate * (x - zmp),
            zmp,
        }
    }
}

/// Minimum-jerk time law m(u) = 10u³ − 15u⁴ + 6u⁵ and its first two derivatives in u.
fn minimum_jerk(u: f64) -> (f64, f64, f64) {
    let v = 1.0 - u;
    (
        u * u * u * (10.0 - 15.0 * u + 6.0 * u * u),
        30.0 * u * u * v * v,
        60.0 * u * v * (1.0 - 2.0 * u),
    )
}

/// The swing bump 64u³(1 − u)³ (peak 1 at u = ½) and its first two derivatives in u.
fn swing_bump(u: f64) -> (f64, f64, f64) {
    let v = 1.0 - u;
    let uv = u * v;
    let w = 1.0 - 2.0 * u;
    (
        64.0 * uv * uv * uv,
        192.0 * uv * uv * w,
        384.0 * uv * (w * w - uv),
    )
}

/// The reference walking pattern for one set of [`GaitParameters`]: both feet in the hip frame
/// as periodic functions of time, with a linear-inverted-pendulum hip. Every query is
/// allocation-free and closed-form; see the module docs for the conventions.
#[derive(Debug, Clone, PartialEq)]
pub struct ReferencePattern {
    params: GaitParameters,
    rate: f64,
    single_support: f64,
    forward: AxisMotion,
    lateral: AxisMotion,
    x_min: f64,
}

impl ReferencePattern {
    /// Validates the parameters and solves the periodic pendulum.
    pub fn new(params: GaitParameters) -> Result<Self, GaitParameterError> {
        params.validate()?;
        let rate = pendulum_rate(params.com_height);
        let step = params.step_period;
        let double_support = params.double_support_fraction * step;
        let single_support = step - double_support;
        let half_width = 0.5 * params.step_width;
        // Step 0 in step-local coordinates: the right foot (stance) at x = 0, y = −w/2.
        let piece = |start, zmp, rate| ZmpPiece { start, zmp, rate };
        // The ZMP crosses the step length (x) and the step width (y) during double support;
        // without double support the second piece is not used.
        let pieces = if double_support > 0.0 { 2 } else { 1 };
        let crossing = |distance: f64| {
            if double_support > 0.0 {
                distance / double_support
            } else {
                0.0
            }
        };
        let forward_zmp = [
            piece(0.0, 0.0, 0.0),
            piece(single_support, 0.0, crossing(params.step_length)),
        ];
        let lateral_zmp = [
            piece(0.0, -half_width, 0.0),
            piece(single_support, -half_width, crossing(params.step_width)),
        ];
        let forward =
            AxisMotion::periodic(rate, step, &forward_zmp[..pieces], 1.0, params.step_length);
        let lateral = AxisMotion::periodic(rate, step, &lateral_zmp[..pieces], -1.0, 0.0);
        let mut pattern = ReferencePattern {
            params,
            rate,
            single_support,
            forward,
            lateral,
            x_min: 0.0,
        };
        pattern.x_min = pattern.find_x_min();
        Ok(pattern)
    }

    /// The parameters this pattern was built from.
    pub fn parameters(&self) -> &GaitParameters {
        &self.params
    }

    /// Duration of the gait cycle (two steps), s: the period of every foot coordinate.
    pub fn cycle_period(&self) -> f64 {
        2.0 * self.params.step_period
    }

    /// Duration of one step, s.
    pub fn step_period(&self) -> f64 {
        self.params.step_period
    }

    /// Duration of single support (one swing), s.
    pub fn single_support_time(&self) -> f64 {
        self.single_support
    }

    /// Duration of one double-support phase, s.
    pub fn double_support_time(&self) -> f64 {
        self.params.step_period - self.single_support
    }

    /// ω₀ = √(g/z_c), 1/s.
    pub fn pendulum_rate(&self) -> f64 {
        self.rate
    }

    /// Lift-off and touchdown times of a leg's swing within the cycle, s.
    pub fn swing_interval(&self, leg: Leg) -> [f64; 2] {
        let start = match leg {
            Leg::Left => 0.0,
            Leg::Right => self.params.step_period,
        };
        [start, start + self.single_support]
    }

    /// Which feet carry the robot at time `t` (periodic).
    pub fn support_at(&self, t: f64) -> Support {
        let (step, tau) = self.step_and_time(t);
        if tau >= self.single_support {
            Support::Double
        } else if step == 0 {
            Support::Right
        } else {
            Support::Left
        }
    }

    /// Lateral sway amplitude of the hip about the midline, m (closed form,
    /// [`lipm_sway_amplitude`]). Each foot's hip-frame y spans ±step_width/2 ± this.
    pub fn sway_amplitude(&self) -> f64 {
        let p = &self.params;
        lipm_sway_amplitude(
            p.step_width,
            p.step_period,
            p.double_support_fraction,
            p.com_height,
        )
    }

    /// Stance-foot excursion in the hip frame, m (closed form, [`lipm_stance_excursion`]).
    pub fn stance_excursion(&self) -> f64 {
        let p = &self.params;
        lipm_stance_excursion(
            p.step_length,
            p.step_period,
            p.double_support_fraction,
            p.com_height,
        )
    }

    /// [min, max] of each foot's hip-frame x over a cycle, m (symmetric about 0). Wider than the
    /// stance excursion by the swing foot's backward drift after lift-off (and the matching
    /// forward reach before touchdown); linear in step length at fixed timing.
    pub fn x_range(&self) -> [f64; 2] {
        [self.x_min, -self.x_min]
    }

    /// [min, max] of a foot's hip-frame y over a cycle, m: ±w/2 ∓ sway.
    pub fn y_range(&self, leg: Leg) -> [f64; 2] {
        let half_width = 0.5 * self.params.step_width;
        let centre = match leg {
            Leg::Left => half_width,
            Leg::Right => -half_width,
        };
        let sway = self.sway_amplitude();
        [centre - sway, centre + sway]
    }

    /// [min, max] of each foot's hip-frame z over a cycle, m: [−hip_height, −hip_height + clearance].
    pub fn z_range(&self) -> [f64; 2] {
        let p = &self.params;
        [-p.hip_height, -p.hip_height + p.clearance]
    }

    /// Both feet's positions in the hip frame at time `t` (any t; periodic with the cycle).
    pub fn feet_at(&self, t: f64) -> Feet {
        self.feet_motion_at(t).position
    }

    /// Both feet's positions, velocities and accelerations in the hip frame at time `t`.
    pub fn feet_motion_at(&self, t: f64) -> FeetMotion {
        let p = &self.params;
        let (step, tau) = self.step_and_time(t);
        // Step 1 is step 0 mirrored in y: the left foot stands, the right one swings.
        let sign = if step == 0 { 1.0 } else { -1.0 };
        let fwd = self.forward.at(tau);
        let lat = self.lateral.at(tau);
        let half_width = 0.5 * p.step_width;

        let stance = (
            [-fwd.x, -sign * (half_width + lat.x), -p.hip_height],
            [-fwd.v, -sign * lat.v, 0.0],
            [-fwd.a, -sign * lat.a, 0.0],
        );

        let (world_x, world_v, world_a, lift, lift_v, lift_a) = if tau < self.single_support {
            let ss = self.single_support;
            let u = tau / ss;
            let (m, dm, ddm) = minimum_jerk(u);
            let (b, db, ddb) = swing_bump(u);
            let travel = 2.0 * p.step_length;
            let c = p.clearance;
            (
                -p.step_length + travel * m,
                travel * dm / ss,
                travel * ddm / (ss * ss),
                c * b,
                c * db / ss,
                c * ddb / (ss * ss),
            )
        } else {
            (p.step_length, 0.0, 0.0, 0.0, 0.0, 0.0)
        };
        let swing = (
            [
                world_x - fwd.x,
                sign * (half_width - lat.x),
                -p.hip_height + lift,
            ],
            [world_v - fwd.v, -sign * lat.v, lift_v],
            [world_a - fwd.a, -sign * lat.a, lift_a],
        );

        let (left, right) = if step == 0 {
            (swing, stance)
        } else {
            (stance, swing)
        };
        FeetMotion {
            position: Feet {
                left: left.0,
                right: right.0,
            },
            velocity: Feet {
                left: left.1,
                right: right.1,
            },
            acceleration: Feet {
                left: left.2,
                right: right.2,
            },
        }
    }

    /// The CoM and ZMP in the world frame at time `t` (not periodic: the CoM advances one step
    /// length per step; any t, including negative).
    pub fn com_at(&self, t: f64) -> ComState {
        let step = self.params.step_period;
        let mut k = (t / step).floor();
        let mut tau = t - k * step;
        if tau >= step {
            tau -= step;
            k += 1.0;
        }
        let sign = if k.rem_euclid(2.0) == 0.0 { 1.0 } else { -1.0 };
        let advance = k * self.params.step_length;
        let fwd = self.forward.at(tau);
        let lat = self.lateral.at(tau);
        ComState {
            position: [advance + fwd.x, sign * lat.x],
            velocity: [fwd.v, sign * lat.v],
            acceleration: [fwd.a, sign * lat.a],
            zmp: [advance + fwd.zmp, sign * lat.zmp],
        }
    }

    /// Samples `periods` whole cycles from t = 0 (left lift-off), both ends included, so one
    /// period gives a closed curve whose last sample repeats the first. The interval is
    /// duration / round(duration · rate_hz), i.e. the rate is adjusted (by less than half a
    /// sample per recording) so the samples land on the cycle boundaries.
    pub fn sample(&self, rate_hz: f64, periods: u32) -> Result<Demonstration, SamplingError> {
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(SamplingError::InvalidRate { rate_hz });
        }
        if periods == 0 {
            return Err(SamplingError::NoPeriods);
        }
        let duration = f64::from(periods) * self.cycle_period();
        let intervals = (duration * rate_hz).round().max(1.0);
        if intervals + 1.0 > MAX_SAMPLES as f64 {
            return Err(SamplingError::TooManySamples {
                samples: intervals + 1.0,
                max: MAX_SAMPLES,
            });
        }
        let count = intervals as usize + 1;
        let dt = duration / intervals;
        let time: Vec<f64> = (0..count).map(|i| i as f64 * dt).collect();
        let feet = time.iter().map(|&t| self.feet_at(t)).collect();
        Ok(Demonstration::from_trusted(time, feet))
    }

    /// (step index 0 or 1 within the cycle, time since that step began).
    fn step_and_time(&self, t: f64) -> (usize, f64) {
        let step = self.params.step_period;
        let mut in_cycle = t.rem_euclid(2.0 * step);
        if in_cycle >= 2.0 * step {
            in_cycle -= 2.0 * step;
        }
        if in_cycle < step {
            (0, in_cycle)
        } else {
            (1, in_cycle - step)
        }
    }

    /// The hip-frame x minimum of the swing foot: where its velocity crosses zero in the first
    /// half of the swing. The velocity (world minimum-jerk speed minus the decelerating CoM speed)
    /// rises monotonically there, so bisection finds the single root.
    fn find_x_min(&self) -> f64 {
        let (mut lo, mut hi) = (0.0, 0.5 * self.single_support);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            if self.feet_motion_at(mid).velocity.left[0] < 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        self.feet_at(0.5 * (lo + hi)).left[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DS_CASES: [f64; 3] = [0.0, 0.1, 0.3];

    fn pattern_with(change: impl FnOnce(&mut GaitParameters)) -> ReferencePattern {
        let mut params = GaitParameters::PROTOTYPE;
        change(&mut params);
        ReferencePattern::new(params).expect("valid test parameters")
    }

    fn pattern(double_support_fraction: f64) -> ReferencePattern {
        pattern_with(|p| p.double_support_fraction = double_support_fraction)
    }

    /// Deterministic, irregular times covering several cycles, negative ones included.
    fn times(p: &ReferencePattern, count: usize) -> impl Iterator<Item = f64> {
        let cycle = p.cycle_period();
        (0..count).map(move |i| -cycle + (i as f64 * 0.618_033_988_749_895 % 1.0) * 3.0 * cycle)
    }

    fn max_diff(a: &Feet, b: &Feet) -> f64 {
        a.left
            .iter()
            .chain(&a.right)
            .zip(b.left.iter().chain(&b.right))
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }

    /// Event times within the cycle: lift-offs, touchdowns, step boundaries.
    fn events(p: &ReferencePattern) -> Vec<f64> {
        let (t, ss) = (p.step_period(), p.single_support_time());
        vec![0.0, ss, t, t + ss, 2.0 * t]
    }

    #[test]
    fn positions_and_velocities_repeat_every_cycle() {
        for ds in DS_CASES {
            let p = pattern(ds);
            for t in times(&p, 500) {
                let now = p.feet_motion_at(t);
                for later in [t + p.cycle_period(), t - 3.0 * p.cycle_period()] {
                    let then = p.feet_motion_at(later);
                    assert!(
                        max_diff(&now.position, &then.position) < 1e-12,
                        "ds {ds} t {t}"
                    );
                    assert!(
                        max_diff(&now.velocity, &then.velocity) < 1e-10,
                        "ds {ds} t {t}"
                    );
                }
            }
        }
    }

    #[test]
    fn legs_are_half_a_cycle_apart() {
        for ds in DS_CASES {
            let p = pattern(ds);
            let half = 0.5 * p.cycle_period();
            for t in times(&p, 500) {
                let now = p.feet_motion_at(t);
                let then = p.feet_motion_at(t + half);
                assert!(max_diff(&then.position, &now.position.mirrored()) < 1e-12);
                assert!(max_diff(&then.velocity, &now.velocity.mirrored()) < 1e-10);
            }
        }
    }

    #[test]
    fn lift_off_and_touchdown_have_zero_vertical_velocity() {
        for ds in DS_CASES {
            let p = pattern(ds);
            for leg in [Leg::Left, Leg::Right] {
                let axis = if leg == Leg::Left { 0 } else { 1 };
                for event in p.swing_interval(leg) {
                    let m = p.feet_motion_at(event);
                    let (v, a) = (m.velocity.leg(leg)[2], m.acceleration.leg(leg)[2]);
                    assert!(
                        v.abs() < 1e-12 && a.abs() < 1e-9,
                        "{leg:?} at {event}: {v} {a}"
                    );
                    // And from the positions alone: z − z_ground = O(Δt³) on both sides.
                    let h = 1e-3;
                    for side in [-h, h] {
                        let dz = p.feet_at(event + side).leg(leg)[2] + p.parameters().hip_height;
                        assert!(
                            dz.abs() < 1e-6,
                            "{leg:?} {axis} z rises by {dz} within 1 ms"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn feet_velocity_is_continuous_at_every_event() {
        for ds in DS_CASES {
            let p = pattern(ds);
            for event in events(&p) {
                let before = p.feet_motion_at(event - 1e-9);
                let after = p.feet_motion_at(event + 1e-9);
                assert!(max_diff(&before.position, &after.position) < 1e-8);
                assert!(
                    max_diff(&before.velocity, &after.velocity) < 1e-7,
                    "ds {ds} at {event}"
                );
            }
        }
    }

    #[test]
    fn swing_peak_is_exactly_the_clearance() {
        for clearance in [0.02, 0.04, 0.07] {
            for ds in DS_CASES {
                let p = pattern_with(|g| {
                    g.clearance = clearance;
                    g.double_support_fraction = ds;
                });
                let h = p.parameters().hip_height;
                let [lift_off, touchdown] = p.swing_interval(Leg::Left);
                let mid = 0.5 * (lift_off + touchdown);
                assert!((p.feet_at(mid).left[2] + h - clearance).abs() < 1e-9);
                let peak = (0..=10_000)
                    .map(|i| lift_off + (touchdown - lift_off) * i as f64 / 10_000.0)
                    .map(|t| p.feet_at(t).left[2] + h)
                    .fold(f64::MIN, f64::max);
                assert!(
                    (peak - clearance).abs() < 1e-9,
                    "peak {peak} vs {clearance}"
                );
                assert_eq!(p.z_range(), [-h, -h + clearance]);
            }
        }
    }

    #[test]
    fn supporting_feet_are_on_the_ground() {
        for ds in DS_CASES {
            let p = pattern(ds);
            let ground = -p.parameters().hip_height;
            let mut seen_double = false;
            for t in times(&p, 2000) {
                let feet = p.feet_at(t);
                let on_ground: &[Leg] = match p.support_at(t) {
                    Support::Left => &[Leg::Left],
                    Support::Right => &[Leg::Right],
                    Support::Double => {
                        seen_double = true;
                        &[Leg::Left, Leg::Right]
                    }
                };
                for &leg in on_ground {
                    assert_eq!(feet.leg(leg)[2], ground, "{leg:?} at {t}");
                }
            }
            assert_eq!(seen_double, ds > 0.0);
        }
    }

    #[test]
    fn com_obeys_the_linear_inverted_pendulum() {
        // Central second difference with h = 1e-4 s: truncation h²/12·|x⁗| with
        // |x⁗| = ω₀⁴|x − p| ≤ 307·0.2 gives < 6e-8 m/s²; rounding 4ε|x|/h² with |x| < 2 m gives
        // < 2e-7 m/s². Against ω₀²|x − p| of order 1 m/s², a tolerance of 1e-6 m/s² leaves the
        // LIPM nowhere to hide. Boundaries, where a ZMP jump or kink breaks the smoothness, are
        // skipped.
        let h = 1e-4;
        for ds in DS_CASES {
            let p = pattern(ds);
            let w2 = p.pendulum_rate().powi(2);
            let mut checked = 0;
            for t in times(&p, 2000) {
                let tau = t.rem_euclid(p.step_period());
                let near = |b: f64| (tau - b).abs() < 3.0 * h;
                if near(0.0) || near(p.single_support_time()) || near(p.step_period()) {
                    continue;
                }
                let (a, b, c) = (p.com_at(t - h), p.com_at(t), p.com_at(t + h));
                for axis in 0..2 {
                    let numeric =
                        (a.position[axis] - 2.0 * b.position[axis] + c.position[axis]) / (h * h);
                    let lipm = w2 * (b.position[axis] - b.zmp[axis]);
                    assert!(
                        (numeric - lipm).abs() < 1e-6,
                        "ds {ds} t {t}: {numeric} {lipm}"
                    );
                    assert!((b.acceleration[axis] - lipm).abs() < 1e-12);
                }
                checked += 1;
            }
            assert!(checked > 1800);
        }
    }

    #[test]
    fn zmp_stays_at_the_stance_foot_and_moves_linearly_in_double_support() {
        for ds in DS_CASES {
            let p = pattern(ds);
            let (s, half_w) = (p.parameters().step_length, 0.5 * p.parameters().step_width);
            for t in times(&p, 1000) {
                let zmp = p.com_at(t).zmp;
                let k = (t / p.step_period()).floor();
                let tau = t - k * p.step_period();
                let side = if k.rem_euclid(2.0) == 0.0 { -1.0 } else { 1.0 };
                let expected = if tau < p.single_support_time() {
                    [k * s, side * half_w]
                } else {
                    let u = (tau - p.single_support_time()) / p.double_support_time();
                    [k * s + u * s, side * half_w * (1.0 - 2.0 * u)]
                };
                assert!(
                    (zmp[0] - expected[0]).abs() < 1e-12 && (zmp[1] - expected[1]).abs() < 1e-12
                );
            }
        }
    }

    #[test]
    fn com_is_continuous_across_segment_boundaries() {
        for ds in DS_CASES {
            let p = pattern(ds);
            for k in -2..4 {
                for within in [0.0, p.single_support_time()] {
                    let t = k as f64 * p.step_period() + within;
                    let (before, after) = (p.com_at(t - 1e-12), p.com_at(t));
                    for axis in 0..2 {
                        assert!((before.position[axis] - after.position[axis]).abs() < 1e-11);
                        assert!((before.velocity[axis] - after.velocity[axis]).abs() < 1e-10);
                    }
                }
            }
        }
    }

    #[test]
    fn com_advances_one_step_per_step() {
        for ds in DS_CASES {
            let p = pattern(ds);
            let s = p.parameters().step_length;
            for t in times(&p, 200) {
                let (a, b) = (p.com_at(t), p.com_at(t + p.step_period()));
                assert!((b.position[0] - a.position[0] - s).abs() < 1e-12);
                assert!((b.position[1] + a.position[1]).abs() < 1e-12);
                assert!(a.velocity[0] > 0.0, "the hip never stops or goes back");
            }
        }
    }

    #[test]
    fn matches_an_independent_numerical_solution() {
        // Lateral CoM state at t = 0 from RK4 shooting in Python (dt = 0.1 ms, prototype with
        // 10 % double support): y = −0.0106391, ẏ = −0.287779.
        let c = pattern(0.1).com_at(0.0);
        assert!(
            (c.position[1] - -0.010_639_14).abs() < 1e-7,
            "{}",
            c.position[1]
        );
        assert!(
            (c.velocity[1] - -0.287_779_25).abs() < 1e-6,
            "{}",
            c.velocity[1]
        );
        // Without double support, Kajita's primitive: y(0) = 0, ẏ(0) = −(w/2)ω₀·tanh(ω₀T/2).
        let p = pattern(0.0);
        let c = p.com_at(0.0);
        let w0 = p.pendulum_rate();
        assert!(c.position[1].abs() < 1e-15);
        assert!((c.velocity[1] + 0.09 * w0 * (0.35 * w0).tanh()).abs() < 1e-12);
        // Forward: x(t) = (s/2)·sinh(ω₀(t − T/2))/sinh(ω₀T/2) relative to the stance foot.
        for t in [0.0, 0.1, 0.35, 0.6] {
            let expected = 0.1 * (w0 * (t - 0.35)).sinh() / (0.35 * w0).sinh();
            assert!((p.com_at(t).position[0] - expected).abs() < 1e-12);
        }
    }

    #[test]
    fn closed_forms_match_the_solved_pattern() {
        for ds in DS_CASES {
            let p = pattern(ds);
            // Sway: |y| at mid single support, where ẏ = 0, and nowhere larger.
            let mid = 0.5 * p.single_support_time();
            let c = p.com_at(mid);
            assert!((c.position[1].abs() - p.sway_amplitude()).abs() < 1e-12);
            assert!(c.velocity[1].abs() < 1e-12);
            let widest = times(&p, 5000)
                .map(|t| p.com_at(t).position[1].abs())
                .fold(0.0, f64::max);
            assert!(widest <= p.sway_amplitude() + 1e-12);
            let [lo, hi] = p.y_range(Leg::Left);
            for t in times(&p, 2000) {
                let y = p.feet_at(t).left[1];
                assert!(y >= lo - 1e-12 && y <= hi + 1e-12);
            }
            // Stance excursion: touchdown x − lift-off x of the same foot.
            let [_, touchdown] = p.swing_interval(Leg::Left);
            let lift_off = p.cycle_period();
            let excursion = p.feet_at(touchdown).left[0] - p.feet_at(lift_off - 1e-15).left[0];
            assert!((excursion - p.stance_excursion()).abs() < 1e-12, "ds {ds}");
        }
        assert!((pattern(0.0).stance_excursion() - 0.2).abs() < 1e-15);
    }

    #[test]
    fn sway_agrees_with_the_published_table() {
        // biped-model-and-gait.md §2, w = 0.17 m, rounded to 1 mm.
        let table = [(0.55, [0.032, 0.041, 0.055]), (0.65, [0.029, 0.037, 0.051])];
        for (com_height, sways) in table {
            for (step_period, expected) in [0.5, 0.6, 0.8].into_iter().zip(sways) {
                let sway = lipm_sway_amplitude(0.17, step_period, 0.0, com_height);
                assert!(
                    (sway - expected).abs() <= 0.0005 + 1e-12,
                    "{sway} vs {expected}"
                );
            }
        }
    }

    #[test]
    fn x_range_is_the_true_extent_and_scales_with_step_length() {
        for ds in DS_CASES {
            let p = pattern(ds);
            let [lo, hi] = p.x_range();
            let (mut seen_lo, mut seen_hi) = (f64::MAX, f64::MIN);
            for i in 0..100_000 {
                let feet = p.feet_at(p.cycle_period() * i as f64 / 100_000.0);
                for x in [feet.left[0], feet.right[0]] {
                    seen_lo = seen_lo.min(x);
                    seen_hi = seen_hi.max(x);
                }
            }
            // Sampling misses the extremum by at most ½·|ẍ|·(Δt/2)² < 1e-9 m.
            assert!(seen_lo >= lo - 1e-12 && seen_hi <= hi + 1e-12);
            assert!(seen_lo - lo < 1e-8 && hi - seen_hi < 1e-8, "{lo} {seen_lo}");
            assert!(
                hi - lo > p.stance_excursion(),
                "the swing drifts past the stance range"
            );
            for k in [0.5, 1.25] {
                let scaled = pattern_with(|g| {
                    g.double_support_fraction = ds;
                    g.step_length *= k;
                });
                let [slo, shi] = scaled.x_range();
                assert!(((shi - slo) / (hi - lo) - k).abs() < 1e-9);
                for t in times(&p, 100) {
                    let (a, b) = (p.feet_at(t), scaled.feet_at(t));
                    assert!((b.left[0] - k * a.left[0]).abs() < 1e-12);
                    assert_eq!(b.left[1], a.left[1], "step length leaves y alone");
                }
            }
        }
    }

    #[test]
    fn the_period_changes_the_shape_not_just_the_scale() {
        let sway: Vec<f64> = [0.4, 0.7, 1.4]
            .iter()
            .map(|&t| lipm_sway_amplitude(0.18, t, 0.0, 0.56))
            .collect();
        // Doubling the period neither doubles the sway nor keeps it: it saturates towards w/2.
        let ratio = sway[2] / sway[1];
        assert!(ratio > 1.2 && ratio < 1.9, "ratio {ratio}");
        assert!(sway[1] / sway[0] > ratio, "concave in the period");
        assert!(sway[2] < 0.09);
        // Normalised curves at the same phase differ: a time-scaled copy would coincide.
        let short = pattern_with(|g| g.step_period = 0.5);
        let long = pattern_with(|g| g.step_period = 1.0);
        let mut largest = 0.0_f64;
        for i in 0..200 {
            let phase = i as f64 / 200.0;
            let norm = |p: &ReferencePattern, axis: usize| {
                let feet = p.feet_at(phase * p.cycle_period());
                let [lo, hi] = match axis {
                    0 => p.x_range(),
                    _ => p.y_range(Leg::Left),
                };
                (feet.left[axis] - lo) / (hi - lo)
            };
            for axis in 0..2 {
                largest = largest.max((norm(&short, axis) - norm(&long, axis)).abs());
            }
        }
        assert!(largest > 0.02, "normalised shapes differ by {largest}");
    }

    #[test]
    fn analytic_derivatives_match_finite_differences() {
        let h = 1e-6;
        for ds in DS_CASES {
            let p = pattern(ds);
            for t in times(&p, 1000) {
                let tau = t.rem_euclid(p.step_period());
                if events(&p).iter().any(|&e| (tau - e).abs() < 1e-5) {
                    continue;
                }
                let (a, b) = (p.feet_motion_at(t - h), p.feet_motion_at(t + h));
                let m = p.feet_motion_at(t);
                for leg in [Leg::Left, Leg::Right] {
                    for axis in 0..3 {
                        let dv =
                            (b.position.leg(leg)[axis] - a.position.leg(leg)[axis]) / (2.0 * h);
                        let da =
                            (b.velocity.leg(leg)[axis] - a.velocity.leg(leg)[axis]) / (2.0 * h);
                        assert!((dv - m.velocity.leg(leg)[axis]).abs() < 1e-7, "t {t}");
                        assert!((da - m.acceleration.leg(leg)[axis]).abs() < 1e-5, "t {t}");
                    }
                }
            }
        }
    }

    #[test]
    fn swing_foot_leaves_and_lands_at_rest_in_the_world() {
        for ds in DS_CASES {
            let p = pattern(ds);
            for leg in [Leg::Left, Leg::Right] {
                for event in p.swing_interval(leg) {
                    let m = p.feet_motion_at(event);
                    let com = p.com_at(event);
                    let foot_v = m.velocity.leg(leg);
                    // Hip-frame velocity = −CoM velocity: the foot does not move in the world.
                    assert!((foot_v[0] + com.velocity[0]).abs() < 1e-12);
                    assert!((foot_v[1] + com.velocity[1]).abs() < 1e-12);
                }
            }
        }
    }

    #[test]
    fn prototype_numbers() {
        let p = pattern(0.0);
        assert!((p.sway_amplitude() - 0.050_510_895).abs() < 1e-9);
        assert!((p.cycle_period() - 1.4).abs() < 1e-15);
        let q = pattern(0.1);
        assert!((q.sway_amplitude() - 0.050_369_508).abs() < 1e-9);
        assert!((q.stance_excursion() - 0.229_964_410).abs() < 1e-9);
    }

    #[test]
    fn speed_and_period_constructors_agree() {
        let g = GaitParameters::PROTOTYPE;
        let by_speed = GaitParameters::from_speed(
            0.2,
            0.2 / 0.7,
            g.step_width,
            g.hip_height,
            g.clearance,
            g.double_support_fraction,
            g.com_height,
        )
        .unwrap();
        assert!((by_speed.step_period - 0.7).abs() < 1e-15);
        let by_period = GaitParameters::from_step_period(0.2, 0.18, 0.56, 0.04, 0.7, 0.0, 0.56);
        assert_eq!(by_period, Ok(g));
        assert!((g.forward_speed() - 0.2 / 0.7).abs() < 1e-15);
    }

    #[test]
    fn invalid_parameters_are_refused_by_name() {
        type Case = (GaitParameter, fn(&mut GaitParameters), f64);
        let cases: [Case; 8] = [
            (GaitParameter::StepLength, |g| g.step_length = -0.1, -0.1),
            (GaitParameter::StepWidth, |g| g.step_width = 0.9, 0.9),
            (GaitParameter::HipHeight, |g| g.hip_height = 0.0, 0.0),
            (GaitParameter::Clearance, |g| g.clearance = 0.5, 0.5),
            (GaitParameter::StepPeriod, |g| g.step_period = 0.05, 0.05),
            (
                GaitParameter::DoubleSupportFraction,
                |g| g.double_support_fraction = 0.6,
                0.6,
            ),
            (
                GaitParameter::ComHeight,
                |g| g.com_height = f64::INFINITY,
                f64::INFINITY,
            ),
            (
                GaitParameter::StepLength,
                |g| g.step_length = f64::NAN,
                f64::NAN,
            ),
        ];
        for (parameter, change, bad) in cases {
            let mut g = GaitParameters::PROTOTYPE;
            change(&mut g);
            let error = ReferencePattern::new(g).unwrap_err();
            let (min, max) = parameter.allowed_range();
            match error {
                GaitParameterError::OutOfRange {
                    parameter: p,
                    value,
                    min: lo,
                    max: hi,
                } => {
                    assert_eq!(p, parameter);
                    assert!(value == bad || (value.is_nan() && bad.is_nan()));
                    assert_eq!((lo, hi), (min, max));
                }
                other => panic!("{other:?}"),
            }
            let message = error.to_string();
            assert!(message.contains(parameter.name()), "{message}");
            assert!(message.contains(&format!("[{min}, {max}]")), "{message}");
        }
        let g = GaitParameters::PROTOTYPE;
        assert!(matches!(
            g.with_forward_speed(2.0),
            Err(GaitParameterError::SpeedOutOfReach { step_period, .. }) if step_period == 0.1
        ));
        assert!(matches!(
            g.with_forward_speed(0.0),
            Err(GaitParameterError::OutOfRange {
                parameter: GaitParameter::ForwardSpeed,
                ..
            })
        ));
        let zero_step = GaitParameters {
            step_length: 0.0,
            ..g
        };
        assert!(zero_step.with_forward_speed(0.3).is_err());
        assert!(GaitParameters::from_step_period(0.2, 0.18, 0.56, 0.04, 3.5, 0.0, 0.56).is_err());
    }

    #[test]
    fn stepping_in_place_has_no_forward_motion() {
        let p = pattern_with(|g| g.step_length = 0.0);
        assert_eq!(p.x_range(), [0.0, 0.0]);
        for t in times(&p, 100) {
            assert_eq!(p.feet_at(t).left[0], 0.0);
        }
    }

    #[test]
    fn sampling_gives_closed_whole_cycles() {
        let p = pattern(0.1);
        let demo = p.sample(200.0, 2).unwrap();
        assert_eq!(demo.len(), 561);
        assert_eq!(demo.time()[0], 0.0);
        assert!((demo.duration() - 2.0 * p.cycle_period()).abs() < 1e-12);
        for (t, feet) in demo.time().iter().zip(demo.feet()) {
            assert_eq!(*feet, p.feet_at(*t));
        }
        let (first, last) = (demo.feet()[0], demo.feet()[demo.len() - 1]);
        assert!(max_diff(&first, &last) < 1e-12);
        // 7 Hz does not divide 1.4 s evenly: the interval is adjusted to land on the cycle.
        let odd = p.sample(7.0, 1).unwrap();
        assert_eq!(odd.len(), 11);
        assert!((odd.duration() - 1.4).abs() < 1e-12);
        assert_eq!(
            p.sample(0.0, 1),
            Err(SamplingError::InvalidRate { rate_hz: 0.0 })
        );
        assert!(p.sample(f64::NAN, 1).is_err());
        assert_eq!(p.sample(100.0, 0), Err(SamplingError::NoPeriods));
        assert!(matches!(
            p.sample(1e9, 100),
            Err(SamplingError::TooManySamples { .. })
        ));
    }
}
