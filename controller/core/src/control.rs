//! The control law of one tick: from a validated sensor sample to a joint command.
//!
//! States (`ipc_schema::controller_state`):
//! - WAITING for the first sample → STAND_UP: the feet move in the hip frame from where the
//!   measured joints put them to the standing pose, on a minimum-jerk profile, through the IK;
//! - STAND: hold the standing pose (the walk's pose at rest, λ = 0);
//! - START → WALK → STOP → STAND on operator command: the six DMPs on their shared
//!   oscillator give the feet's targets every tick (see [`crate::walk`]);
//! - a gap in the sensor samples up to the ride-through bound changes nothing here: the loop
//!   keeps ticking on the last good sample, so the phase runs on (see [`crate::run`]);
//! - SAFE_STOP after a longer gap ([`Controller::safe_stop`]): the walk ends at once and the
//!   feet move from their last targets into the standing pose (a minimum-jerk blend, HOLD
//!   commands); when samples return the robot stands up from where the measured joints are
//!   ([`Controller::samples_returned`]) and `start` works again once it stands. LINK_LOST (the
//!   wire keeps it) is no longer entered: a lost link is a gap past the bound.
//!
//! The walk is the paper's open-loop setting: DMP targets, leg IK and joint PD only; there is no
//! balance feedback.
//!
//! `tick` is allocation-free and never panics; the command it writes is finite whatever the
//! sample held (the loop's final guard checks once more).

use ipc_schema::{
    command_mode, controller_state, gait_request_kind, refusal, safe_stop_reason, task_field,
    CommandSample, ControllerStatus, GaitReply, GaitRequest, SensorSample, TaskVariables,
    JOINT_COUNT, LEG_JOINTS, SCHEMA_VERSION,
};

use crate::dmp::{DmpParams, ModelDocument, PeriodSpec, Provenance};
use crate::feedback::Feedback;
use crate::gait::model::{learn_gait, GaitModel, GaitModelError};
use crate::gait::pattern::{GaitParameters, ReferencePattern};
use crate::gait::task::TaskRequest;
use crate::ik::{FootTarget, FootVelocity, IkFlags, LegKinematics, Side};
use crate::record::TickRecord;
use crate::robot::RobotModel;
use crate::settings::{ControllerSettings, GaitLimits, ScriptAction, ScriptEvent};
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
        source: GaitModelError,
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

/// Joint damping of the controller's damping commands (N·m·s/rad).
const DAMPING: f64 = 20.0;

/// Builds the gait model the settings ask for: `learned` (the model file of `gait.model`, read
/// by the caller), or, without one, the DMPs learned now from the reference pattern's
/// demonstration.
pub fn gait_model(
    config: &ControllerSettings,
    robot: &RobotModel,
    learned: Option<ModelDocument>,
) -> Result<GaitModel, ControllerError> {
    let file = config.origin.clone();
    let hip = config.stance.hip_height;
    let com_above_hip = robot.com_height_above_hip(hip);
    let learned = match learned {
        // One demonstration or several (`gait::multi`): the walker follows either.
        Some(document) => {
            return GaitModel::from_document(document, com_above_hip)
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
                .sample(1000.0, 1)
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
    GaitModel::new(learned, com_above_hip).map_err(|source| ControllerError::Gait { file, source })
}

/// The controller of one robot.
pub struct Controller {
    kin: LegKinematics,
    kp: [f64; JOINT_COUNT],
    kd: [f64; JOINT_COUNT],
    stance: [[f64; 3]; 2],
    stand_up_time: f64,
    state: u32,
    t_state: f64,
    t_run: f64,
    from: [[f64; 3]; 2],
    last_q_des: [f64; JOINT_COUNT],
    last_feet: [[f64; 3]; 2],
    walker: Walker,
    limits: GaitLimits,
    script: Vec<ScriptEvent>,
    next_event: usize,
    /// IK flags of the last tick, per leg.
    pub ik_flags: [IkFlags; 2],
    period: f64,
    /// Ticks whose IK clamped a target.
    pub ik_clamped_ticks: u64,
    /// Operator requests refused.
    pub refused_requests: u64,
    /// Ground adaptations made.
    pub adjustments: u64,
    /// The latest adaptation: the sensor seq (tick) it was made at, and what changed.
    pub last_adjustment: Option<(u64, Adjustment)>,
    /// Safe stops so far: link gaps past the ride-through bound, swing feet that found no
    /// ground, steps the DMPs refused.
    pub safe_stops: u64,
    /// Why the last one happened (`ipc_schema::safe_stop_reason`; NONE before the first).
    pub safe_stop_reason: u32,
    /// Balance feedback, when any of its terms is on.
    feedback: Option<Feedback>,
}

fn to_wire(t: &TaskRequest) -> TaskVariables {
    TaskVariables {
        step_length: t.step_length,
        speed: t.speed,
        clearance: t.clearance,
        hip_height: t.hip_height,
    }
}

impl Controller {
    /// A controller for `robot` configured by `config`, walking with `model` (see
    /// [`gait_model`]).
    pub fn new(
        config: &ControllerSettings,
        robot: &RobotModel,
        model: &GaitModel,
    ) -> Result<Self, ControllerError> {
        let kin = LegKinematics::new(robot);
        let mut kp = [0.0; JOINT_COUNT];
        let mut kd = [0.0; JOINT_COUNT];
        for leg in 0..2 {
            for j in 0..LEG_JOINTS {
                kp[leg * LEG_JOINTS + j] = config.gains.kp[j];
                kd[leg * LEG_JOINTS + j] = config.gains.kd[j];
            }
        }
        let s = &config.stance;
        let g = &config.gait;
        let initial = TaskRequest {
            step_length: g.target.step_length,
            speed: g.target.speed,
            clearance: g.target.clearance,
            hip_height: s.hip_height,
            step_width: s.step_width,
        };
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
        for side in Side::BOTH {
            let sol = kin.ik(side, &FootTarget::flat(stance[side.index()]));
            if !sol.flags.is_empty() {
                return Err(ControllerError::UnreachableStance {
                    file: config.origin.clone(),
                    hip_height: s.hip_height,
                    step_width: s.step_width,
                    why: format!("{:?} ({:?} leg)", sol.flags, side),
                });
            }
        }
        Ok(Self {
            kin,
            kp,
            kd,
            stance,
            stand_up_time: s.stand_up_time,
            state: controller_state::WAITING,
            t_state: 0.0,
            t_run: 0.0,
            from: stance,
            last_q_des: [0.0; JOINT_COUNT],
            last_feet: stance,
            walker,
            limits: g.limits,
            script: config.script.clone(),
            next_event: 0,
            ik_flags: [IkFlags::NONE; 2],
            period: config.period,
            ik_clamped_ticks: 0,
            refused_requests: 0,
            adjustments: 0,
            last_adjustment: None,
            safe_stops: 0,
            safe_stop_reason: safe_stop_reason::NONE,
            feedback,
        })
    }

    /// The current state (`ipc_schema::controller_state`).
    pub fn state(&self) -> u32 {
        self.state
    }

    /// The target hip height (m).
    pub fn hip_height(&self) -> f64 {
        self.walker.target().hip_height
    }

    /// The walking pattern.
    pub fn walker(&self) -> &Walker {
        &self.walker
    }

    /// The damping gain of damping commands.
    pub fn damping(&self) -> f64 {
        DAMPING
    }

    /// A safe stop (`reason`: one of `ipc_schema::safe_stop_reason`), e.g. a gap in the sensor
    /// samples past the ride-through bound: the walk ends at once (no stop ramp: the robot is
    /// not being seen) and the feet blend from their last targets into the standing pose, held.
    /// Before the first sample there is nothing to stop. Allocation-free.
    pub fn safe_stop(&mut self, reason: u32) {
        if self.state == controller_state::WAITING {
            return;
        }
        self.safe_stops += 1;
        self.safe_stop_reason = reason;
        self.walker.abort();
        self.stance = self.walker.standing_feet();
        self.from = self.last_feet;
        self.state = controller_state::SAFE_STOP;
        self.t_state = 0.0;
    }

    /// Fresh samples after a safe stop: stand up from where the measured joints are (the robot
    /// may have moved, or sagged in its own damping hold, while it was not seen).
    pub fn samples_returned(&mut self, s: &SensorSample) {
        if self.state == controller_state::SAFE_STOP {
            self.begin_stand_up(s);
        }
    }

    fn begin_stand_up(&mut self, s: &SensorSample) {
        for side in Side::BOTH {
            let o = side.joint_offset();
            let q: [f64; LEG_JOINTS] = core::array::from_fn(|j| s.q[o + j]);
            self.from[side.index()] = self.kin.fk(side, &q).sole;
        }
        self.state = controller_state::STAND_UP;
        self.t_state = 0.0;
    }

    /// Each measured sole's height relative to the hip, gravity-aligned: forward kinematics of
    /// the measured joints rotated by the pelvis attitude (the IMU's).
    fn sole_heights(&self, s: &SensorSample) -> [f64; 2] {
        let [w, x, y, z] = s.pelvis_orientation;
        // Third row of the rotation matrix, world from pelvis.
        let r = [
            2.0 * (x * z - w * y),
            2.0 * (y * z + w * x),
            1.0 - 2.0 * (x * x + y * y),
        ];
        let mut h = [0.0; 2];
        for side in Side::BOTH {
            let o = side.joint_offset();
            let q: [f64; LEG_JOINTS] = core::array::from_fn(|j| s.q[o + j]);
            let p = self.kin.fk(side, &q).sole;
            h[side.index()] = r[0] * p[0] + r[1] * p[1] + r[2] * p[2];
        }
        h
    }

    fn stand_up_feet(&self) -> FeetTargets {
        let (s, ds) = min_jerk(self.t_state / self.stand_up_time);
        let rate = ds / self.stand_up_time;
        let mut f = FeetTargets::default();
        for side in 0..2 {
            for k in 0..3 {
                let d = self.stance[side][k] - self.from[side][k];
                f.position[side][k] = self.from[side][k] + d * s;
                f.velocity[side][k] = d * rate;
            }
        }
        f
    }

    fn run_script(&mut self) {
        while let Some(e) = self.script.get(self.next_event).copied() {
            if e.at > self.t_run + 1e-9 {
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
            let t = self.walker.target();
            req.targets = to_wire(t);
            for (bit, v) in [
                (task_field::STEP_LENGTH, e.step_length),
                (task_field::SPEED, e.speed),
                (task_field::CLEARANCE, e.clearance),
                (task_field::HIP_HEIGHT, e.hip_height),
            ] {
                if let Some(v) = v {
                    req.fields |= bit;
                    match bit {
                        task_field::STEP_LENGTH => req.targets.step_length = v,
                        task_field::SPEED => req.targets.speed = v,
                        task_field::CLEARANCE => req.targets.clearance = v,
                        _ => req.targets.hip_height = v,
                    }
                }
            }
            self.handle_request(&req);
        }
    }

    /// One control tick: `dt` is the true time since the previous tick (s).
    pub fn tick(&mut self, s: &SensorSample, dt: f64, out: &mut CommandSample) {
        let dt = if dt.is_finite() && dt > 0.0 {
            dt.min(0.1)
        } else {
            0.0
        };
        if self.state != controller_state::WAITING {
            self.t_run += dt;
        }
        self.run_script();
        // The attitude feedback's corrections of the IK's setpoints, `[left, right]`.
        let mut joint_offsets: Option<[[f64; LEG_JOINTS]; 2]> = None;
        let feet = match self.state {
            controller_state::WAITING | controller_state::LINK_LOST => {
                self.begin_stand_up(s);
                self.stand_up_feet()
            }
            controller_state::STAND_UP => {
                self.t_state += dt;
                if self.t_state >= self.stand_up_time {
                    self.state = controller_state::STAND;
                    self.t_state = 0.0;
                }
                self.stand_up_feet()
            }
            controller_state::START | controller_state::WALK | controller_state::STOP => {
                let estimate = self.feedback.as_ref().map(|f| f.estimate(s, &self.kin));
                let sole_height = match (&self.feedback, &estimate) {
                    (Some(f), Some(e)) if f.ground_on() => f.contact_heights(e, s),
                    _ => self.sole_heights(s),
                };
                let contacts = ContactInput {
                    touchdowns: s.touchdown_count,
                    contact: [s.foot_contact[0] == 1, s.foot_contact[1] == 1],
                    sole_height,
                };
                self.walker.observe_contacts(&contacts, dt);
                if let Some(a) = self.walker.last_adjustment() {
                    self.adjustments += 1;
                    self.last_adjustment = Some((s.seq, a));
                }
                if self.walker.safe_stop() && self.state != controller_state::STOP {
                    // The walk's own safe stop: its stop ramp, since the robot is still seen.
                    self.state = controller_state::STOP;
                    self.safe_stops += 1;
                    self.safe_stop_reason = safe_stop_reason::NO_GROUND;
                }
                if let (Some(f), Some(e)) = (self.feedback.as_mut(), &estimate) {
                    f.before_walk(e, s, &mut self.walker);
                }
                match self.walker.tick(dt) {
                    Ok(mut f) => {
                        if let (Some(fb), Some(e)) = (self.feedback.as_mut(), &estimate) {
                            joint_offsets = Some(fb.after_walk(e, s, &self.walker, &mut f, dt));
                        }
                        match self.walker.phase() {
                            WalkPhase::Walking => self.state = controller_state::WALK,
                            WalkPhase::Stopped => {
                                self.state = controller_state::STAND;
                                self.stance = f.position;
                            }
                            _ => {}
                        }
                        f
                    }
                    Err(_) => {
                        // The DMPs refused the step (non-finite dt or state): hold where we are.
                        self.safe_stops += 1;
                        self.safe_stop_reason = safe_stop_reason::DMP_FAULT;
                        self.state = controller_state::STAND;
                        self.stance = self.last_feet;
                        FeetTargets {
                            position: self.stance,
                            velocity: [[0.0; 3]; 2],
                        }
                    }
                }
            }
            controller_state::SAFE_STOP => {
                self.t_state += dt;
                self.stand_up_feet()
            }
            _ => {
                self.t_state += dt;
                FeetTargets {
                    position: self.stance,
                    velocity: [[0.0; 3]; 2],
                }
            }
        };
        self.last_feet = feet.position;
        out.seq = s.seq;
        out.schema_version = SCHEMA_VERSION;
        out.mode = match self.state {
            controller_state::STAND | controller_state::SAFE_STOP => command_mode::HOLD,
            _ => command_mode::ACTIVE,
        };
        let mut clamped = false;
        for side in Side::BOTH {
            let i = side.index();
            let o = side.joint_offset();
            let mut last = [0.0; LEG_JOINTS];
            last.copy_from_slice(&self.last_q_des[o..o + LEG_JOINTS]);
            let target = FootTarget::flat(feet.position[i]);
            let sol = self.kin.ik_or(side, &target, &last);
            let velocity = FootVelocity {
                linear: feet.velocity[i],
                yaw_rate: 0.0,
            };
            let (qd, _) = self
                .kin
                .joint_velocities(side, &target, &velocity, self.period);
            self.ik_flags[i] = sol.flags;
            clamped |= !sol.flags.is_empty();
            out.q_des[o..o + LEG_JOINTS].copy_from_slice(&sol.q);
            if let Some(dq) = &joint_offsets {
                let lim = self.kin.limits(side);
                for j in 0..LEG_JOINTS {
                    out.q_des[o + j] = (sol.q[j] + dq[i][j]).clamp(lim[j][0], lim[j][1]);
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

    fn check(&self, req: &GaitRequest) -> Result<TaskRequest, GaitReply> {
        let mut reply = GaitReply::zeroed();
        reply.id = req.id;
        let mut t = *self.walker.target();
        let lim = &self.limits;
        for (bit, [lo, hi]) in [
            (task_field::STEP_LENGTH, lim.step_length),
            (task_field::SPEED, lim.speed),
            (task_field::CLEARANCE, lim.clearance),
            (task_field::HIP_HEIGHT, lim.hip_height),
        ] {
            if req.fields & bit == 0 {
                continue;
            }
            let v = req.targets.get(bit).unwrap_or(f64::NAN);
            reply.field = bit;
            reply.value = v;
            reply.lo = lo;
            reply.hi = hi;
            if !v.is_finite() {
                reply.reason = refusal::NOT_FINITE;
                return Err(reply);
            }
            if v < lo || v > hi {
                reply.reason = refusal::OUT_OF_RANGE;
                return Err(reply);
            }
            match bit {
                task_field::STEP_LENGTH => t.step_length = v,
                task_field::SPEED => t.speed = v,
                task_field::CLEARANCE => t.clearance = v,
                _ => t.hip_height = v,
            }
        }
        let period = t.step_period();
        let [lo, hi] = lim.step_period;
        if !(period >= lo && period <= hi) {
            reply.reason = refusal::INFEASIBLE;
            reply.field = task_field::STEP_LENGTH | task_field::SPEED;
            reply.value = period;
            reply.lo = lo;
            reply.hi = hi;
            return Err(reply);
        }
        Ok(t)
    }

    /// Answers an operator's gait request. A refusal leaves the walk untouched.
    pub fn handle_request(&mut self, req: &GaitRequest) -> GaitReply {
        let mut reply = GaitReply::zeroed();
        reply.id = req.id;
        let walking = matches!(
            self.state,
            controller_state::START | controller_state::WALK | controller_state::STOP
        );
        let result = match req.kind {
            gait_request_kind::SET => match self.check(req) {
                Ok(t) => {
                    // Hip height changes the standing pose too.
                    self.walker.set_target(t);
                    if self.state == controller_state::STAND {
                        self.stance = self.walker.standing_feet();
                        self.from = self.last_feet;
                        self.state = controller_state::STAND_UP;
                        self.t_state = 0.0;
                    }
                    Ok(())
                }
                Err(r) => Err(r),
            },
            gait_request_kind::START => {
                if self.state == controller_state::STAND || self.state == controller_state::STOP {
                    if self.walker.start().is_ok() {
                        if let Some(f) = self.feedback.as_mut() {
                            f.reset();
                        }
                        self.state = controller_state::START;
                        Ok(())
                    } else {
                        reply.reason = refusal::WRONG_STATE;
                        Err(reply)
                    }
                } else if walking {
                    Ok(())
                } else {
                    reply.reason = refusal::WRONG_STATE;
                    Err(reply)
                }
            }
            gait_request_kind::STOP => {
                if walking {
                    self.walker.stop();
                    self.state = controller_state::STOP;
                    Ok(())
                } else if self.state == controller_state::STAND {
                    Ok(())
                } else {
                    reply.reason = refusal::WRONG_STATE;
                    Err(reply)
                }
            }
            _ => {
                reply.reason = refusal::UNKNOWN_KIND;
                Err(reply)
            }
        };
        let mut reply = match result {
            Ok(()) => {
                reply.accepted = 1;
                reply
            }
            Err(r) => {
                self.refused_requests += 1;
                r
            }
        };
        reply.state = self.state;
        reply
    }

    /// Fills the controller's part of a telemetry record.
    pub fn fill_record(&self, r: &mut TickRecord) {
        r.state = self.state;
        r.foot_target = self.last_feet;
        r.ik_flags = [self.ik_flags[0].bits(), self.ik_flags[1].bits()];
        let (phase, omega) = self.walker.phase_and_omega();
        r.phase = phase;
        r.omega = omega;
        r.adjust_foot = -1;
        if let Some((seq, a)) = self.last_adjustment {
            if seq == r.seq {
                r.adjust_foot = a.foot as i32;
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
        let f = self.walker.feet();
        for leg in 0..2 {
            for k in 0..3 {
                r.dmp_g[3 * leg + k] = g[leg][k];
                r.dmp_r[3 * leg + k] = rr[leg][k];
                r.dmp_y[3 * leg + k] = f.position[leg][k];
            }
        }
    }

    /// Fills the controller's part of the status sample.
    pub fn fill_status(&self, st: &mut ControllerStatus) {
        st.state = self.state;
        st.safe_stops = self.safe_stops;
        st.safe_stop_reason = self.safe_stop_reason;
        let (phase, omega) = self.walker.phase_and_omega();
        st.phase = phase;
        st.omega = omega;
        let target = self.walker.target();
        st.target = to_wire(target);
        // In effect now: the walk's amplitude ramp scales step length and clearance.
        let lambda = self.walker.lambda();
        st.current = TaskVariables {
            step_length: lambda * target.step_length,
            speed: lambda * target.speed,
            clearance: lambda * target.clearance,
            hip_height: target.hip_height,
        };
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
