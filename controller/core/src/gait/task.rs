//! Task variables ↔ DMP parameters: the paper's claim that in task space the DMPs' r, ω and g
//! relate directly to step length, hip height, foot clearance and forward velocity, made into
//! a documented, tested mapping.
//!
//! # What a demonstration does
//! [`TaskEstimate::from_feet`] measures the task variables of any demonstration in the hip
//! frame (the project's reference pattern or an external motion capture) over one period:
//! - hip height h = −(lowest sole z); clearance c = z range of a foot;
//! - step width w = distance between the feet's mean lateral positions (midpoints of their y
//!   ranges);
//! - forward speed v: at every instant the lower foot is the stance foot, fixed on the ground, so
//!   the hip moves at −ẋ of that foot; v is its mean over the period, and the step length is
//!   s = v·T/2 (two steps per cycle of period T);
//! - double-support fraction: the share of the cycle with both feet at the lowest level.
//!
//! # The mapping (per coordinate, both legs alike)
//! With the demonstration's learned parameters (g₀, r₀) per DMP and its estimate
//! (s₀, v₀, c₀, h₀, w₀), a request (s, v, c, h, w) becomes:
//!
//! | coordinate | parameter | rule |
//! |---|---|---|
//! | all | ω | ω = π·v/s (a cycle of two steps of length s at speed v) |
//! | X | r | r = r₀·s/s₀ (step length scales the stride) |
//! | X | g | g = g₀ + x_offset (the feet's fore-aft centre, fixed) |
//! | Y | g | g = g₀ ± (w − w₀)/2 (step width moves the feet apart) |
//! | Y | r | r = r₀·A(T′, h)/A(T₀, h₀), A the linear inverted pendulum's closed-form sway |
//! | Z | r | r = r₀·c/c₀ (clearance scales the swing bump) |
//! | Z | g | g = (g₀ − r₀) − (h − h₀) + r (the stance sole stays at −h) |
//!
//! The start/stop ramp λ ∈ [0, 1] multiplies every r (Z's g follows, so the stance sole stays
//! on the ground): at λ = 0 the DMPs rest at their offsets, which is the standing pose.
//!
//! Lateral sway is not a free parameter of the paper; deriving its amplitude from the pendulum
//! for the commanded step period keeps the walk dynamically consistent at other speeds.

use ipc_schema::{refusal, task_field, GaitReply, TaskVariables};

use super::demo_csv::{Demonstration, DEFAULT_MIN_SAMPLES};
use super::pattern::{lipm_sway_amplitude, Feet};
use crate::leg::{Leg, PerLeg};

/// Feet whose heights differ by no more than this are level, both on the ground (m).
const LEVEL_FEET: f64 = 1e-9;
/// Times closer than this are the same sample time (s): the period's end may fall a rounding
/// error past the last sample.
const SAME_TIME: f64 = 1e-9;
/// A clearance below this is no lift at all (m): a tenth of a millimetre.
const MIN_CLEARANCE: f64 = 1e-4;
/// A mean speed below this is no walk (m/s): a tenth of a millimetre per second.
const MIN_SPEED: f64 = 1e-4;
/// A foot is down within this share of the clearance of the lowest level: exact contact in a
/// computed pattern, whose swing bump leaves the ground as u³; a noisy capture would need a
/// wider band.
const DOWN_BAND: f64 = 1e-5;

/// Why task variables could not be measured or mapped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TaskError {
    /// Too few samples in the period.
    #[error(
        "the demonstration has {0} samples in one period; at least {DEFAULT_MIN_SAMPLES} are needed"
    )]
    TooShort(usize),
    /// The period is not positive or longer than the record.
    #[error("period {period} s does not fit the record of {duration} s")]
    BadPeriod {
        /// Period asked.
        period: f64,
        /// Record length.
        duration: f64,
    },
    /// The demonstration does not walk forward (no stance-foot motion).
    #[error("the demonstration does not walk forward (measured speed {0} m/s)")]
    NotWalking(f64),
    /// The feet never leave the ground.
    #[error("the demonstration's feet never lift (clearance {0} m)")]
    NoClearance(f64),
}

/// Task variables measured from a demonstration (metres, seconds).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TaskEstimate {
    /// s: forward distance per step.
    pub step_length: f64,
    /// v: mean forward speed.
    pub speed: f64,
    /// c: peak lift of a foot above the stance level.
    pub clearance: f64,
    /// h: hip height above the stance sole.
    pub hip_height: f64,
    /// w: lateral distance between the feet's mean positions.
    pub step_width: f64,
    /// Share of the cycle with both feet on the ground.
    pub double_support_fraction: f64,
    /// T: period of the gait cycle (two steps).
    pub cycle_period: f64,
}

impl TaskEstimate {
    /// Measures one period of `demo` starting at its first sample.
    pub fn from_feet(demo: &Demonstration, period: f64) -> Result<Self, TaskError> {
        let t = demo.time();
        let feet = demo.feet();
        let duration = demo.duration();
        if !(period > 0.0 && period <= duration + SAME_TIME) {
            return Err(TaskError::BadPeriod { period, duration });
        }
        let t0 = t[0];
        // Samples in [t0, t0 + T).
        let n = t
            .iter()
            .take_while(|&&ti| ti < t0 + period - SAME_TIME)
            .count();
        if n < DEFAULT_MIN_SAMPLES {
            return Err(TaskError::TooShort(n));
        }
        let z = |i: usize, leg: Leg| feet[i][leg][2];
        let mut zmin = f64::INFINITY;
        let mut zmax = PerLeg::splat(f64::NEG_INFINITY);
        let mut zlo = PerLeg::splat(f64::INFINITY);
        let mut ylo = PerLeg::splat(f64::INFINITY);
        let mut yhi = PerLeg::splat(f64::NEG_INFINITY);
        for i in 0..n {
            for leg in Leg::BOTH {
                let p = feet[i][leg];
                zmin = zmin.min(p[2]);
                zmax[leg] = zmax[leg].max(p[2]);
                zlo[leg] = zlo[leg].min(p[2]);
                ylo[leg] = ylo[leg].min(p[1]);
                yhi[leg] = yhi[leg].max(p[1]);
            }
        }
        let clearance = 0.5 * ((zmax.left - zlo.left) + (zmax.right - zlo.right));
        if clearance < MIN_CLEARANCE {
            return Err(TaskError::NoClearance(clearance));
        }
        let band = DOWN_BAND * clearance;
        let x = |i: usize, leg: Leg| feet[i][leg][0];
        let mut distance = 0.0;
        let mut both = 0.0;
        for i in 0..n {
            let j = (i + 1) % n;
            let dt = if i + 1 < n {
                t[i + 1] - t[i]
            } else {
                t0 + period - t[i]
            };
            if z(i, Leg::Left) <= zmin + band && z(i, Leg::Right) <= zmin + band {
                both += dt;
            }
            // Hip displacement over the interval: minus the stance foot's, the stance foot being
            // the lower one (fixed on the ground). Level feet are both down; average them.
            let dx = |leg: Leg| x(j, leg) - x(i, leg);
            let dz = z(i, Leg::Left) - z(i, Leg::Right);
            let stance_dx = if dz.abs() <= LEVEL_FEET {
                0.5 * (dx(Leg::Left) + dx(Leg::Right))
            } else if dz < 0.0 {
                dx(Leg::Left)
            } else {
                dx(Leg::Right)
            };
            distance -= stance_dx;
        }
        let speed = distance / period;
        if speed.is_nan() || speed <= MIN_SPEED {
            return Err(TaskError::NotWalking(speed));
        }
        Ok(Self {
            step_length: 0.5 * distance,
            speed,
            clearance,
            hip_height: -zmin,
            step_width: 0.5 * (ylo.left + yhi.left) - 0.5 * (ylo.right + yhi.right),
            double_support_fraction: both / period,
            cycle_period: period,
        })
    }

    /// The step period T/2.
    pub fn step_period(&self) -> f64 {
        0.5 * self.cycle_period
    }
}

/// What a user asks of the walk.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskRequest {
    /// Step length (m).
    pub step_length: f64,
    /// Forward speed (m/s).
    pub speed: f64,
    /// Foot clearance (m).
    pub clearance: f64,
    /// Hip height (m).
    pub hip_height: f64,
    /// Step width (m).
    pub step_width: f64,
}

impl TaskRequest {
    /// The demonstration's own task variables.
    pub fn of(e: &TaskEstimate) -> Self {
        Self {
            step_length: e.step_length,
            speed: e.speed,
            clearance: e.clearance,
            hip_height: e.hip_height,
            step_width: e.step_width,
        }
    }

    /// The step period s/v (s).
    pub fn step_period(&self) -> f64 {
        self.step_length / self.speed
    }
}

/// One of the task variables an operator may change while the robot walks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TaskVariable {
    /// Step length s (m).
    StepLength,
    /// Forward speed v (m/s).
    Speed,
    /// Swing-foot clearance c (m).
    Clearance,
    /// Hip height h above the stance sole (m).
    HipHeight,
}

impl TaskVariable {
    /// Every variable, in the wire's bit order.
    pub const ALL: [TaskVariable; 4] = [
        TaskVariable::StepLength,
        TaskVariable::Speed,
        TaskVariable::Clearance,
        TaskVariable::HipHeight,
    ];

    /// The name in configs, scripts, the wire and messages (`step_length`, …).
    pub const fn name(self) -> &'static str {
        match self {
            TaskVariable::StepLength => "step_length",
            TaskVariable::Speed => "speed",
            TaskVariable::Clearance => "clearance",
            TaskVariable::HipHeight => "hip_height",
        }
    }

    /// Its unit.
    pub const fn unit(self) -> &'static str {
        match self {
            TaskVariable::Speed => "m/s",
            _ => "m",
        }
    }

    /// Its bit in a wire request's field mask (`ipc_schema::task_field`).
    pub const fn wire_bit(self) -> u32 {
        match self {
            TaskVariable::StepLength => task_field::STEP_LENGTH,
            TaskVariable::Speed => task_field::SPEED,
            TaskVariable::Clearance => task_field::CLEARANCE,
            TaskVariable::HipHeight => task_field::HIP_HEIGHT,
        }
    }

    /// The variable of a wire bit, if it is one.
    pub fn from_wire_bit(bit: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|v| v.wire_bit() == bit)
    }

    /// Its value in `t`.
    pub const fn of(self, t: &TaskRequest) -> f64 {
        match self {
            TaskVariable::StepLength => t.step_length,
            TaskVariable::Speed => t.speed,
            TaskVariable::Clearance => t.clearance,
            TaskVariable::HipHeight => t.hip_height,
        }
    }

    fn slot(self, t: &mut TaskRequest) -> &mut f64 {
        match self {
            TaskVariable::StepLength => &mut t.step_length,
            TaskVariable::Speed => &mut t.speed,
            TaskVariable::Clearance => &mut t.clearance,
            TaskVariable::HipHeight => &mut t.hip_height,
        }
    }

    fn wire_slot(self, t: &mut TaskVariables) -> &mut f64 {
        match self {
            TaskVariable::StepLength => &mut t.step_length,
            TaskVariable::Speed => &mut t.speed,
            TaskVariable::Clearance => &mut t.clearance,
            TaskVariable::HipHeight => &mut t.hip_height,
        }
    }
}

/// A change of some task variables: the ones given change, the others stay. What an operator's
/// request, a script's `set`, the command line's `--step-length …` and a reloaded
/// `[gait.target]` all are.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskUpdate {
    /// New step length (m).
    #[serde(default)]
    pub step_length: Option<f64>,
    /// New speed (m/s).
    #[serde(default)]
    pub speed: Option<f64>,
    /// New clearance (m).
    #[serde(default)]
    pub clearance: Option<f64>,
    /// New hip height (m).
    #[serde(default)]
    pub hip_height: Option<f64>,
}

impl TaskUpdate {
    /// The new value of `variable`, if given.
    pub const fn get(&self, variable: TaskVariable) -> Option<f64> {
        match variable {
            TaskVariable::StepLength => self.step_length,
            TaskVariable::Speed => self.speed,
            TaskVariable::Clearance => self.clearance,
            TaskVariable::HipHeight => self.hip_height,
        }
    }

    /// Gives `variable` the new value `value`.
    pub fn set(&mut self, variable: TaskVariable, value: f64) {
        let slot = match variable {
            TaskVariable::StepLength => &mut self.step_length,
            TaskVariable::Speed => &mut self.speed,
            TaskVariable::Clearance => &mut self.clearance,
            TaskVariable::HipHeight => &mut self.hip_height,
        };
        *slot = Some(value);
    }

    /// Whether nothing is given.
    pub fn is_empty(&self) -> bool {
        TaskVariable::ALL.iter().all(|v| self.get(*v).is_none())
    }

    /// The given variables with their new values, in the wire's bit order.
    pub fn given(&self) -> impl Iterator<Item = (TaskVariable, f64)> + '_ {
        TaskVariable::ALL
            .into_iter()
            .filter_map(|v| self.get(v).map(|x| (v, x)))
    }

    /// `base` with the given values in place, unchecked (see [`TaskLimits::apply`]).
    pub fn applied_to(&self, mut base: TaskRequest) -> TaskRequest {
        for (v, x) in self.given() {
            *v.slot(&mut base) = x;
        }
        base
    }

    /// The update a wire request carries: the variables whose bit is set in `fields` (other
    /// bits select nothing).
    pub fn from_wire(fields: u32, values: &TaskVariables) -> Self {
        let mut u = Self::default();
        let mut copy = *values;
        for v in TaskVariable::ALL {
            if fields & v.wire_bit() != 0 {
                u.set(v, *v.wire_slot(&mut copy));
            }
        }
        u
    }

    /// The wire's field mask and values of this update (values not given are 0).
    pub fn to_wire(&self) -> (u32, TaskVariables) {
        let mut fields = 0;
        let mut values = TaskVariables::zeroed();
        for (v, x) in self.given() {
            fields |= v.wire_bit();
            *v.wire_slot(&mut values) = x;
        }
        (fields, values)
    }
}

/// The wire's view of a full set of task variables.
pub fn to_wire(t: &TaskRequest) -> TaskVariables {
    TaskVariables {
        step_length: t.step_length,
        speed: t.speed,
        clearance: t.clearance,
        hip_height: t.hip_height,
    }
}

/// `[gait.limits]`: the ranges `[lo, hi]` an operator may ask for, and the one check every
/// change of task variables goes through ([`TaskLimits::apply`]).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskLimits {
    /// Step length (m).
    pub step_length: [f64; 2],
    /// Forward speed (m/s).
    pub speed: [f64; 2],
    /// Swing clearance (m).
    pub clearance: [f64; 2],
    /// Hip height (m).
    pub hip_height: [f64; 2],
    /// Step period s/v (s).
    pub step_period: [f64; 2],
}

impl TaskLimits {
    /// The allowed range of `variable`.
    pub const fn range(&self, variable: TaskVariable) -> [f64; 2] {
        match variable {
            TaskVariable::StepLength => self.step_length,
            TaskVariable::Speed => self.speed,
            TaskVariable::Clearance => self.clearance,
            TaskVariable::HipHeight => self.hip_height,
        }
    }

    /// `base` with `update` applied, if every given value is finite and within its range and
    /// the resulting step period s/v is within its range; otherwise the first problem, in the
    /// wire's bit order. Allocation-free (the tick calls it).
    pub fn apply(
        &self,
        base: &TaskRequest,
        update: &TaskUpdate,
    ) -> Result<TaskRequest, LimitError> {
        let mut t = *base;
        for (variable, value) in update.given() {
            let [lo, hi] = self.range(variable);
            if !value.is_finite() {
                return Err(LimitError::NotFinite {
                    variable,
                    value,
                    lo,
                    hi,
                });
            }
            if value < lo || value > hi {
                return Err(LimitError::OutOfRange {
                    variable,
                    value,
                    lo,
                    hi,
                });
            }
            *variable.slot(&mut t) = value;
        }
        let period = t.step_period();
        let [lo, hi] = self.step_period;
        if !(period >= lo && period <= hi) {
            return Err(LimitError::Infeasible { period, lo, hi });
        }
        Ok(t)
    }
}

/// Why a change of task variables was refused: the one message of the controller's reply, the
/// command line, a reloaded config and a config checked at start-up.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum LimitError {
    /// A value is not a finite number.
    #[error("{} = {value} is not a finite number (allowed {lo} to {hi})", .variable.name())]
    NotFinite {
        /// Which.
        variable: TaskVariable,
        /// The value asked.
        value: f64,
        /// Lower end of the range.
        lo: f64,
        /// Upper end of the range.
        hi: f64,
    },
    /// A value is outside its range.
    #[error("{} = {value} is out of range (allowed {lo} to {hi})", .variable.name())]
    OutOfRange {
        /// Which.
        variable: TaskVariable,
        /// The value asked.
        value: f64,
        /// Lower end of the range.
        lo: f64,
        /// Upper end of the range.
        hi: f64,
    },
    /// Step length and speed together give a step period s/v outside its range.
    #[error("step_length / speed = {period:.3} s per step is outside {lo} to {hi} s")]
    Infeasible {
        /// s/v (s).
        period: f64,
        /// Lower end of the range.
        lo: f64,
        /// Upper end of the range.
        hi: f64,
    },
}

impl LimitError {
    /// The variable refused, or `None` for the step period (step length and speed together).
    pub const fn variable(&self) -> Option<TaskVariable> {
        match self {
            LimitError::NotFinite { variable, .. } | LimitError::OutOfRange { variable, .. } => {
                Some(*variable)
            }
            LimitError::Infeasible { .. } => None,
        }
    }

    /// The refused value's field under `section` (`gait.target.step_length`), or the step
    /// period's (`gait.target (step_length / speed)`).
    pub fn field_in(&self, section: &str) -> String {
        match self.variable() {
            Some(v) => format!("{section}.{}", v.name()),
            None => format!("{section} (step_length / speed)"),
        }
    }

    /// The refusal in a wire reply: its reason, field, value and range.
    pub fn fill_reply(&self, reply: &mut GaitReply) {
        match *self {
            LimitError::NotFinite {
                variable,
                value,
                lo,
                hi,
            } => {
                reply.reason = refusal::NOT_FINITE;
                reply.field = variable.wire_bit();
                reply.value = value;
                reply.lo = lo;
                reply.hi = hi;
            }
            LimitError::OutOfRange {
                variable,
                value,
                lo,
                hi,
            } => {
                reply.reason = refusal::OUT_OF_RANGE;
                reply.field = variable.wire_bit();
                reply.value = value;
                reply.lo = lo;
                reply.hi = hi;
            }
            LimitError::Infeasible { period, lo, hi } => {
                reply.reason = refusal::INFEASIBLE;
                reply.field = task_field::STEP_LENGTH | task_field::SPEED;
                reply.value = period;
                reply.lo = lo;
                reply.hi = hi;
            }
        }
    }

    /// The refusal a wire reply carries, if it is one of limits.
    pub fn from_reply(reply: &GaitReply) -> Option<Self> {
        let variable = TaskVariable::from_wire_bit(reply.field);
        match reply.reason {
            refusal::NOT_FINITE => Some(LimitError::NotFinite {
                variable: variable?,
                value: reply.value,
                lo: reply.lo,
                hi: reply.hi,
            }),
            refusal::OUT_OF_RANGE => Some(LimitError::OutOfRange {
                variable: variable?,
                value: reply.value,
                lo: reply.lo,
                hi: reply.hi,
            }),
            refusal::INFEASIBLE => Some(LimitError::Infeasible {
                period: reply.value,
                lo: reply.lo,
                hi: reply.hi,
            }),
            _ => None,
        }
    }
}

/// The six DMPs' parameters for one request: `[leg][axis]` with axes x, y, z.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DmpParameters {
    /// Oscillator frequency ω (rad/s).
    pub omega: f64,
    /// Offsets g (m).
    pub g: Feet,
    /// Amplitudes r (m).
    pub r: Feet,
}

/// The mapping from task variables to DMP parameters for one learned gait.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskMapping {
    /// What the demonstration does.
    pub base: TaskEstimate,
    /// Its learned offsets g₀, `[leg][axis]`.
    pub g0: Feet,
    /// Its learned amplitudes r₀.
    pub r0: Feet,
    /// Centre-of-mass height above the hip, for the pendulum's sway (m).
    pub com_above_hip: f64,
    /// Fore-aft offset of the feet's centre from the demonstration's (m).
    pub x_offset: f64,
}

impl TaskMapping {
    fn sway(&self, step_period: f64, hip_height: f64) -> f64 {
        lipm_sway_amplitude(
            self.base.step_width,
            step_period,
            self.base.double_support_fraction,
            hip_height + self.com_above_hip,
        )
    }

    /// DMP parameters for `req` with the amplitude ramp `lambda` ∈ [0, 1]. Pure, allocation-free.
    pub fn parameters(&self, req: &TaskRequest, lambda: f64) -> DmpParameters {
        self.parameters_with(req, lambda, self.sway_ratio(req))
    }

    /// The lateral sway of `req` against the demonstration's.
    fn sway_ratio(&self, req: &TaskRequest) -> f64 {
        let b = &self.base;
        self.sway(req.step_period(), req.hip_height) / self.sway(b.step_period(), b.hip_height)
    }

    /// [`TaskMapping::parameters`] with `req`'s sway ratio already computed.
    fn parameters_with(&self, req: &TaskRequest, lambda: f64, sway_ratio: f64) -> DmpParameters {
        let lambda = lambda.clamp(0.0, 1.0);
        let b = &self.base;
        let mut p = DmpParameters {
            omega: core::f64::consts::PI * req.speed / req.step_length,
            ..DmpParameters::default()
        };
        for leg in Leg::BOTH {
            let side = leg.sign();
            let [gx, gy, gz] = self.g0[leg];
            let [rx, ry, rz] = self.r0[leg];
            p.r[leg][0] = lambda * rx * req.step_length / b.step_length;
            p.g[leg][0] = gx + self.x_offset;
            p.r[leg][1] = lambda * ry * sway_ratio;
            p.g[leg][1] = gy + side * 0.5 * (req.step_width - b.step_width);
            p.r[leg][2] = lambda * rz * req.clearance / b.clearance;
            p.g[leg][2] = (gz - rz) - (req.hip_height - b.hip_height) + p.r[leg][2];
        }
        p
    }

    /// As [`TaskMapping::parameters`] with a ramp of its own per axis, `[x, y, z]` (see
    /// [`StagedRamp`]). Pure, allocation-free.
    pub fn parameters_per_axis(&self, req: &TaskRequest, lambda: [f64; 3]) -> DmpParameters {
        let sway_ratio = self.sway_ratio(req);
        let px = self.parameters_with(req, lambda[0], sway_ratio);
        let py = self.parameters_with(req, lambda[1], sway_ratio);
        let pz = self.parameters_with(req, lambda[2], sway_ratio);
        let mut p = px;
        for leg in Leg::BOTH {
            p.g[leg][1] = py.g[leg][1];
            p.r[leg][1] = py.r[leg][1];
            p.g[leg][2] = pz.g[leg][2];
            p.r[leg][2] = pz.r[leg][2];
        }
        p
    }

    /// The feet in the hip frame when the DMPs rest (λ = 0): the standing pose of `req`.
    pub fn standing_feet(&self, req: &TaskRequest) -> Feet {
        self.parameters(req, 0.0).g
    }
}

/// Where each axis' ramp lies within the walk's start/stop ramp λ: `[from, to]` of λ for the
/// axes x, y, z ([`StagedRamp`]).
pub type RampStages = [[f64; 2]; 3];

/// Starting (λ rising from 0 to 1): the lateral sway builds up first, with both feet still on
/// the ground; then the feet lift in place; then the step lengthens. A foot leaves the ground
/// only once the sway carries the body over the other foot (a scaled-down sway would leave the
/// zero-moment point between the feet, so the lifting foot would still be loaded and drag), and
/// it moves forward only once it is clear of the ground.
pub const START_STAGES: RampStages = [[0.75, 1.0], [0.0, 0.5], [0.5, 0.75]];

/// Stopping (λ falling from 1 to 0, read downwards): the step shortens to zero first (stepping
/// in place); then the sway and the lift fade together, ending in double support. A phase of
/// full sway with both feet down would rock the robot over a foot's outer edge.
pub const STOP_STAGES: RampStages = [[0.5, 1.0], [0.0, 0.5], [0.0, 0.5]];

/// The steepest axis ramp of the stages against λ (the narrowest `[from, to]` is ¼ of λ).
pub const STAGE_SLOPE: f64 = 4.0;

/// The walk's start/stop ramp staged per axis: each axis has its own amplitude factor in
/// [0, 1], which follows its stage of the overall ramp λ ([`START_STAGES`] while λ rises,
/// [`STOP_STAGES`] while it falls) at a bounded rate, so a reversal (a start while stopping, a
/// stop while starting) moves the factors continuously instead of switching tables.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StagedRamp {
    lambda: [f64; 3],
}

impl StagedRamp {
    /// At rest: every factor 0.
    pub const REST: Self = Self { lambda: [0.0; 3] };

    /// The factors `[x, y, z]` now.
    pub fn axes(&self) -> [f64; 3] {
        self.lambda
    }

    /// The factors the stages give for the overall ramp `lambda`, rising or falling.
    pub fn targets(lambda: f64, falling: bool) -> [f64; 3] {
        let l = if lambda.is_finite() {
            lambda.clamp(0.0, 1.0)
        } else {
            0.0
        };
        let stages = if falling { &STOP_STAGES } else { &START_STAGES };
        stages.map(|[a, b]| ((l - a) / (b - a)).clamp(0.0, 1.0))
    }

    /// Moves each factor towards its target for `lambda` by at most `max_step`, and returns
    /// the factors. With `max_step` ≥ [`STAGE_SLOPE`] × the change of λ in this tick the factors
    /// follow the stages exactly.
    pub fn advance(&mut self, lambda: f64, falling: bool, max_step: f64) -> [f64; 3] {
        let t = Self::targets(lambda, falling);
        let m = if max_step.is_finite() {
            max_step.max(0.0)
        } else {
            0.0
        };
        for (l, t) in self.lambda.iter_mut().zip(t) {
            *l += (t - *l).clamp(-m, m);
        }
        self.lambda
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::pattern::{GaitParameters, ReferencePattern};

    fn params(ds: f64) -> GaitParameters {
        GaitParameters {
            double_support_fraction: ds,
            ..GaitParameters::PROTOTYPE
        }
    }

    #[test]
    fn estimate_recovers_the_reference_patterns_parameters() {
        for ds in [0.0, 0.1, 0.2] {
            let p = params(ds);
            let pattern = ReferencePattern::new(p).unwrap();
            let demo = pattern.sample(1000.0, 1).unwrap();
            let e = TaskEstimate::from_feet(&demo, pattern.cycle_period()).unwrap();
            // The hip displacement is a sum of stance-foot differences, exact but for the few
            // samples next to lift-off and touchdown where the swing sole is within 1e-9 m of
            // the ground and is averaged with the stance foot (it moves by ~1e-8 m there).
            assert!((e.step_length - p.step_length).abs() < 1e-7, "{ds}: {e:?}");
            assert!((e.speed - p.forward_speed()).abs() < 1e-6, "{ds}: {e:?}");
            assert!((e.clearance - p.clearance).abs() < 1e-6, "{ds}: {e:?}");
            assert!((e.hip_height - p.hip_height).abs() < 1e-12, "{ds}: {e:?}");
            assert!((e.step_width - p.step_width).abs() < 1e-6, "{ds}: {e:?}");
            assert!(
                // The band counts ~4 ms around each lift-off and touchdown as double support.
                (e.double_support_fraction - ds).abs() < 0.02,
                "{ds}: {}",
                e.double_support_fraction
            );
        }
    }

    fn mapping() -> TaskMapping {
        let base = TaskEstimate {
            step_length: 0.2,
            speed: 0.2,
            clearance: 0.04,
            hip_height: 0.56,
            step_width: 0.18,
            double_support_fraction: 0.0,
            cycle_period: 2.0,
        };
        TaskMapping {
            base,
            g0: PerLeg {
                left: [0.01, 0.09, -0.54],
                right: [0.01, -0.09, -0.54],
            },
            r0: PerLeg::splat([0.13, 0.05, 0.02]),
            com_above_hip: 0.0,
            x_offset: 0.0,
        }
    }

    #[test]
    fn base_request_gives_the_learned_parameters() {
        let m = mapping();
        let p = m.parameters(&TaskRequest::of(&m.base), 1.0);
        assert!((p.omega - core::f64::consts::PI).abs() < 1e-12);
        for leg in Leg::BOTH {
            for k in 0..3 {
                assert!((p.g[leg][k] - m.g0[leg][k]).abs() < 1e-12);
                assert!((p.r[leg][k] - m.r0[leg][k]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn each_task_variable_moves_its_parameters() {
        let m = mapping();
        let base = TaskRequest::of(&m.base);
        let p0 = m.parameters(&base, 1.0);
        // Step length at the same step period: X amplitude scales, ω unchanged, sway unchanged.
        let p = m.parameters(
            &TaskRequest {
                step_length: 0.3,
                speed: 0.3,
                ..base
            },
            1.0,
        );
        assert!((p.r.left[0] / p0.r.left[0] - 1.5).abs() < 1e-12);
        assert!((p.omega - p0.omega).abs() < 1e-12);
        assert!((p.r.left[1] - p0.r.left[1]).abs() < 1e-12);
        // Faster at the same step length: ω up, sway (shorter period) down.
        let p = m.parameters(&TaskRequest { speed: 0.4, ..base }, 1.0);
        assert!((p.omega / p0.omega - 2.0).abs() < 1e-12);
        assert!(p.r.left[1] < p0.r.left[1]);
        // Clearance: Z amplitude scales and the stance level g − r stays.
        let p = m.parameters(
            &TaskRequest {
                clearance: 0.06,
                ..base
            },
            1.0,
        );
        assert!((p.r.right[2] / p0.r.right[2] - 1.5).abs() < 1e-12);
        assert!(((p.g.right[2] - p.r.right[2]) - (p0.g.right[2] - p0.r.right[2])).abs() < 1e-12);
        // Hip height: Z shifts down by the difference.
        let p = m.parameters(
            &TaskRequest {
                hip_height: 0.58,
                ..base
            },
            1.0,
        );
        assert!((p.g.left[2] - p0.g.left[2] + 0.02).abs() < 1e-12);
        // Step width: the feet move apart symmetrically.
        let p = m.parameters(
            &TaskRequest {
                step_width: 0.22,
                ..base
            },
            1.0,
        );
        assert!((p.g.left[1] - p0.g.left[1] - 0.02).abs() < 1e-12);
        assert!((p.g.right[1] - p0.g.right[1] + 0.02).abs() < 1e-12);
    }

    #[test]
    fn staged_ramp_orders_the_axes() {
        // Starting: sway first, then lift, then step.
        assert_eq!(StagedRamp::targets(0.25, false), [0.0, 0.5, 0.0]);
        assert_eq!(StagedRamp::targets(0.625, false), [0.0, 1.0, 0.5]);
        assert_eq!(StagedRamp::targets(0.875, false), [0.5, 1.0, 1.0]);
        // Stopping: the step goes first, then sway and lift together.
        assert_eq!(StagedRamp::targets(0.75, true), [0.5, 1.0, 1.0]);
        assert_eq!(StagedRamp::targets(0.25, true), [0.0, 0.5, 0.5]);
        for falling in [false, true] {
            assert_eq!(StagedRamp::targets(0.0, falling), [0.0; 3]);
            assert_eq!(StagedRamp::targets(1.0, falling), [1.0; 3]);
            assert_eq!(StagedRamp::targets(f64::NAN, falling), [0.0; 3]);
        }
        // Each stage is at least a quarter of the ramp wide.
        for [a, b] in START_STAGES.iter().chain(STOP_STAGES.iter()) {
            assert!(b - a >= 1.0 / STAGE_SLOPE - 1e-12);
        }
    }

    #[test]
    fn staged_ramp_follows_the_stages_and_reverses_continuously() {
        let n = 1000;
        let dl = 1.0 / n as f64;
        let mut r = StagedRamp::REST;
        let mut l = 0.0;
        for _ in 0..n {
            l += dl;
            let a = r.advance(l, false, STAGE_SLOPE * dl);
            let t = StagedRamp::targets(l, false);
            assert!(
                (0..3).all(|k| (a[k] - t[k]).abs() < 1e-9),
                "{l}: {a:?} vs {t:?}"
            );
        }
        assert_eq!(r.axes(), [1.0; 3]);
        // A start while stopping at λ = 0.3: the lift is higher in the stop's table than in the
        // start's; it comes down at the bounded rate, not in one tick.
        let mut r = StagedRamp::REST;
        let mut l = 1.0;
        r.advance(1.0, false, 1.0);
        while l > 0.3 {
            l -= dl;
            r.advance(l, true, STAGE_SLOPE * dl);
        }
        let before = r.axes();
        assert!((before[2] - 0.6).abs() < 1e-2, "{before:?}");
        let after = r.advance(l + dl, false, STAGE_SLOPE * dl);
        assert!((0..3).all(|k| (after[k] - before[k]).abs() <= STAGE_SLOPE * dl + 1e-12));
        for _ in 0..n {
            l = (l + dl).min(1.0);
            r.advance(l, false, STAGE_SLOPE * dl);
        }
        assert_eq!(r.axes(), [1.0; 3]);
    }

    #[test]
    fn per_axis_parameters_take_each_axis_from_its_own_ramp() {
        let m = mapping();
        let base = TaskRequest::of(&m.base);
        let p = m.parameters_per_axis(&base, [0.25, 1.0, 0.5]);
        for (k, l) in [0.25, 1.0, 0.5].into_iter().enumerate() {
            let q = m.parameters(&base, l);
            for leg in Leg::BOTH {
                assert_eq!(p.r[leg][k], q.r[leg][k]);
                assert_eq!(p.g[leg][k], q.g[leg][k]);
            }
        }
        assert_eq!(
            m.parameters_per_axis(&base, [0.7; 3]),
            m.parameters(&base, 0.7)
        );
    }

    #[test]
    fn at_rest_the_feet_stand_on_the_ground() {
        let m = mapping();
        let base = TaskRequest::of(&m.base);
        let feet = m.standing_feet(&base);
        for (_, f) in feet.iter() {
            assert!((f[2] + base.hip_height).abs() < 1e-12, "{f:?}");
        }
        let p = m.parameters(&base, 0.0);
        assert!(p.r.iter().all(|(_, r)| r.iter().all(|&r| r == 0.0)));
    }
}
