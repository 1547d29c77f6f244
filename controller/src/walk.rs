//! The walking pattern of the controller: the six DMPs on their shared oscillator, driven by
//! task variables through the gait's mapping, with the start and stop ramps.
//!
//! - **Start**: the amplitude ramp λ rises from 0 (the DMPs at rest at their offsets, which is
//!   the standing pose) to 1 over `start_steps` steps, so the first step is gentle. The axes
//!   take their turns within it ([`crate::gait::task::START_STAGES`]): the lateral sway builds
//!   up with both feet down, then the feet lift in place, then the step lengthens.
//! - **Walk**: every tick the mapped g and r become the DMPs' filtered targets; ω follows its
//!   target through a first-order filter, so a speed change never makes the feet jump.
//! - **Stop**: λ falls to 0 over `stop_steps` steps (the step shortens first, then sway and lift
//!   fade together, [`crate::gait::task::STOP_STAGES`]); when the feet have settled at their
//!   offsets the walk ends in double support.
//!
//! Pure and allocation-free per tick; the phase offset of π between the legs is structural
//! (one oscillator).

use crate::dmp::{Axis, BipedPrimitives, Leg, ModulationError, StepError};
use crate::gait::model::{apply_targets, GaitModel, GaitModelError};
use crate::gait::task::{StagedRamp, TaskMapping, TaskRequest, STAGE_SLOPE};

/// Where the walk is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WalkPhase {
    /// At rest at the offsets (standing).
    Stopped,
    /// λ rising.
    Starting,
    /// λ = 1.
    Walking,
    /// λ falling, or settling at the offsets.
    Stopping,
}

/// The ramps and filters of the walk.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WalkTiming {
    /// Steps over which the amplitudes ramp up.
    pub start_steps: f64,
    /// Steps over which they ramp down.
    pub stop_steps: f64,
    /// Time constant of the ω filter (s).
    pub omega_time_constant: f64,
}

/// One tick's foot targets in the hip frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FeetTargets {
    /// Positions `[left, right]` (m).
    pub position: [[f64; 3]; 2],
    /// Velocities (m/s).
    pub velocity: [[f64; 3]; 2],
}

/// Impact-triggered adaptation to ground the controller is not told (the paper's Section
/// III.B): per foot, an estimate of the ground's height under it relative to the nominal level,
/// from the swing foot's touchdown.
///
/// - Early touchdown (the foot hits higher ground in the second half of its swing): its Z DMP's
///   offset g rises by the height at which the contact came, so its descent stops there.
/// - Late touchdown (the planned touchdown passes without contact): the foot keeps descending
///   at `descent_speed` until contact; beyond `max_depth` the walk comes to a safe stop.
/// - The body follows the stance foot: both Z offsets move by the stance foot's ground height
///   (filtered with `body_time_constant`), so the hip height is kept relative to the new
///   support and the other leg takes the new height in turn.
///
/// ω is never touched: the walk's timing is kept. On level ground both estimates agree and the
/// offsets are the nominal ones.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptationConfig {
    /// Whether impacts adjust the DMPs.
    pub enabled: bool,
    /// Share of the swing (from its start) after which an impact counts as an early touchdown.
    pub early_after: f64,
    /// Impacts closer than this to the planned stance level are ordinary touchdowns (m).
    pub min_height: f64,
    /// Speed of the continued descent after a missed touchdown (m/s).
    pub descent_speed: f64,
    /// Deepest continued descent before a safe stop (m).
    pub max_depth: f64,
    /// Time constant of the body's move to the new support (s).
    pub body_time_constant: f64,
}

/// One tick's contact information for the adaptation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactInput {
    /// Touchdowns counted per foot since start (the sensor's impact counter).
    pub touchdowns: [u32; 2],
    /// Whether each foot is in contact now.
    pub contact: [bool; 2],
    /// Height of each sole relative to the hip, gravity-aligned (m): the measured sole
    /// position (forward kinematics of the measured joints) rotated by the IMU's attitude.
    pub sole_height: [f64; 2],
}

/// One adjustment, for telemetry.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Adjustment {
    /// The foot (0 left, 1 right).
    pub foot: usize,
    /// Z DMP offset g before and after (m).
    pub g: [f64; 2],
    /// Z DMP amplitude r before and after (m).
    pub r: [f64; 2],
    /// True for a late touchdown (descent continued), false for an early one.
    pub late: bool,
}

#[derive(Debug, Clone, Copy, Default)]
struct Adaptation {
    ground: [f64; 2],
    body: f64,
    last_touchdowns: Option<[u32; 2]>,
    descending: [bool; 2],
    depth: [f64; 2],
    /// Time since a touchdown still waiting for the foot to settle flat before it is measured
    /// (negative: none pending).
    settling: [f64; 2],
    safe_stop: bool,
    last: Option<Adjustment>,
}

/// Settled: every coordinate within this of its offset (m) and slower than 1 mm/s.
const SETTLED: f64 = 5e-4;

const AXES: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];
const LEGS: [Leg; 2] = [Leg::Left, Leg::Right];

/// Phase after the planned touchdown (rad) by which a foot on level ground has registered its
/// contact (the sensor debounces for a few milliseconds); later, a missing contact means the
/// ground is lower.
const LATE_GRACE: f64 = 0.1;

/// Phase after the planned touchdown (rad) within which a touchdown still belongs to this step.
const LATE_WINDOW: f64 = 0.6;

/// Time after a touchdown before the landed sole is measured (s): long enough for the foot to
/// settle flat.
const SETTLE_TIME: f64 = 0.03;

/// The walking pattern generator.
#[derive(Debug, Clone)]
pub struct Walker {
    prims: BipedPrimitives,
    mapping: TaskMapping,
    timing: WalkTiming,
    target: TaskRequest,
    lambda: f64,
    lambda_target: f64,
    staged: StagedRamp,
    omega: f64,
    phase: WalkPhase,
    adapt_config: Option<AdaptationConfig>,
    adapt: Adaptation,
}

impl Walker {
    /// A walker for `model`, at rest in the standing pose of `initial`.
    pub fn new(
        model: &GaitModel,
        timing: WalkTiming,
        initial: TaskRequest,
        x_offset: f64,
    ) -> Result<Self, GaitModelError> {
        let mut mapping = *model.mapping();
        mapping.x_offset = x_offset;
        let prims = model.primitives()?;
        let omega = mapping.parameters(&initial, 0.0).omega;
        let mut w = Self {
            prims,
            mapping,
            timing,
            target: initial,
            lambda: 0.0,
            lambda_target: 0.0,
            staged: StagedRamp::REST,
            omega,
            phase: WalkPhase::Stopped,
            adapt_config: None,
            adapt: Adaptation {
                settling: [-1.0; 2],
                ..Adaptation::default()
            },
        };
        w.rest()?;
        Ok(w)
    }

    /// Puts the DMPs at rest at the λ = 0 offsets of the target, phase 0.
    fn rest(&mut self) -> Result<(), ModulationError> {
        let p = self.mapping.parameters(&self.target, 0.0);
        self.omega = p.omega;
        self.prims.oscillator_mut().set_omega(p.omega)?;
        self.prims.oscillator_mut().set_phase(0.0)?;
        for leg in Leg::BOTH {
            for (k, axis) in AXES.iter().enumerate() {
                let d = self.prims.dmp_mut(leg, *axis);
                d.set_goal_immediately(p.g[leg.index()][k])?;
                d.set_amplitude_immediately(0.0)?;
                d.reset_state(p.g[leg.index()][k], 0.0)?;
            }
        }
        self.lambda = 0.0;
        self.lambda_target = 0.0;
        self.staged = StagedRamp::REST;
        self.phase = WalkPhase::Stopped;
        Ok(())
    }

    /// Turns the impact-triggered adaptation on (or off with `None`).
    pub fn set_adaptation(&mut self, config: Option<AdaptationConfig>) {
        self.adapt_config = config.filter(|c| c.enabled);
    }

    /// The ground heights under the feet as the adaptation estimates them (m), and the body's
    /// shift.
    pub fn ground_estimate(&self) -> ([f64; 2], f64) {
        (self.adapt.ground, self.adapt.body)
    }

    /// The adjustment made in the last tick, if any.
    pub fn last_adjustment(&self) -> Option<Adjustment> {
        self.adapt.last
    }

    /// Whether a missed touchdown went deeper than allowed (the walk is stopping).
    pub fn safe_stop(&self) -> bool {
        self.adapt.safe_stop
    }

    /// Feeds this tick's contact information to the adaptation (call before [`Walker::tick`]).
    pub fn observe_contacts(&mut self, input: &ContactInput, dt: f64) {
        self.adapt.last = None;
        let Some(cfg) = self.adapt_config else {
            self.adapt.last_touchdowns = Some(input.touchdowns);
            return;
        };
        let previous = self.adapt.last_touchdowns.replace(input.touchdowns);
        if !matches!(
            self.phase,
            WalkPhase::Walking | WalkPhase::Starting | WalkPhase::Stopping
        ) {
            return;
        }
        let swing = core::f64::consts::PI * (1.0 - self.mapping.base.double_support_fraction);
        let (phi, _) = self.phase_and_omega();
        for leg in 0..2 {
            let other = 1 - leg;
            let phase =
                (phi + leg as f64 * core::f64::consts::PI).rem_euclid(core::f64::consts::TAU);
            let in_swing = phase < swing;
            let touched = previous.is_some_and(|prev| input.touchdowns[leg] != prev[leg]);
            let near_touchdown = (in_swing && phase > cfg.early_after * swing)
                || (!in_swing && phase - swing < LATE_WINDOW)
                || self.adapt.descending[leg];
            let z = self.prims.dmp(LEGS[leg], Axis::Z);
            let before = (z.goal(), z.amplitude());
            if touched && near_touchdown {
                // Measure once the foot has settled flat: at first contact it may touch with an
                // edge, its sole reference point still above the ground.
                self.adapt.settling[leg] = 0.0;
                if self.adapt.descending[leg] {
                    // Stop the continued descent where the contact came.
                    self.adapt.descending[leg] = false;
                    self.adapt.last = Some(Adjustment {
                        foot: leg,
                        g: [before.0 + self.adapt.depth[leg], before.0],
                        r: [before.1, before.1],
                        late: true,
                    });
                }
            } else if self.adapt.settling[leg] >= 0.0 {
                self.adapt.settling[leg] += dt;
                if self.adapt.settling[leg] < SETTLE_TIME {
                    continue;
                }
                self.adapt.settling[leg] = -1.0;
                // The ground under the landed foot: the stance foot's ground plus the measured
                // height difference of the two soles.
                if input.contact[leg] && input.contact[other] && !self.adapt.descending[other] {
                    let measured = self.adapt.ground[other]
                        + (input.sole_height[leg] - input.sole_height[other]);
                    let change = measured - self.adapt.ground[leg];
                    if change.abs() > cfg.min_height {
                        self.adapt.ground[leg] = measured;
                        self.adapt.last = Some(Adjustment {
                            foot: leg,
                            g: [before.0, before.0 + change],
                            r: [before.1, before.1],
                            late: false,
                        });
                    }
                }
            } else if self.adapt.descending[leg] {
                // Late touchdown: keep descending at a bounded speed until contact.
                let step = cfg.descent_speed * dt;
                self.adapt.ground[leg] -= step;
                self.adapt.depth[leg] += step;
                if self.adapt.depth[leg] > cfg.max_depth {
                    self.adapt.safe_stop = true;
                    self.adapt.descending[leg] = false;
                }
            } else if !in_swing
                && phase - swing > LATE_GRACE
                && phase - swing < LATE_WINDOW
                && !input.contact[leg]
                && self.lambda > 0.5
            {
                // The planned touchdown passed without contact: the ground is lower.
                self.adapt.descending[leg] = true;
                self.adapt.depth[leg] = 0.0;
            }
        }
        // The body follows the stance foot's ground (the foot not in swing; both: their mean).
        let swinging: [bool; 2] = core::array::from_fn(|leg| {
            (phi + leg as f64 * core::f64::consts::PI).rem_euclid(core::f64::consts::TAU) < swing
        });
        // A foot still searching for the ground (late touchdown) is no support yet.
        let d = self.adapt.descending;
        let support = match (swinging, d) {
            (_, [true, true]) => None,
            ([true, false], [_, false]) | ([false, false], [true, false]) => {
                Some(self.adapt.ground[1])
            }
            ([false, true], [false, _]) | ([false, false], [false, true]) => {
                Some(self.adapt.ground[0])
            }
            ([false, false], [false, false]) => {
                Some(0.5 * (self.adapt.ground[0] + self.adapt.ground[1]))
            }
            _ => None,
        };
        if let Some(support) = support {
            let a = (dt / cfg.body_time_constant.max(dt)).min(1.0);
            self.adapt.body += a * (support - self.adapt.body);
        }
        if self.adapt.safe_stop {
            self.stop();
        }
    }

    /// Where the walk is.
    pub fn phase(&self) -> WalkPhase {
        self.phase
    }

    /// The amplitude ramp λ.
    pub fn lambda(&self) -> f64 {
        self.lambda
    }

    /// The target task variables.
    pub fn target(&self) -> &TaskRequest {
        &self.target
    }

    /// The mapping in use.
    pub fn mapping(&self) -> &TaskMapping {
        &self.mapping
    }

    /// The oscillator's phase φ (left leg) and ω.
    pub fn phase_and_omega(&self) -> (f64, f64) {
        let o = self.prims.oscillator();
        (o.phase(), o.omega())
    }

    /// The six DMPs' current g and r, `[leg][axis]`.
    pub fn parameters_now(&self) -> ([[f64; 3]; 2], [[f64; 3]; 2]) {
        let mut g = [[0.0; 3]; 2];
        let mut r = [[0.0; 3]; 2];
        for leg in Leg::BOTH {
            for (k, axis) in AXES.iter().enumerate() {
                let d = self.prims.dmp(leg, *axis);
                g[leg.index()][k] = d.goal();
                r[leg.index()][k] = d.amplitude();
            }
        }
        (g, r)
    }

    /// The standing pose of the target (λ = 0), `[left, right]`.
    pub fn standing_feet(&self) -> [[f64; 3]; 2] {
        self.mapping.standing_feet(&self.target)
    }

    /// The feet now.
    pub fn feet(&self) -> FeetTargets {
        let mut f = FeetTargets::default();
        for leg in Leg::BOTH {
            for (k, axis) in AXES.iter().enumerate() {
                let o = self.prims.dmp(leg, *axis).output();
                f.position[leg.index()][k] = o.y;
                f.velocity[leg.index()][k] = o.y_dot;
            }
        }
        f
    }

    /// Starts walking (from rest, or resumes while stopping).
    pub fn start(&mut self) -> Result<(), ModulationError> {
        if self.phase == WalkPhase::Stopped {
            self.rest()?;
        }
        self.lambda_target = 1.0;
        self.phase = WalkPhase::Starting;
        Ok(())
    }

    /// Ramps the walk down to standing.
    pub fn stop(&mut self) {
        if self.phase != WalkPhase::Stopped {
            self.lambda_target = 0.0;
            self.phase = WalkPhase::Stopping;
        }
    }

    /// New target task variables (checked by the caller); applied through the filters.
    pub fn set_target(&mut self, target: TaskRequest) {
        self.target = target;
    }

    /// One tick of `dt` seconds. Allocation-free.
    pub fn tick(&mut self, dt: f64) -> Result<FeetTargets, StepError> {
        if self.phase == WalkPhase::Stopped {
            return Ok(self.feet());
        }
        let step_period = self.target.step_period();
        let steps = if self.lambda_target > self.lambda {
            self.timing.start_steps
        } else {
            self.timing.stop_steps
        };
        let rate = 1.0 / (steps.max(1e-3) * step_period);
        let dl = (self.lambda_target - self.lambda).clamp(-rate * dt, rate * dt);
        self.lambda += dl;
        let falling = self.lambda_target < self.lambda || self.phase == WalkPhase::Stopping;
        let axes = self
            .staged
            .advance(self.lambda, falling, STAGE_SLOPE * rate * dt);
        let p = self.mapping.parameters_per_axis(&self.target, axes);
        let a = (dt / self.timing.omega_time_constant.max(dt)).min(1.0);
        self.omega += a * (p.omega - self.omega);
        let mut filtered = p;
        filtered.omega = self.omega;
        for leg in 0..2 {
            filtered.g[leg][2] += self.adapt.ground[leg] - self.adapt.body;
        }
        // Values from the mapping are finite for any checked target; a refusal keeps the
        // previous parameters.
        let _ = apply_targets(&mut self.prims, &filtered);
        let out = self.prims.tick(dt)?;
        let mut f = FeetTargets::default();
        for leg in 0..2 {
            for k in 0..3 {
                f.position[leg][k] = out.feet[leg][k].y;
                f.velocity[leg][k] = out.feet[leg][k].y_dot;
            }
        }
        match self.phase {
            WalkPhase::Starting if self.lambda >= 1.0 => self.phase = WalkPhase::Walking,
            WalkPhase::Stopping if self.lambda <= 0.0 => {
                let settled = (0..2).all(|leg| {
                    (0..3).all(|k| {
                        (f.position[leg][k] - p.g[leg][k]).abs() < SETTLED
                            && f.velocity[leg][k].abs() < 1e-3
                    })
                });
                if settled {
                    self.phase = WalkPhase::Stopped;
                }
            }
            _ => {}
        }
        Ok(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dmp::{DmpParams, PeriodSpec, Provenance};
    use crate::gait::model::learn_gait;
    use crate::gait::pattern::{GaitParameters, ReferencePattern};

    fn walker() -> Walker {
        let pattern = ReferencePattern::new(GaitParameters::PROTOTYPE).unwrap();
        let demo = pattern.sample(1000.0, 1).unwrap();
        let learned = learn_gait(
            &demo,
            &DmpParams::default(),
            PeriodSpec::SinglePeriod,
            Provenance::default(),
        )
        .unwrap();
        let model = GaitModel::new(learned, 0.0).unwrap();
        let timing = WalkTiming {
            start_steps: 3.0,
            stop_steps: 2.0,
            omega_time_constant: 0.3,
        };
        Walker::new(&model, timing, TaskRequest::of(model.base()), 0.0).unwrap()
    }

    #[test]
    fn start_walk_stop_is_continuous_and_ends_standing() {
        let mut w = walker();
        let stand = w.standing_feet();
        let dt = 1e-3;
        let mut last = w.feet().position;
        assert_eq!(last, stand);
        w.start().unwrap();
        let mut t: f64 = 0.0;
        let mut walked = false;
        while t < 20.0 {
            if (t - 8.0).abs() < 0.5 * dt {
                w.stop();
            }
            let f = w.tick(dt).unwrap();
            for leg in 0..2 {
                for k in 0..3 {
                    assert!(
                        (f.position[leg][k] - last[leg][k]).abs() < 2e-3,
                        "jump at {t}"
                    );
                    // The stance sole never goes below the ground.
                    if k == 2 {
                        assert!(
                            f.position[leg][2] > stand[leg][2] - 2e-3,
                            "{t}: {:?}",
                            f.position
                        );
                    }
                }
            }
            walked |= w.phase() == WalkPhase::Walking;
            last = f.position;
            t += dt;
            if w.phase() == WalkPhase::Stopped {
                break;
            }
        }
        assert!(walked, "never reached full amplitude");
        assert_eq!(w.phase(), WalkPhase::Stopped, "did not settle by {t} s");
        for leg in 0..2 {
            for k in 0..3 {
                assert!((last[leg][k] - stand[leg][k]).abs() < 1e-3);
            }
        }
    }

    #[test]
    fn speed_change_keeps_velocity_continuous() {
        let mut w = walker();
        w.start().unwrap();
        let dt = 1e-3;
        for _ in 0..6000 {
            w.tick(dt).unwrap();
        }
        let mut t = *w.target();
        t.speed *= 1.3;
        w.set_target(t);
        let mut prev = w.feet().velocity;
        for _ in 0..3000 {
            let f = w.tick(dt).unwrap();
            for leg in 0..2 {
                for k in 0..3 {
                    // Acceleration bounded: no velocity step (a step would be ~0.1 m/s in one tick).
                    assert!((f.velocity[leg][k] - prev[leg][k]).abs() < 0.03, "{k}");
                }
            }
            prev = f.velocity;
        }
        let (_, omega) = w.phase_and_omega();
        let want = w.mapping().parameters(&t, 1.0).omega;
        assert!((omega - want).abs() < 1e-3 * want, "{omega} vs {want}");
    }
}
