//! The control law of one tick: from a validated sensor sample to a joint command.
//!
//! States ([`ControllerState`]):
//! - Waiting for the first sample → StandUp: the feet move in the hip frame from where the
//!   measured joints put them to the standing pose, on a minimum-jerk profile, through the IK;
//! - Stand: hold the standing pose (the walk's pose at rest, λ = 0);
//! - Start → Walk → Stop → Stand on operator command: the six DMPs on their shared
//!   oscillator give the feet's targets every tick (see [`crate::walk`]);
//! - a gap in the sensor samples up to the ride-through bound changes nothing here: the loop
//!   keeps ticking on the last good sample, so the phase runs on;
//! - SafeStop ([`SafeStopReason`] says why):
//!   - after a longer gap ([`Controller::safe_stop`]): the walk ends at once (the robot is not
//!     being seen); a swing foot of the last targets comes down at its own x/y and that double
//!     support is held (HOLD commands): mid-step the standing pose would drag the stance foot
//!     and leave the body on one leg. When samples return the robot stands up from where the
//!     measured joints are ([`Controller::samples_returned`]): a measured foot off the ground
//!     lands first, quickly, where it is, and the setpoints start at the measured angles (the
//!     difference to the IK's flat-footed pose fades out over the stand-up, so a sagged or
//!     tilted robot is not thrown by its ankles being servoed flat at once); `start` works
//!     again once it stands, and the new walk counts no touchdown made before it;
//!   - the ground adaptation found no ground: the stop ramp (the robot is still seen), then the
//!     stance held; the DMPs refused a step: the stance held where it is; an operator's start
//!     walks again;
//! - LinkLost (the wire keeps it) is no longer entered: a lost link is a gap past the bound.
//!
//! With every [`crate::feedback`] term off the walk is the paper's open-loop setting: DMP
//! targets, leg IK and joint PD only.
//!
//! `tick` is allocation-free and never panics; the command it writes is finite whatever the
//! sample held (the loop's final guard checks once more).

use ipc_schema::{
    command_mode, gait_request_kind, refusal, CommandSample, ControllerStatus, GaitReply,
    GaitRequest, SensorSample, TaskVariables, JOINT_COUNT, LEG_JOINTS, SCHEMA_VERSION,
};

use crate::dmp::{DmpParams, ModelDocument, PeriodSpec, Provenance};
use crate::feedback::Feedback;
use crate::gait::learned::{learn_gait, LearnedGait, LearnedGaitError};
use crate::gait::pattern::Feet;
use crate::gait::pattern::{GaitParameters, ReferencePattern};
use crate::gait::task::{self, TaskLimits, TaskUpdate};
use crate::ik::{FootTarget, FootVelocity, IkFlags, LegKinematics};
use crate::leg::{Leg, PerLeg};
use crate::record::TickRecord;
use crate::robot::RobotModel;
use crate::settings::{ControllerSettings, ScriptAction, ScriptEvent};
use crate::state::{ControllerState, SafeStopReason};
use crate::walk::{Adjustment, ContactInput, FeetTargets, WalkPhase, WalkTiming, Walker};

/// Why a controller could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ControllerError {
    /// The stance is not reachable by the legs.
    #[error("{file}: the standing pose (hip height {hip_height} m, step width {step_width} m) is not reachable: {why}")]
    UnreachableStance {
        /// The config file.
        file: String,
        /// Hip height asked.
        hip_height: f64,
        /// Step width asked.
        step_width: f64,
        /// What the IK reported.
        why: String,
    },
    /// The demonstration's parameters are invalid.
    #[error("{file}: [gait] demonstration: {source}")]
    Demonstration {
        /// The config file.
        file: String,
        /// Why.
        source: crate::gait::pattern::GaitParameterError,
    },
    /// The gait could not be learned or loaded.
    #[error("{file}: [gait]: {source}")]
    Gait {
        /// The config file.
        file: String,
        /// Why.
        source: LearnedGaitError,
    },
    /// The model file could not be loaded.
    #[error("{file}: gait.model: {source}")]
    ModelFile {
        /// The config file.
        file: String,
        /// Why.
        source: crate::dmp::ModelFileError,
    },
}

/// Minimum-jerk blend s(x) = 10x³ − 15x⁴ + 6x⁵ on [0, 1] and its derivative ds/dx.
#[inline]
pub fn min_jerk(x: f64) -> (f64, f64) {
    let x = x.clamp(0.0, 1.0);
    let x2 = x * x;
    let s = x2 * x * (10.0 - 15.0 * x + 6.0 * x2);
    let ds = 30.0 * x2 * (1.0 - 2.0 * x + x2);
    (s, ds)
}

/// Joint damping of a damping command (N·m·s/rad), the loop's last resort when a command
/// would not be finite: about the lowest kd of the committed gains, so the joints are slowed
/// without the position servo's stiffness, and the robot sinks instead of dropping.
const DAMPING: f64 = 20.0;

/// The longest tick the controller integrates (s): after a stall of the machine the DMPs,
/// ramps and filters step by at most this (ω·dt stays far below one turn), so a stall does not
/// turn into a jump of the targets.
const MAX_TICK: f64 = 0.1;

/// How long a foot above the other is given to come down at its current x/y (s): a gap's safe
/// stop lands the swing foot of its last targets, and the stand-up after it first lands a
/// measured foot that is off the ground. Well under the single-support fall time (the linear
/// pendulum's 1/ω₀ ≈ 0.25 s at the hip height), so double support comes before the body has
/// fallen far toward the unsupported side.
const LAND_TIME: f64 = 0.25;

/// A foot this much higher than the other (m, hip frame) is landed first.
const LAND_FROM: f64 = 0.005;

/// A scripted event this close before the controller's clock is due now (s): the sensor time
/// accumulates rounding over many ticks.
const SCRIPT_TIME_SLACK: f64 = 1e-9;

/// Sample rate of the reference pattern the DMPs are learned from at start-up (Hz): the
/// control rate.
const DEMO_RATE_HZ: f64 = 1000.0;

/// Builds the learned gait the settings ask for: `learned` (the model file of `gait.model`, read
/// by the caller), or, without one, the DMPs learned now from the reference pattern's
/// demonstration.
pub fn learned_gait(
    config: &ControllerSettings,
    robot: &RobotModel,
    learned: Option<ModelDocument>,
) -> Result<LearnedGait, ControllerError> {
    let file = config.origin.clone();
    let hip = config.stance.hip_height;
    let com_above_hip = robot.com_height_above_hip(hip);
    let learned = match learned {
        // One demonstration or several (`gait::multi`): the walker follows either.
        Some(document) => {
            return LearnedGait::from_document(document, com_above_hip)
                .map_err(|source| ControllerError::Gait { file, source })
        }
        None => {
            let g = &config.gait;
            let params = GaitParameters {
                step_length: g.demo_step_length,
                step_width: config.stance.step_width,
                hip_height: hip,
                clearance: g.demo_clearance,
                step_period: g.demo_step_period,
                double_support_fraction: g.demo_double_support,
                com_height: hip + com_above_hip,
            };
            let pattern =
                ReferencePattern::new(params).map_err(|source| ControllerError::Demonstration {
                    file: file.clone(),
                    source,
                })?;
            let demo = pattern
                .sample(DEMO_RATE_HZ, 1)
                .expect("a validated pattern samples at 1 kHz");
            learn_gait(
                &demo,
                &DmpParams::default(),
                PeriodSpec::SinglePeriod,
                Provenance {
                    source: format!("reference pattern {params:?}"),
                    created: "dmpwalk controller start-up".into(),
                },
            )
            .map_err(|source| ControllerError::Gait {
                file: file.clone(),
                source,
            })?
        }
    };
    LearnedGait::new(learned, com_above_hip)
        .map_err(|source| ControllerError::Gait { file, source })
}

/// The controller of one robot.
pub struct Controller {
    kin: LegKinematics,
    kp: [f64; JOINT_COUNT],
    kd: [f64; JOINT_COUNT],
    stance: Feet,
    stand_up_time: f64,
    state: ControllerState,
    t_state: f64,
    t_run: f64,
    from: Feet,
    /// The stand-up's intermediate pose: the feet with a raised one landed (= `from` when
    /// none is landed first).
    via: Feet,
    /// How long the stand-up takes to reach `via` (s): [`LAND_TIME`] or 0.
    land_time: f64,
    /// A stand-up after a gap starts from the measured joints: the measured angles less the
    /// IK's for the measured feet held flat in the hip frame, `[left, right]`, added to the
    /// setpoints and faded out over the stand-up (None: a stand-up from the IK's pose).
    measured_offsets: Option<[[f64; LEG_JOINTS]; 2]>,
    last_q_des: [f64; JOINT_COUNT],
    last_feet: Feet,
    walker: Walker,
    limits: TaskLimits,
    script: Vec<ScriptEvent>,
    next_event: usize,
    /// How the current safe stop moves the feet.
    safe_stop_motion: StopMotion,
    /// IK flags of the last tick, per leg.
    pub ik_flags: PerLeg<IkFlags>,
    period: f64,
    /// Ticks whose IK clamped a target.
    pub ik_clamped_ticks: u64,
    /// Operator requests refused.
    pub refused_requests: u64,
    /// Ground adaptations made.
    pub adjustments: u64,
    /// The latest adaptation: the sensor seq (tick) it was made at, and what changed.
    pub last_adjustment: Option<(u64, Adjustment)>,
    /// Safe stops since start.
    pub safe_stops: u64,
    /// Why the last safe stop happened.
    pub safe_stop_reason: Option<SafeStopReason>,
    /// Balance feedback, when any of its terms is on.
    feedback: Option<Feedback>,
}

/// How a safe stop moves the feet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum StopMotion {
    /// The walk's stop ramp, still running (the robot is seen).
    Ramp,
    /// The stance held (after the ramp, or where the feet were).
    Hold,
    /// The swing foot of the last targets brought down at its x/y (a minimum-jerk blend over
    /// [`LAND_TIME`]), then that double support held, until samples return (the robot is not
    /// seen: a gap in the samples).
    Blend,
}

impl Controller {
    /// A controller for `robot` configured by `config`, walking with `model` (see
    /// [`learned_gait`]).
    pub fn new(
        config: &ControllerSettings,
        robot: &RobotModel,
        model: &LearnedGait,
    ) -> Result<Self, ControllerError> {
        let kin = LegKinematics::new(robot);
        let mut kp = [0.0; JOINT_COUNT];
        let mut kd = [0.0; JOINT_COUNT];
        for leg in Leg::BOTH {
            for j in 0..LEG_JOINTS {
                kp[leg.joint_offset() + j] = config.gains.kp[j];
                kd[leg.joint_offset() + j] = config.gains.kd[j];
            }
        }
        let s = &config.stance;
        let g = &config.gait;
        let initial = config.initial_target();
        let timing = WalkTiming {
            start_steps: g.start_steps,
            stop_steps: g.stop_steps,
            omega_time_constant: g.omega_time_constant,
        };
        let mut walker = Walker::new(model, timing, initial, s.foot_x).map_err(|source| {
            ControllerError::Gait {
                file: config.origin.clone(),
                source,
            }
        })?;
        walker.set_adaptation(Some(g.adaptation));
        let fb = &config.feedback;
        walker.set_coupling(fb.placement.enabled || fb.phase.enabled);
        let feedback = fb.any().then(|| Feedback::new(*fb, robot, s.hip_height));
        let stance = walker.standing_feet();
        for leg in Leg::BOTH {
            let sol = kin.ik(leg, &FootTarget::flat(stance[leg]));
            if !sol.flags.is_empty() {
                return Err(ControllerError::UnreachableStance {
                    file: config.origin.clone(),
                    hip_height: s.hip_height,
                    step_width: s.step_width,
                    why: format!("{:?} ({:?} leg)", sol.flags, leg),
                });
            }
        }
        Ok(Self {
            kin,
            kp,
            kd,
            stance,
            stand_up_time: s.stand_up_time,
            state: ControllerState::Waiting,
            t_state: 0.0,
            t_run: 0.0,
            from: stance,
            via: stance,
            land_time: 0.0,
            measured_offsets: None,
            last_q_des: [0.0; JOINT_COUNT],
            last_feet: stance,
            walker,
            limits: g.limits,
            script: config.script.clone(),
            next_event: 0,
            safe_stop_motion: StopMotion::Hold,
            ik_flags: PerLeg::splat(IkFlags::NONE),
            period: config.period,
            ik_clamped_ticks: 0,
            refused_requests: 0,
            adjustments: 0,
            last_adjustment: None,
            safe_stops: 0,
            safe_stop_reason: None,
            feedback,
        })
    }

    /// The current state.
    pub fn state(&self) -> ControllerState {
        self.state
    }

    /// The target hip height (m).
    pub fn hip_height(&self) -> f64 {
        self.walker.target().hip_height
    }

    /// The walker.
    pub fn walker(&self) -> &Walker {
        &self.walker
    }

    /// The damping gain of damping commands.
    pub fn damping(&self) -> f64 {
        DAMPING
    }

    /// A gap in the sensor samples past the ride-through bound: the walk ends at once (no stop
    /// ramp: the robot is not being seen); a swing foot of the last targets comes down where it
    /// is over [`LAND_TIME`] and the double support is held: a posture the robot can stand in
    /// (the standing pose mid-step would drag the stance foot and leave the body on one leg).
    /// Before the first sample there is nothing to stop. Allocation-free.
    pub fn safe_stop(&mut self) {
        if self.state == ControllerState::Waiting {
            return;
        }
        self.enter_safe_stop(SafeStopReason::LinkGap, StopMotion::Blend);
        self.walker.abort();
        self.from = self.last_feet;
        self.land_time = LAND_TIME;
        self.via = Self::landed(self.last_feet);
        self.stance = self.via;
        self.t_state = 0.0;
    }

    /// `feet` with the higher one (by more than [`LAND_FROM`], in the hip frame) brought down
    /// to the other's height at its own x/y.
    fn landed(feet: Feet) -> Feet {
        let mut out = feet;
        let (l, r) = (feet[Leg::Left][2], feet[Leg::Right][2]);
        if l > r + LAND_FROM {
            out[Leg::Left][2] = r;
        } else if r > l + LAND_FROM {
            out[Leg::Right][2] = l;
        }
        out
    }

    /// Fresh samples after a gap's safe stop: stand up from where the measured joints are (the
    /// robot may have moved, or sagged in its own damping hold, while it was not seen), a
    /// measured foot off the ground landed first where it is (over [`LAND_TIME`]).
    pub fn samples_returned(&mut self, s: &SensorSample) {
        if self.state == ControllerState::SafeStop && self.safe_stop_motion == StopMotion::Blend {
            self.stance = self.walker.standing_feet();
            self.begin_stand_up(s);
            let via = Self::landed(self.from);
            if via != self.from {
                self.via = via;
                self.land_time = LAND_TIME;
            }
            // The feet are where the robot put them, not flat in the hip frame: a sagged or
            // tilted robot's ankles would otherwise be servoed flat at once, and with both
            // feet on the ground that throws the body. Start from the measured angles instead
            // and fade the difference out: the pelvis levels over the feet during the stand-up.
            let mut offsets = [[0.0; LEG_JOINTS]; 2];
            for leg in Leg::BOTH {
                let q = Self::leg_joints(s, leg);
                let ik = self.kin.ik(leg, &FootTarget::flat(self.from[leg])).q;
                for j in 0..LEG_JOINTS {
                    let d = q[j] - ik[j];
                    offsets[leg.index()][j] = if d.is_finite() { d } else { 0.0 };
                }
            }
            self.measured_offsets = Some(offsets);
        }
    }

    /// Whether the stance is held (HOLD commands): standing, or a safe stop past its ramp.
    fn holding(&self) -> bool {
        match self.state {
            ControllerState::Stand => true,
            ControllerState::SafeStop => self.safe_stop_motion != StopMotion::Ramp,
            ControllerState::Waiting
            | ControllerState::StandUp
            | ControllerState::Start
            | ControllerState::Walk
            | ControllerState::Stop
            | ControllerState::LinkLost => false,
        }
    }

    fn enter_safe_stop(&mut self, reason: SafeStopReason, motion: StopMotion) {
        self.state = ControllerState::SafeStop;
        self.safe_stop_motion = motion;
        self.safe_stops += 1;
        self.safe_stop_reason = Some(reason);
    }

    /// One leg's measured joint angles, from the wire's joint array.
    fn leg_joints(s: &SensorSample, leg: Leg) -> [f64; LEG_JOINTS] {
        let o = leg.joint_offset();
        core::array::from_fn(|j| s.q[o + j])
    }

    fn begin_stand_up(&mut self, s: &SensorSample) {
        for leg in Leg::BOTH {
            self.from[leg] = self.kin.fk(leg, &Self::leg_joints(s, leg)).sole;
        }
        self.stand_up_from_here();
        self.state = ControllerState::StandUp;
        self.t_state = 0.0;
    }

    /// The stand-up goes from `from` into `stance` directly, no foot landed first.
    fn stand_up_from_here(&mut self) {
        self.via = self.from;
        self.land_time = 0.0;
        self.measured_offsets = None;
    }

    /// Each measured sole's height relative to the hip, gravity-aligned: forward kinematics of
    /// the measured joints rotated by the pelvis attitude (the IMU's).
    fn sole_heights(&self, s: &SensorSample) -> PerLeg<f64> {
        let [w, x, y, z] = s.pelvis_orientation;
        // Third row of the rotation matrix, world from pelvis.
        let r = [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ];
        PerLeg::from_fn(|leg| {
            let p = self.kin.fk(leg, &Self::leg_joints(s, leg)).sole;
            r[0] * p[0] + r[1] * p[1] + r[2] * p[2]
        })
    }

    /// The stand-up's (or a gap's safe stop's) feet now: from `from` to `via` over
    /// `land_time`, then to `stance` over the stand-up time.
    fn stand_up_feet(&self) -> FeetTargets {
        let (a, b, t, span) = if self.t_state < self.land_time {
            (&self.from, &self.via, self.t_state, self.land_time)
        } else {
            (
                &self.via,
                &self.stance,
                self.t_state - self.land_time,
                self.stand_up_time,
            )
        };
        let (s, ds) = min_jerk(t / span);
        let rate = ds / span;
        let mut f = FeetTargets::default();
        for leg in Leg::BOTH {
            for k in 0..3 {
                let d = b[leg][k] - a[leg][k];
                f.position[leg][k] = a[leg][k] + d * s;
                f.velocity[leg][k] = d * rate;
            }
        }
        f
    }

    fn hold_feet(&self) -> FeetTargets {
        FeetTargets {
            position: self.stance,
            velocity: Feet::default(),
        }
    }

    fn run_script(&mut self) {
        while let Some(e) = self.script.get(self.next_event).copied() {
            if e.at > self.t_run + SCRIPT_TIME_SLACK {
                break;
            }
            self.next_event += 1;
            let mut req = GaitRequest::zeroed();
            req.id = self.next_event as u64;
            req.kind = match e.action {
                ScriptAction::Start => gait_request_kind::START,
                ScriptAction::Stop => gait_request_kind::STOP,
                ScriptAction::Set => gait_request_kind::SET,
            };
            // The variables not given keep their target values, on the wire too.
            let (fields, _) = e.update.to_wire();
            req.fields = fields;
            req.targets = task::to_wire(&e.update.applied_to(*self.walker.target()));
            self.handle_request(&req);
        }
    }

    /// The walk's tick: contacts to the adaptation, then the DMPs.
    ///
    /// With balance feedback on: the body estimate of the sample, its ground term for the
    /// adaptation, its phase and placement terms before the DMPs' step and its attitude term
    /// after it (the joint corrections go into `joint_offsets`, the feet's yaw targets into
    /// `foot_yaw`).
    fn walk_feet(
        &mut self,
        s: &SensorSample,
        dt: f64,
        joint_offsets: &mut Option<[[f64; LEG_JOINTS]; 2]>,
        foot_yaw: &mut [f64; 2],
    ) -> FeetTargets {
        let estimate = self.feedback.as_mut().map(|f| f.estimate(s, &self.kin));
        let (sole_height, hold_lift) = match (&self.feedback, &estimate) {
            (Some(f), Some(e)) if f.ground_on() => (
                PerLeg::from_array(f.contact_heights(e, s)),
                PerLeg::from_array(f.hold_lifts()),
            ),
            _ => (self.sole_heights(s), PerLeg::splat(0.0)),
        };
        let contacts = ContactInput {
            touchdowns: PerLeg::from_array(s.touchdown_count),
            contact: PerLeg::from_array(s.foot_contact.map(|c| c == 1)),
            sole_height,
            hold_lift,
            hold_from: match &self.feedback {
                Some(f) if f.ground_on() => f.config().ground.hold_from,
                _ => crate::walk::HOLD_FROM,
            },
        };
        self.walker.observe_contacts(&contacts, dt);
        if let Some(a) = self.walker.last_adjustment() {
            self.adjustments += 1;
            self.last_adjustment = Some((s.seq, a));
        }
        if self.walker.safe_stop() && self.state.is_walking() {
            self.enter_safe_stop(SafeStopReason::NoGround, StopMotion::Ramp);
        }
        let walk_dt = match (self.feedback.as_mut(), &estimate) {
            (Some(f), Some(e)) => dt * f.before_walk(e, s, &mut self.walker, dt),
            _ => dt,
        };
        match self.walker.tick(walk_dt) {
            Ok(mut f) => {
                if let (Some(fb), Some(e)) = (self.feedback.as_mut(), &estimate) {
                    *joint_offsets = Some(fb.after_walk(e, s, &self.walker, &mut f, dt));
                    *foot_yaw = fb.foot_yaw();
                }
                match self.walker.phase() {
                    WalkPhase::Walking if self.state.is_walking() => {
                        self.state = ControllerState::Walk;
                    }
                    WalkPhase::Stopped => {
                        if self.state == ControllerState::SafeStop {
                            self.safe_stop_motion = StopMotion::Hold;
                        } else {
                            self.state = ControllerState::Stand;
                        }
                        self.stance = f.position;
                    }
                    WalkPhase::Walking | WalkPhase::Starting | WalkPhase::Stopping => {}
                }
                f
            }
            Err(_) => {
                // The DMPs refused the step (non-finite dt or state): hold where we are.
                self.enter_safe_stop(SafeStopReason::DmpFault, StopMotion::Hold);
                self.stance = self.last_feet;
                self.hold_feet()
            }
        }
    }

    /// One control tick: `dt` is the true time since the previous tick (s).
    pub fn tick(&mut self, s: &SensorSample, dt: f64, out: &mut CommandSample) {
        let dt = if dt.is_finite() && dt > 0.0 {
            dt.min(MAX_TICK)
        } else {
            0.0
        };
        if self.state != ControllerState::Waiting {
            self.t_run += dt;
        }
        self.run_script();
        // The attitude feedback's corrections of the IK's setpoints, `[left, right]`.
        let mut joint_offsets: Option<[[f64; LEG_JOINTS]; 2]> = None;
        let mut foot_yaw = [0.0; 2];
        let feet = match self.state {
            ControllerState::Waiting | ControllerState::LinkLost => {
                self.begin_stand_up(s);
                self.stand_up_feet()
            }
            ControllerState::StandUp => {
                self.t_state += dt;
                let total = self.land_time + self.stand_up_time;
                if let Some(o) = &self.measured_offsets {
                    let keep = 1.0 - min_jerk(self.t_state / total).0;
                    joint_offsets = Some(o.map(|leg| leg.map(|d| d * keep)));
                }
                if self.t_state >= total {
                    self.state = ControllerState::Stand;
                    self.t_state = 0.0;
                    self.measured_offsets = None;
                }
                self.stand_up_feet()
            }
            ControllerState::Start | ControllerState::Walk | ControllerState::Stop => {
                self.walk_feet(s, dt, &mut joint_offsets, &mut foot_yaw)
            }
            ControllerState::SafeStop => match self.safe_stop_motion {
                StopMotion::Ramp => self.walk_feet(s, dt, &mut joint_offsets, &mut foot_yaw),
                StopMotion::Blend => {
                    self.t_state += dt;
                    self.stand_up_feet()
                }
                StopMotion::Hold => {
                    self.t_state += dt;
                    self.hold_feet()
                }
            },
            ControllerState::Stand => {
                self.t_state += dt;
                self.hold_feet()
            }
        };
        self.last_feet = feet.position;
        out.seq = s.seq;
        out.schema_version = SCHEMA_VERSION;
        out.mode = if self.holding() {
            command_mode::HOLD
        } else {
            command_mode::ACTIVE
        };
        let mut clamped = false;
        for leg in Leg::BOTH {
            let o = leg.joint_offset();
            let mut last = [0.0; LEG_JOINTS];
            last.copy_from_slice(&self.last_q_des[o..o + LEG_JOINTS]);
            let target = FootTarget {
                position: feet.position[leg],
                yaw: foot_yaw[leg.index()],
            };
            let sol = self.kin.ik_or(leg, &target, &last);
            let velocity = FootVelocity {
                linear: feet.velocity[leg],
                yaw_rate: 0.0,
            };
            let (qd, _) = self
                .kin
                .joint_velocities(leg, &target, &velocity, self.period);
            self.ik_flags[leg] = sol.flags;
            clamped |= !sol.flags.is_empty();
            out.q_des[o..o + LEG_JOINTS].copy_from_slice(&sol.q);
            if let Some(dq) = &joint_offsets {
                let lim = self.kin.limits(leg);
                for j in 0..LEG_JOINTS {
                    out.q_des[o + j] = (sol.q[j] + dq[leg.index()][j]).clamp(lim[j][0], lim[j][1]);
                }
            }
            out.qd_des[o..o + LEG_JOINTS].copy_from_slice(&qd);
        }
        if clamped {
            self.ik_clamped_ticks += 1;
        }
        out.kp = self.kp;
        out.kd = self.kd;
        self.last_q_des = out.q_des;
    }

    /// Answers an operator's gait request. A refusal leaves the walk untouched.
    pub fn handle_request(&mut self, req: &GaitRequest) -> GaitReply {
        let mut reply = GaitReply::zeroed();
        reply.id = req.id;
        use ControllerState as S;
        let accepted = match req.kind {
            gait_request_kind::SET => {
                let update = TaskUpdate::from_wire(req.fields, &req.targets);
                match self.limits.apply(self.walker.target(), &update) {
                    Ok(t) => {
                        self.walker.set_target(t);
                        // Hip height changes the standing pose too (a gap's safe stop
                        // stands up when the samples return, into the new pose).
                        if self.holding() && self.safe_stop_motion != StopMotion::Blend {
                            self.stance = self.walker.standing_feet();
                            self.from = self.last_feet;
                            self.stand_up_from_here();
                            self.state = S::StandUp;
                            self.t_state = 0.0;
                        }
                        true
                    }
                    Err(e) => {
                        e.fill_reply(&mut reply);
                        false
                    }
                }
            }
            gait_request_kind::START => match self.state {
                // A gap's safe stop waits for the samples and the stand-up.
                S::SafeStop if self.safe_stop_motion == StopMotion::Blend => false,
                S::Stand | S::Stop | S::SafeStop => {
                    let ok = self.walker.start().is_ok();
                    if ok {
                        if let Some(f) = self.feedback.as_mut() {
                            f.reset();
                        }
                        self.state = S::Start;
                    }
                    ok
                }
                S::Start | S::Walk => true,
                S::Waiting | S::StandUp | S::LinkLost => false,
            },
            gait_request_kind::STOP => match self.state {
                S::Start | S::Walk | S::Stop => {
                    self.walker.stop();
                    self.state = S::Stop;
                    true
                }
                S::Stand | S::SafeStop => true,
                S::Waiting | S::StandUp | S::LinkLost => false,
            },
            _ => {
                reply.reason = refusal::UNKNOWN_KIND;
                false
            }
        };
        if accepted {
            reply.accepted = 1;
        } else {
            if reply.reason == refusal::NONE {
                reply.reason = refusal::WRONG_STATE;
            }
            self.refused_requests += 1;
        }
        reply.state = self.state.wire();
        reply
    }

    /// Fills the controller's part of a telemetry record.
    pub fn fill_record(&self, r: &mut TickRecord) {
        r.state = self.state;
        r.foot_target = self.last_feet;
        r.ik_flags = self.ik_flags.map(IkFlags::bits);
        let (phase, omega) = self.walker.phase_and_omega();
        r.phase = phase;
        r.omega = omega;
        r.adjust_foot = None;
        if let Some((seq, a)) = self.last_adjustment {
            if seq == r.seq {
                r.adjust_foot = Some(a.foot);
                r.adjust_g = a.g;
                r.adjust_r = a.r;
            }
        }
        let (ground, body) = self.walker.ground_estimate();
        r.ground = ground;
        r.body = body;
        r.feedback = match &self.feedback {
            Some(f) => f.telemetry(),
            None => [0.0; crate::feedback::TELEMETRY_COLUMNS.len()],
        };
        let (g, rr) = self.walker.parameters_now();
        r.dmp_g = g;
        r.dmp_r = rr;
        r.dmp_y = self.walker.feet().position;
    }

    /// Fills the controller's part of the status sample.
    pub fn fill_status(&self, st: &mut ControllerStatus) {
        st.state = self.state.wire();
        let (phase, omega) = self.walker.phase_and_omega();
        st.phase = phase;
        st.omega = omega;
        let target = self.walker.target();
        st.target = task::to_wire(target);
        // In effect now: the walk's amplitude ramp scales step length and clearance.
        let lambda = self.walker.lambda();
        st.current = TaskVariables {
            step_length: lambda * target.step_length,
            speed: lambda * target.speed,
            clearance: lambda * target.clearance,
            hip_height: target.hip_height,
        };
        st.safe_stops = self.safe_stops;
        st.safe_stop_reason = self
            .safe_stop_reason
            .map_or(ipc_schema::safe_stop_reason::NONE, SafeStopReason::wire);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_jerk_profile() {
        assert_eq!(min_jerk(0.0), (0.0, 0.0));
        let (s, ds) = min_jerk(1.0);
        assert!((s - 1.0).abs() < 1e-15 && ds.abs() < 1e-12);
        let (s, ds) = min_jerk(0.5);
        assert!((s - 0.5).abs() < 1e-15 && (ds - 1.875).abs() < 1e-12);
        // Derivative matches a finite difference.
        let h = 1e-6;
        let fd = (min_jerk(0.3 + h).0 - min_jerk(0.3 - h).0) / (2.0 * h);
        assert!((fd - min_jerk(0.3).1).abs() < 1e-8);
    }
}
