//! The walker: the six DMPs on their shared oscillator, driven by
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

use crate::dmp::{Axis, BipedPrimitives, ModulationError, StepError};
use crate::gait::learned::{apply_targets, LearnedGait, LearnedGaitError};
use crate::gait::pattern::Feet;
use crate::gait::task::{StagedRamp, TaskMapping, TaskRequest, STAGE_SLOPE};
use crate::leg::{Leg, PerLeg};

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
    /// Positions (m).
    pub position: Feet,
    /// Velocities (m/s).
    pub velocity: Feet,
}

/// Impact-triggered adaptation to ground the controller is not told (the paper's Section
/// III.B): per foot, an estimate of the ground's height under it relative to the level the walk
/// started on, from the swing foot's touchdowns (the sensor's impact counter).
///
/// - **How high the ground is**: at an impact, while the other foot stands on its ground, from
///   the measured soles (forward kinematics of the measured joints, gravity-aligned by the
///   IMU): their height difference is the grounds'; otherwise (the other foot already lifting)
///   from the command, the foot's commanded height above its planned stance level.
/// - **Early touchdown** (an impact after `early_after` of the swing on ground more than
///   `min_height` higher than planned): the new level is adopted at the planned touchdown, when
///   the foot's shape is at its stance part, so only the stance level moves (g by the height,
///   r unchanged). Meanwhile a foot whose impact came well above its planned level (more than
///   1.2 cm) has its descent stopped where the contact came: its Z DMP's amplitude r goes to 0
///   and its offset g to just above the contact height, so the DMP holds it there (the shape
///   has no more descent to give) and the stiff legs do not take the body's weight onto it
///   before its time; at the planned touchdown r returns to nominal above the new level.
/// - **Late touchdown** (the planned touchdown passes without contact): the foot keeps
///   descending at `descent_speed` (its offset g falls at that rate) until the impact, then
///   adopts that height the same way; with no contact within `max_depth` the walk comes to a
///   safe stop (the stop ramp, ending standing).
/// - **The body follows the support**: both Z offsets move by the stance foot's ground height
///   (filtered with `body_time_constant`), so the hip height is kept relative to the new
///   support and the other leg takes the new height in turn.
/// - **Stepping up after the other foot**: a foot whose ground is lower than the other's swings
///   higher by the difference (up to `max_lift`): r grows by half of it (the swing bump is 2r
///   high) and g with it, so its stance level stays.
///
/// ω is never touched: the walk's timing is kept. On level ground the estimates agree and the
/// parameters are the nominal ones; every change of them goes through the DMPs' goal and
/// amplitude filters, so they move there smoothly.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptationConfig {
    /// Whether impacts adjust the DMPs.
    pub enabled: bool,
    /// Share of the swing (from its start) after which an impact counts as a touchdown (an
    /// early one if the foot is still above its stance level); earlier impacts are ignored.
    pub early_after: f64,
    /// Contact heights closer than this to the planned stance level are ordinary touchdowns (m).
    pub min_height: f64,
    /// Speed of the continued descent after a missed touchdown (m/s).
    pub descent_speed: f64,
    /// Deepest continued descent before a safe stop (m).
    pub max_depth: f64,
    /// Time constant of the body's move to the new support (s).
    pub body_time_constant: f64,
    /// Largest extra swing height of a foot stepping up to the other foot's higher ground (m).
    pub max_lift: f64,
}

/// One tick's contact information for the adaptation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactInput {
    /// Touchdowns counted per foot since start (the sensor's impact counter).
    pub touchdowns: PerLeg<u32>,
    /// Whether each foot is in contact now.
    pub contact: PerLeg<bool>,
    /// Height of each sole relative to the hip, gravity-aligned (m): the measured sole
    /// position (forward kinematics of the measured joints) rotated by the IMU's attitude.
    pub sole_height: PerLeg<f64>,
    /// Extra height (m) above an early impact at which each foot is held until its planned
    /// touchdown: the ground feedback's lift over a rim when the impact's load sits at the toe
    /// (the toe met a riser, or the rim of a step the sole barely reaches), so the foot clears
    /// it and is set down on what lies beyond; 0 without it.
    pub hold_lift: PerLeg<f64>,
    /// An early impact meeting the partner's level (within [`JOIN_BAND`]) at least this far
    /// above the planned stance level holds the foot (m); [`HOLD_FROM`] without the ground
    /// feedback, and for every other impact.
    pub hold_from: f64,
}

/// What made an adjustment.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AdjustmentKind {
    /// An impact above the planned stance level: the descent held at the contact height.
    #[default]
    Early,
    /// The planned touchdown passed; the continued descent ended in an impact.
    Late,
    /// An impact at about the planned time, but more than `min_height` off the stance level.
    Ordinary,
    /// The planned touchdown of a held (early) foot: r back to nominal above the new level.
    Release,
    /// No contact within `max_depth`: safe stop.
    SafeStop,
}

/// One adjustment, for telemetry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Adjustment {
    /// The foot.
    pub foot: Leg,
    /// Its Z DMP's target offset g before and after (m).
    pub g: [f64; 2],
    /// Its Z DMP's target amplitude r before and after (m).
    pub r: [f64; 2],
    /// What made it.
    pub kind: AdjustmentKind,
}

/// Per-foot state of the adaptation within one step.
#[derive(Debug, Clone, Copy, Default)]
struct FootStep {
    /// In the swing at the last tick.
    swinging: bool,
    /// A touchdown (or contact) belongs to this step already.
    landed: bool,
    /// Early touchdown: the Z DMP holds the contact height until the planned touchdown.
    held: bool,
    /// The contact height above the planned stance level (m), while held.
    hold_above: f64,
    /// An early touchdown's change of ground height, adopted at the planned touchdown (m).
    pending: f64,
    /// Late touchdown: descending until contact.
    descending: bool,
    /// How far the continued descent went (m).
    depth: f64,
    /// Z target g before the continued descent (m).
    g_before: f64,
}

#[derive(Debug, Clone, Copy, Default)]
struct Adaptation {
    /// Ground height under each foot relative to the start level (m).
    ground: PerLeg<f64>,
    /// The body's shift, following the support's ground (m).
    body: f64,
    last_touchdowns: Option<PerLeg<u32>>,
    foot: PerLeg<FootStep>,
    /// The last tick's nominal Z targets (g, r) per leg and the Z ramp factor.
    nominal_z: PerLeg<(f64, f64)>,
    ramp_z: f64,
    /// The last tick's Z output per leg (m, hip frame): the command the robot executes.
    z_out: PerLeg<f64>,
    safe_stop: bool,
    last: Option<Adjustment>,
}

impl Adaptation {
    /// The adapted Z targets (g, r) of `leg` for nominal targets `(g, r)` at Z ramp factor
    /// `ramp`. Pure.
    fn z_targets(
        &self,
        cfg: &AdaptationConfig,
        leg: Leg,
        (g, r): (f64, f64),
        ramp: f64,
    ) -> (f64, f64) {
        let shift = self.ground[leg] - self.body;
        if self.foot[leg].held {
            // Hold the contact height: no shape (r = 0), the offset where the contact came.
            return (g - r + shift + self.foot[leg].hold_above, 0.0);
        }
        let lift = ramp * (self.ground[leg.other()] - self.ground[leg]).clamp(0.0, cfg.max_lift);
        (g + shift + 0.5 * lift, r + 0.5 * lift)
    }

    /// Changes `leg`'s ground estimate by `change`, within [`GROUND_LIMIT`] of the other's.
    fn adopt(&mut self, leg: Leg, change: f64) {
        let other = self.ground[leg.other()];
        self.ground[leg] =
            (self.ground[leg] + change).clamp(other - GROUND_LIMIT, other + GROUND_LIMIT);
    }

    /// How much higher (> 0) or lower the ground under `leg` is than planned, at an impact.
    /// While the other foot stands on its ground, measured: the soles' height difference (less
    /// the other's commanded lift, if it has begun to rise) is the grounds'. Otherwise (the
    /// other foot already in the air) from the command: the foot's height above its planned
    /// stance level when the impact came.
    fn measured_rise(&self, leg: Leg, input: &ContactInput) -> f64 {
        let other = leg.other();
        if input.contact[other] && !self.foot[other].descending {
            let lift = (self.z_out[other] - self.stance_level(other)).max(0.0);
            let diff = input.sole_height[leg] - (input.sole_height[other] - lift);
            self.ground[other] + diff - self.ground[leg]
        } else {
            self.z_out[leg] - self.stance_level(leg)
        }
    }

    /// The stance level of `leg` in the hip frame that the current targets plan (m).
    fn stance_level(&self, leg: Leg) -> f64 {
        let (g, r) = self.nominal_z[leg];
        g - r + self.ground[leg] - self.body
    }
}

/// Settled: every coordinate within this of its offset (m) …
const SETTLED: f64 = 5e-4;
/// … and slower than this (m/s).
const SETTLED_SPEED: f64 = 1e-3;

/// A foot whose planned touchdown passes without contact searches for lower ground only once
/// the walk's lift (the Z ramp factor) is past half its full height: in the first steps of a
/// start a barely lifted foot lands on time whatever the ground.
const SEARCH_FROM_LIFT: f64 = 0.5;

const AXES: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];

/// Phase after the planned touchdown (rad) by which a foot on level ground has registered its
/// contact (the sensor debounces for a few milliseconds); later, a missing contact means the
/// ground is lower.
const LATE_GRACE: f64 = 0.1;

/// Phase after the planned touchdown (rad) within which a touchdown still belongs to this step.
const LATE_WINDOW: f64 = 0.6;

/// How far above its impact an early foot is held until its planned touchdown (m).
const HOVER: f64 = 0.005;

/// An early touchdown at least this far above the planned stance level holds the foot there
/// (m); a nearer one lets the foot's descent go on into the ground, as on level ground where
/// the support leg's deflection makes every touchdown come 5 to 10 mm early.
pub const HOLD_FROM: f64 = 0.012;

/// A rise within this of the partner's ground less the foot's own meets the partner's level
/// (m): the step the partner has climbed, where [`ContactInput::hold_from`] applies.
const JOIN_BAND: f64 = 0.003;

/// Largest difference of the feet's ground estimates (m): beyond it an estimate is a fault, not
/// terrain. (Only differences matter to the walk: the body follows the support, so a level the
/// estimates share moves nothing.)
const GROUND_LIMIT: f64 = 0.25;

/// The walker: the six DMPs over the start, walk and stop ramps, with the ground adaptation.
#[derive(Debug, Clone)]
pub struct Walker {
    prims: BipedPrimitives,
    mapping: TaskMapping,
    /// A gait learned from several demonstrations: the mapping and weights follow the target.
    shape: Option<std::sync::Arc<crate::gait::multi::MultiGait>>,
    timing: WalkTiming,
    target: TaskRequest,
    lambda: f64,
    lambda_target: f64,
    staged: StagedRamp,
    omega: f64,
    phase: WalkPhase,
    adapt_config: Option<AdaptationConfig>,
    adapt: Adaptation,
    coupling: Option<Coupling>,
}

/// Coupling terms from balance feedback ([`crate::feedback`]) on the walk's DMPs: shifts of the
/// X and Y goals per leg and an offset of the ω target. Absent, the walk is the open-loop one.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Coupling {
    /// Goal shifts `[leg][x, y]` (m), scaled by the axes' start/stop ramps.
    placement: [[f64; 2]; 2],
    /// Added to the ω target (rad/s).
    omega_offset: f64,
}

impl Walker {
    /// A walker for `model`, at rest in the standing pose of `initial`.
    pub fn new(
        model: &LearnedGait,
        timing: WalkTiming,
        initial: TaskRequest,
        x_offset: f64,
    ) -> Result<Self, LearnedGaitError> {
        let mut mapping = model.mapping_for(&initial);
        mapping.x_offset = x_offset;
        let prims = model.primitives_for(&initial)?;
        let omega = mapping.parameters(&initial, 0.0).omega;
        let mut w = Self {
            prims,
            mapping,
            shape: model.shape().cloned(),
            timing,
            target: initial,
            lambda: 0.0,
            lambda_target: 0.0,
            staged: StagedRamp::REST,
            omega,
            phase: WalkPhase::Stopped,
            adapt_config: None,
            adapt: Adaptation::default(),
            coupling: None,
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
                d.set_goal_immediately(p.g[leg][k])?;
                d.set_amplitude_immediately(0.0)?;
                d.reset_state(p.g[leg][k], 0.0)?;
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

    /// Turns the feedback's coupling terms on (goal shifts and ω offset, initially zero) or off.
    pub fn set_coupling(&mut self, on: bool) {
        self.coupling = on.then(Coupling::default);
    }

    /// Shifts of the X and Y goals `[leg][x, y]` (m) from the next tick on, scaled by the axes'
    /// ramps (so they fade with the walk's amplitude). Ignored without coupling.
    pub fn set_placement(&mut self, shift: [[f64; 2]; 2]) {
        if let Some(c) = self.coupling.as_mut() {
            c.placement = shift;
        }
    }

    /// An offset of the ω target (rad/s), through the ω filter. Ignored without coupling.
    pub fn set_omega_offset(&mut self, offset: f64) {
        if let Some(c) = self.coupling.as_mut() {
            c.omega_offset = offset;
        }
    }

    /// Moves the shared oscillator's phase by `shift` (rad): a phase reset, both legs alike.
    pub fn shift_phase(&mut self, shift: f64) {
        let (phi, _) = self.phase_and_omega();
        // A finite shift of a phase in [0, 2π) is finite: the oscillator accepts it.
        let _ = self.prims.oscillator_mut().set_phase(phi + shift);
    }

    /// The phase of `leg` (0 left, 1 right) in [0, 2π): φ, or φ + π for the right leg. Its swing
    /// is [0, [`Walker::swing_span`]).
    pub fn leg_phase(&self, leg: usize) -> f64 {
        let (phi, _) = self.phase_and_omega();
        (phi + leg as f64 * core::f64::consts::PI).rem_euclid(core::f64::consts::TAU)
    }

    /// The phase span of a swing, π(1 − double-support fraction) (rad): a leg's planned
    /// touchdown is at this phase.
    pub fn swing_span(&self) -> f64 {
        core::f64::consts::PI * (1.0 - self.mapping.base.double_support_fraction)
    }

    /// The commanded ω of the target (rad/s).
    pub fn nominal_omega(&self) -> f64 {
        core::f64::consts::PI * self.target.speed / self.target.step_length
    }

    /// The axes' start/stop ramp factors `[x, y, z]` of the last tick, each in [0, 1].
    pub fn axis_ramps(&self) -> [f64; 3] {
        self.staged.axes()
    }

    /// Whether the walk is at full amplitude (λ = 1).
    pub fn walking_fully(&self) -> bool {
        self.phase == WalkPhase::Walking
    }

    /// The ground heights under the feet as the adaptation estimates them (m), and the body's
    /// shift.
    pub fn ground_estimate(&self) -> (PerLeg<f64>, f64) {
        (self.adapt.ground, self.adapt.body)
    }

    /// The adjustment made in the last tick, if any.
    pub fn last_adjustment(&self) -> Option<Adjustment> {
        self.adapt.last
    }

    /// Whether a foot searches for lower ground: its planned touchdown passed without contact,
    /// and its ground estimate descends at the adaptation's `descent_speed` until the impact.
    pub fn searching(&self) -> bool {
        self.adapt.foot.left.descending || self.adapt.foot.right.descending
    }

    /// Whether a missed touchdown went deeper than allowed (the walk is stopping).
    pub fn safe_stop(&self) -> bool {
        self.adapt.safe_stop
    }

    /// Feeds this tick's contact information to the adaptation (call before [`Walker::tick`]).
    /// Allocation-free.
    pub fn observe_contacts(&mut self, input: &ContactInput, dt: f64) {
        self.adapt.last = None;
        let previous = self.adapt.last_touchdowns.replace(input.touchdowns);
        let Some(cfg) = self.adapt_config else {
            return;
        };
        if self.phase == WalkPhase::Stopped {
            return;
        }
        let pi = core::f64::consts::PI;
        let swing = pi * (1.0 - self.mapping.base.double_support_fraction);
        let (phi, _) = self.phase_and_omega();
        for leg in Leg::BOTH {
            let phase = (phi + leg.phase_offset()).rem_euclid(core::f64::consts::TAU);
            let in_swing = phase < swing;
            let after = phase - swing;
            let touched = previous.is_some_and(|prev| input.touchdowns[leg] != prev[leg]);
            let nominal = self.adapt.nominal_z[leg];
            let ramp = self.adapt.ramp_z;
            let before = self.adapt.z_targets(&cfg, leg, nominal, ramp);
            let f = self.adapt.foot[leg];
            if in_swing && !f.swinging {
                // A new swing: the last step is done with.
                self.adapt.foot[leg] = FootStep {
                    swinging: true,
                    ..FootStep::default()
                };
                continue;
            }
            self.adapt.foot[leg].swinging = in_swing;
            if !in_swing && (f.held || f.pending != 0.0) {
                // The planned touchdown after an early one: the new level is adopted now, with
                // the foot's shape at its stance part (so the change moves the stance level
                // only, no bounce); a held foot gets its amplitude back.
                self.adapt.adopt(leg, f.pending);
                self.adapt.foot[leg].pending = 0.0;
                self.adapt.foot[leg].held = false;
                let kind = if f.held {
                    AdjustmentKind::Release
                } else {
                    AdjustmentKind::Early
                };
                self.record(&cfg, leg, before, kind);
                continue;
            }
            let counts = (in_swing && phase > cfg.early_after * swing)
                || (!in_swing && after < LATE_WINDOW)
                || f.descending;
            if touched && counts && !f.landed {
                self.adapt.foot[leg].landed = true;
                let delta = self.adapt.measured_rise(leg, input);
                if in_swing && !f.descending {
                    if delta > cfg.min_height {
                        // Early: the new level waits for the planned touchdown. A foot still
                        // far above its planned level is held where the impact came (the
                        // commanded height then: the support leg's deflection puts it a few
                        // millimetres off the estimate), just above it, so the stiff legs do not
                        // take the body's weight onto it before its time; a small rise the
                        // foot's own descent meets.
                        self.adapt.foot[leg].pending = delta;
                        // The lower threshold only where the foot meets the level its
                        // partner already stands on (a step the partner has climbed).
                        let joins = (delta
                            - (self.adapt.ground[leg.other()] - self.adapt.ground[leg]))
                            .abs()
                            < JOIN_BAND;
                        let hold_from = if joins { input.hold_from } else { HOLD_FROM };
                        if delta > hold_from {
                            self.adapt.foot[leg].held = true;
                            self.adapt.foot[leg].hold_above = self.adapt.z_out[leg]
                                - self.adapt.stance_level(leg)
                                + HOVER
                                + input.hold_lift[leg];
                            self.record(&cfg, leg, before, AdjustmentKind::Early);
                        }
                    }
                } else {
                    let kind = if f.descending {
                        self.adapt.foot[leg].descending = false;
                        Some(AdjustmentKind::Late)
                    } else if delta.abs() > cfg.min_height {
                        Some(AdjustmentKind::Ordinary)
                    } else {
                        None
                    };
                    if let Some(kind) = kind {
                        self.adapt.adopt(leg, delta);
                        let from = if kind == AdjustmentKind::Late {
                            (f.g_before, before.1)
                        } else {
                            before
                        };
                        self.record(&cfg, leg, from, kind);
                    }
                }
            } else if f.descending {
                // Late touchdown: keep descending at a bounded speed until contact.
                let step = cfg.descent_speed * dt;
                self.adapt.ground[leg] -= step;
                self.adapt.foot[leg].depth += step;
                if self.adapt.foot[leg].depth > cfg.max_depth {
                    self.adapt.foot[leg].descending = false;
                    self.adapt.foot[leg].landed = true;
                    self.adapt.safe_stop = true;
                    self.record(&cfg, leg, (f.g_before, before.1), AdjustmentKind::SafeStop);
                }
            } else if !in_swing && !f.landed && input.contact[leg] {
                // In contact at the planned touchdown without a new impact (it never lifted).
                self.adapt.foot[leg].landed = true;
            } else if !in_swing
                && !f.landed
                && !self.adapt.safe_stop
                && after > LATE_GRACE
                && after < LATE_WINDOW
                && ramp > SEARCH_FROM_LIFT
            {
                // The planned touchdown passed without contact: the ground is lower.
                self.adapt.foot[leg].descending = true;
                self.adapt.foot[leg].depth = 0.0;
                self.adapt.foot[leg].g_before = before.0;
            }
        }
        // The body follows the support's ground: the foot in contact and not in swing (both:
        // their mean); a foot still searching for the ground (late touchdown) is no support.
        let support = PerLeg::from_fn(|leg| {
            let f = &self.adapt.foot[leg];
            !f.swinging && !f.descending && input.contact[leg]
        });
        let ground = self.adapt.ground;
        let target = match (support.left, support.right) {
            (true, true) => Some(0.5 * (ground.left + ground.right)),
            (true, false) => Some(ground.left),
            (false, true) => Some(ground.right),
            (false, false) => None,
        };
        if let Some(target) = target {
            let a = (dt / cfg.body_time_constant.max(dt)).min(1.0);
            self.adapt.body += a * (target - self.adapt.body);
        }
        if self.adapt.safe_stop {
            self.stop();
        }
    }

    /// Logs an adjustment of `leg`'s Z targets from `before` to what they are now.
    fn record(
        &mut self,
        cfg: &AdaptationConfig,
        leg: Leg,
        before: (f64, f64),
        kind: AdjustmentKind,
    ) {
        let after = self
            .adapt
            .z_targets(cfg, leg, self.adapt.nominal_z[leg], self.adapt.ramp_z);
        self.adapt.last = Some(Adjustment {
            foot: leg,
            g: [before.0, after.0],
            r: [before.1, after.1],
            kind,
        });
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
    pub fn parameters_now(&self) -> (Feet, Feet) {
        let mut g = Feet::default();
        let mut r = Feet::default();
        for leg in Leg::BOTH {
            for (k, axis) in AXES.iter().enumerate() {
                let d = self.prims.dmp(leg, *axis);
                g[leg][k] = d.goal();
                r[leg][k] = d.amplitude();
            }
        }
        (g, r)
    }

    /// The standing pose of the target (λ = 0).
    pub fn standing_feet(&self) -> Feet {
        self.mapping.standing_feet(&self.target)
    }

    /// The feet now.
    pub fn feet(&self) -> FeetTargets {
        let mut f = FeetTargets::default();
        for leg in Leg::BOTH {
            for (k, axis) in AXES.iter().enumerate() {
                let o = self.prims.dmp(leg, *axis).output();
                f.position[leg][k] = o.y;
                f.velocity[leg][k] = o.y_dot;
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
        // A new walk: no step in progress (the ground estimates stay: the robot is still there).
        self.adapt.safe_stop = false;
        self.adapt.foot = PerLeg::default();
        // Touchdowns counted while the walk was not observing contacts (a stand-up after a
        // safe stop lands a swing foot) are not this walk's: its first tick sees no touchdown.
        self.adapt.last_touchdowns = None;
        Ok(())
    }

    /// Ends the walk at once, without the stop ramp (a safe stop: the controller takes the
    /// feet from here): the DMPs rest at the target's λ = 0 offsets, phase 0, and the next
    /// `start` begins a new walk. Allocation-free.
    pub fn abort(&mut self) {
        // The target was checked when it was set, so its offsets are finite and `rest` does
        // not refuse; should it, the walk is over all the same.
        let _ = self.rest();
        self.lambda = 0.0;
        self.lambda_target = 0.0;
        self.staged = StagedRamp::REST;
        self.phase = WalkPhase::Stopped;
        self.adapt.safe_stop = false;
        self.adapt.foot = PerLeg::splat(FootStep::default());
    }

    /// Ramps the walk down to standing.
    pub fn stop(&mut self) {
        if self.phase != WalkPhase::Stopped {
            self.lambda_target = 0.0;
            self.phase = WalkPhase::Stopping;
        }
    }

    /// New target task variables (checked by the caller); applied through the filters. A gait
    /// of several demonstrations takes the target's mapping and weights at once (the weights
    /// change the forcing's shape: y and ẏ stay continuous). Allocation-free.
    pub fn set_target(&mut self, target: TaskRequest) {
        self.target = target;
        if let Some(shape) = &self.shape {
            self.mapping = shape.mapping_at(&target, self.mapping.x_offset);
            // The mapping's weights are finite for any checked target; a refusal keeps the
            // previous ones.
            let _ = shape.apply_weights(&target, &mut self.prims);
        }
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
        let omega_target = match self.coupling {
            Some(c) => p.omega + c.omega_offset,
            None => p.omega,
        };
        self.omega += a * (omega_target - self.omega);
        let mut filtered = p;
        filtered.omega = self.omega;
        if let Some(c) = self.coupling {
            for leg in Leg::BOTH {
                filtered.g[leg][0] += axes[0] * c.placement[leg.index()][0];
                filtered.g[leg][1] += axes[1] * c.placement[leg.index()][1];
            }
        }
        if let Some(cfg) = self.adapt_config {
            self.adapt.ramp_z = axes[2];
            for leg in Leg::BOTH {
                let nominal = (p.g[leg][2], p.r[leg][2]);
                self.adapt.nominal_z[leg] = nominal;
                let (g, r) = self.adapt.z_targets(&cfg, leg, nominal, axes[2]);
                filtered.g[leg][2] = g;
                filtered.r[leg][2] = r;
            }
        }
        // Values from the mapping are finite for any checked target; a refusal keeps the
        // previous parameters.
        let _ = apply_targets(&mut self.prims, &filtered);
        let out = self.prims.tick(dt)?;
        let mut f = FeetTargets::default();
        for leg in Leg::BOTH {
            for k in 0..3 {
                f.position[leg][k] = out.feet[leg][k].y;
                f.velocity[leg][k] = out.feet[leg][k].y_dot;
            }
            self.adapt.z_out[leg] = f.position[leg][2];
        }
        match self.phase {
            WalkPhase::Starting if self.lambda >= 1.0 => self.phase = WalkPhase::Walking,
            WalkPhase::Stopping if self.lambda <= 0.0 => {
                let settled = Leg::BOTH.into_iter().all(|leg| {
                    (0..3).all(|k| {
                        (f.position[leg][k] - filtered.g[leg][k]).abs() < SETTLED
                            && f.velocity[leg][k].abs() < SETTLED_SPEED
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

/// The adaptation of `walk.toml`'s `[gait.adaptation]`, for the tests of the walk and of the
/// feedback on it.
#[cfg(test)]
pub(crate) const TEST_ADAPTATION: AdaptationConfig = AdaptationConfig {
    enabled: true,
    early_after: 0.5,
    min_height: 0.005,
    descent_speed: 0.15,
    max_depth: 0.06,
    body_time_constant: 0.15,
    max_lift: 0.05,
};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dmp::{DmpParams, PeriodSpec, Provenance};
    use crate::gait::learned::learn_gait;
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
        let model = LearnedGait::new(learned, 0.0).unwrap();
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
            for leg in Leg::BOTH {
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
        for leg in Leg::BOTH {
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
            for leg in Leg::BOTH {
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

    const ADAPT: AdaptationConfig = TEST_ADAPTATION;

    /// A kinematic stand-in robot: a perfect servo (the feet are where the walker puts them in
    /// the hip frame), the body resting on whichever foot holds it highest, the ground under a
    /// foot taken from `level(t)` while that foot is in the air above it, and a contact (a
    /// touchdown on each new one) when a sole is within 1 mm of its ground.
    struct World {
        ground: PerLeg<f64>,
        hip: f64,
        contact: PerLeg<bool>,
        touchdowns: PerLeg<u32>,
        t: f64,
        /// What the ground feedback's `hold_from` would pass ([`HOLD_FROM`] without it).
        hold_from: f64,
    }

    impl World {
        fn new() -> Self {
            World {
                ground: PerLeg::splat(0.0),
                hip: 0.0,
                contact: PerLeg::splat(true),
                touchdowns: PerLeg::splat(0),
                t: 0.0,
                hold_from: HOLD_FROM,
            }
        }

        fn sense(&mut self, w: &Walker, level: &dyn Fn(f64) -> f64) -> ContactInput {
            let z = w.feet().position.map(|p| p[2]);
            for leg in Leg::BOTH {
                // A foot in the air moves over the new ground; onto a rise only once above it
                // (the edge is not in the way of a foot that clears it).
                let new = level(self.t);
                if !self.contact[leg] && (new < self.ground[leg] || self.hip + z[leg] > new) {
                    self.ground[leg] = new;
                }
            }
            self.hip = Leg::BOTH
                .into_iter()
                .map(|leg| self.ground[leg] - z[leg])
                .fold(f64::NEG_INFINITY, f64::max);
            for leg in Leg::BOTH {
                let c = self.hip + z[leg] <= self.ground[leg] + 1e-3;
                if c && !self.contact[leg] {
                    self.touchdowns[leg] += 1;
                }
                self.contact[leg] = c;
            }
            ContactInput {
                touchdowns: self.touchdowns,
                contact: self.contact,
                // Upright body: the hip frame is gravity-aligned.
                sole_height: z,
                hold_lift: PerLeg::splat(0.0),
                hold_from: self.hold_from,
            }
        }
    }

    /// One tick of a [`Record`]: t, hip height, ground estimates, Z goals (adapted), Z goals
    /// (the reference walk's).
    type Tick = (f64, f64, PerLeg<f64>, PerLeg<f64>, PerLeg<f64>);

    /// What a walk over `level` did, next to the same walk without adaptation on flat ground.
    struct Record {
        adjustments: Vec<(f64, Adjustment)>,
        ticks: Vec<Tick>,
        /// Ticks at which a foot searched for lower ground ([`Walker::searching`]).
        searching: usize,
        walker: Walker,
    }

    fn walk_over(level: &dyn Fn(f64) -> f64, seconds: f64) -> Record {
        walk_over_holding(level, seconds, HOLD_FROM)
    }

    /// [`walk_over`] with `hold_from` passed as the ground feedback's threshold.
    fn walk_over_holding(level: &dyn Fn(f64) -> f64, seconds: f64, hold_from: f64) -> Record {
        let dt = 1e-3;
        let mut w = walker();
        w.set_adaptation(Some(ADAPT));
        let mut reference = walker();
        let mut world = World {
            hold_from,
            ..World::new()
        };
        let mut flat = World::new();
        w.start().unwrap();
        reference.start().unwrap();
        let mut rec = Record {
            adjustments: Vec::new(),
            ticks: Vec::new(),
            searching: 0,
            walker: w.clone(),
        };
        while world.t < seconds {
            let c = world.sense(&w, level);
            w.observe_contacts(&c, dt);
            if let Some(a) = w.last_adjustment() {
                rec.adjustments.push((world.t, a));
            }
            rec.searching += usize::from(w.searching());
            w.tick(dt).unwrap();
            let c = flat.sense(&reference, &|_| 0.0);
            reference.observe_contacts(&c, dt);
            reference.tick(dt).unwrap();
            // The timing is the same: ω and φ of both walkers agree at every tick.
            assert_eq!(w.phase_and_omega(), reference.phase_and_omega());
            let (g, _) = w.parameters_now();
            let (g0, _) = reference.parameters_now();
            let (ground, _) = w.ground_estimate();
            rec.ticks.push((
                world.t,
                world.hip,
                ground,
                g.map(|p| p[2]),
                g0.map(|p| p[2]),
            ));
            world.t += dt;
            flat.t += dt;
            if w.phase() == WalkPhase::Stopped {
                break;
            }
        }
        rec.walker = w;
        rec
    }

    fn count(rec: &Record, foot: Leg, kind: AdjustmentKind) -> usize {
        rec.adjustments
            .iter()
            .filter(|(_, a)| a.foot == foot && a.kind == kind)
            .count()
    }

    /// The body moves smoothly: no jump of the hip between ticks.
    fn assert_smooth(rec: &Record) {
        for w in rec.ticks.windows(2) {
            let jump = (w[1].1 - w[0].1).abs();
            assert!(jump < 1.5e-3, "hip jumped {jump:.4} m at {:.3} s", w[1].0);
        }
    }

    #[test]
    fn flat_ground_adapts_nothing() {
        let rec = walk_over(&|_| 0.0, 20.0);
        assert!(rec.adjustments.is_empty(), "{:?}", rec.adjustments);
        assert_eq!(rec.searching, 0);
        for &(t, _, ground, g, g0) in &rec.ticks {
            assert_eq!(ground, PerLeg::splat(0.0), "{t}");
            assert_eq!(g, g0, "{t}");
        }
    }

    #[test]
    fn a_rise_is_held_at_the_contact_height_then_both_feet_take_the_new_level() {
        let rec = walk_over(&|t| if t >= 8.0 { 0.03 } else { 0.0 }, 16.0);
        for foot in Leg::BOTH {
            assert!(
                count(&rec, foot, AdjustmentKind::Early) >= 1,
                "{:?}",
                rec.adjustments
            );
            assert!(count(&rec, foot, AdjustmentKind::Release) >= 1);
        }
        // Holding: r goes to 0 at the early touchdown, back to nominal at the planned one.
        let (_, early) = rec
            .adjustments
            .iter()
            .find(|(_, a)| a.kind == AdjustmentKind::Early)
            .unwrap();
        assert_eq!(early.r[1], 0.0);
        assert!(early.g[1] > early.g[0] - 0.5 * 0.04, "{early:?}");
        let &(_, hip_end, ground, g, g0) = rec.ticks.last().unwrap();
        for k in Leg::BOTH {
            assert!((ground[k] - 0.03).abs() < 4e-3, "ground {ground:?}");
            // On the new level the offsets are the nominal ones again, to within the dead band
            // of ordinary touchdowns.
            assert!(
                (g[k] - g0[k]).abs() < ADAPT.min_height,
                "g {g:?} vs nominal {g0:?}"
            );
        }
        // The hip height is kept relative to the new support: 3 cm higher.
        let hip_start = rec.ticks[7000].1;
        assert!(
            (hip_end - hip_start - 0.03).abs() < 4e-3,
            "{hip_start} -> {hip_end}"
        );
        assert_smooth(&rec);
    }

    #[test]
    fn a_small_rise_is_held_only_where_the_foot_joins_its_partners_level() {
        // 9 mm: above the dead band, below HOLD_FROM.
        let rise = 0.009;
        assert!(ADAPT.min_height < rise && rise < HOLD_FROM);
        let level = |t: f64| if t >= 8.0 { rise } else { 0.0 };
        let releases =
            |rec: &Record| Leg::BOTH.map(|foot| count(rec, foot, AdjustmentKind::Release));
        // With the adaptation's own threshold no foot is held: both meet the rise with their
        // own descent, and both adopt it.
        let plain = walk_over(&level, 16.0);
        assert_eq!(releases(&plain), [0, 0], "{:?}", plain.adjustments);
        // With the lower threshold the first foot on the rise is still not held (its partner
        // stands on the old level, so the impact may be a bump), the second one is: it meets
        // the level its partner already stands on.
        let rec = walk_over_holding(&level, 16.0, 0.006);
        let (first, _) = rec
            .adjustments
            .iter()
            .find(|(_, a)| a.kind == AdjustmentKind::Early)
            .map(|(_, a)| (a.foot, a))
            .unwrap();
        let held = releases(&rec);
        let [l, r] = held;
        let (first_held, second_held) = if first == Leg::Left { (l, r) } else { (r, l) };
        assert_eq!(first_held, 0, "{:?}", rec.adjustments);
        assert!(second_held >= 1, "{:?}", rec.adjustments);
        // Either way the walk ends on the new level, smoothly.
        for r in [&plain, &rec] {
            let &(_, _, ground, _, _) = r.ticks.last().unwrap();
            for k in Leg::BOTH {
                assert!((ground[k] - rise).abs() < 4e-3, "ground {ground:?}");
            }
            assert_smooth(r);
        }
    }

    #[test]
    fn a_drop_is_found_by_a_bounded_descent_and_adopted() {
        let rec = walk_over(&|t| if t >= 8.0 { -0.02 } else { 0.0 }, 16.0);
        assert!(!rec.walker.safe_stop());
        // Each foot searched (2 cm at the descent speed: about 0.13 s), and not for long.
        let search = rec.searching as f64 * 1e-3;
        assert!(
            search > 2.0 * 0.01 / ADAPT.descent_speed && search < 2.0 * 0.04 / ADAPT.descent_speed,
            "searched for {search} s"
        );
        assert!(!rec.walker.searching());
        for foot in Leg::BOTH {
            assert!(
                count(&rec, foot, AdjustmentKind::Late) >= 1,
                "{:?}",
                rec.adjustments
            );
        }
        // Between adjustments an estimate falls no faster than the descent speed.
        for w in rec.ticks.windows(2) {
            if rec
                .adjustments
                .iter()
                .any(|(t, _)| (t - w[1].0).abs() < 1e-9)
            {
                continue;
            }
            for k in Leg::BOTH {
                let fall = w[0].2[k] - w[1].2[k];
                assert!(
                    fall <= ADAPT.descent_speed * 1e-3 + 1e-12,
                    "{fall} at {}",
                    w[1].0
                );
            }
        }
        // The body drops onto the foot as the other one lifts, before the descent has gone all
        // the way: the estimates need not be -2 cm, but they agree and the hip is kept at its
        // height above the new level.
        let &(_, hip_end, ground, g, g0) = rec.ticks.last().unwrap();
        assert!(
            (ground.left - ground.right).abs() < ADAPT.min_height,
            "{ground:?}"
        );
        for k in Leg::BOTH {
            assert!(ground[k] < -1e-3, "ground {ground:?}");
            assert!(
                (g[k] - g0[k]).abs() < ADAPT.min_height,
                "g {g:?} vs nominal {g0:?}"
            );
        }
        let hip_start = rec.ticks[7000].1;
        assert!(
            (hip_end - hip_start + 0.02).abs() < 4e-3,
            "{hip_start} -> {hip_end}"
        );
        assert_smooth(&rec);
    }

    #[test]
    fn no_ground_within_max_depth_is_a_safe_stop() {
        let rec = walk_over(&|t| if t >= 8.0 { -1.0 } else { 0.0 }, 30.0);
        assert!(rec.walker.safe_stop());
        let stops: Vec<_> = rec
            .adjustments
            .iter()
            .filter(|(_, a)| a.kind == AdjustmentKind::SafeStop)
            .collect();
        assert_eq!(stops.len(), 1, "{:?}", rec.adjustments);
        // The search went no deeper than allowed, and the walk ended standing.
        for &(_, _, ground, _, _) in &rec.ticks {
            for (_, &g) in ground.iter() {
                assert!(g >= -ADAPT.max_depth - 2e-3, "ground estimate {g}");
            }
        }
        assert_eq!(rec.walker.phase(), WalkPhase::Stopped);
    }

    #[test]
    fn after_a_platform_the_parameters_return_to_nominal() {
        let rec = walk_over(&|t| if (8.0..12.0).contains(&t) { 0.03 } else { 0.0 }, 20.0);
        for foot in Leg::BOTH {
            assert!(
                count(&rec, foot, AdjustmentKind::Early) >= 1,
                "{:?}",
                rec.adjustments
            );
            assert!(
                count(&rec, foot, AdjustmentKind::Late) >= 1,
                "{:?}",
                rec.adjustments
            );
        }
        let &(_, hip_end, ground, g, g0) = rec.ticks.last().unwrap();
        assert!(
            (ground.left - ground.right).abs() < ADAPT.min_height,
            "{ground:?}"
        );
        for k in Leg::BOTH {
            assert!(
                (g[k] - g0[k]).abs() < ADAPT.min_height,
                "g {g:?} vs nominal {g0:?}"
            );
        }
        // Back on the start level, the hip at its start height.
        let hip_start = rec.ticks[7000].1;
        assert!(
            (hip_end - hip_start).abs() < 4e-3,
            "{hip_start} -> {hip_end}"
        );
        assert_smooth(&rec);
    }

    #[test]
    fn stepping_up_after_the_other_foot_swings_higher() {
        let mut a = Adaptation {
            ground: PerLeg {
                left: 0.0,
                right: 0.03,
            },
            body: 0.03,
            ..Adaptation::default()
        };
        // The left foot (lower) swings 3 cm higher: r by half, g with it (stance level kept).
        let (g, r) = a.z_targets(&ADAPT, Leg::Left, (-0.54, 0.02), 1.0);
        assert!((r - 0.035).abs() < 1e-12 && (g - r - (-0.56 - 0.03)).abs() < 1e-12);
        // The right foot (higher) swings as usual; at rest (ramp 0) nobody lifts.
        assert_eq!(
            a.z_targets(&ADAPT, Leg::Right, (-0.54, 0.02), 1.0),
            (-0.54, 0.02)
        );
        let (g, r) = a.z_targets(&ADAPT, Leg::Left, (-0.56, 0.0), 0.0);
        assert_eq!((g, r), (-0.56 - 0.03, 0.0));
        // Capped at max_lift.
        a.ground = PerLeg {
            left: 0.0,
            right: 0.2,
        };
        let (_, r) = a.z_targets(&ADAPT, Leg::Left, (-0.54, 0.02), 1.0);
        assert!((r - (0.02 + 0.5 * ADAPT.max_lift)).abs() < 1e-12);
    }
}
