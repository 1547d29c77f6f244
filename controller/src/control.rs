//! The control law of one tick: from a validated sensor sample to a joint command.
//!
//! States (`ipc_schema::controller_state`): WAITING for the first sample → STAND_UP (the feet
//! move in the hip frame from where the measured joints put them to the stance, on a
//! minimum-jerk profile, through the leg IK) → STAND (hold). A lost sensor link stops the
//! motion targets (LINK_LOST); when samples return the robot stands up again from where it is.
//!
//! `tick` is allocation-free and never panics; the command it writes is finite whatever the
//! sample held (the loop's final guard checks once more).

use ipc_schema::{
    command_mode, controller_state, gait_request_kind, refusal, CommandSample, ControllerStatus,
    GaitReply, GaitRequest, SensorSample, JOINT_COUNT, LEG_JOINTS, SCHEMA_VERSION,
};

use crate::config::Config;
use crate::ik::{FootTarget, FootVelocity, IkFlags, LegKinematics, Side};
use crate::robot::RobotModel;

/// Why a controller could not be built.
#[derive(Debug, thiserror::Error)]
pub enum ControllerError {
    /// The stance is not reachable by the legs.
    #[error("{file}: the stance (hip height {hip_height} m, step width {step_width} m) is not reachable: {why}")]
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

/// The controller of one robot.
pub struct Controller {
    kin: LegKinematics,
    kp: [f64; JOINT_COUNT],
    kd: [f64; JOINT_COUNT],
    stance: [[f64; 3]; 2],
    stand_up_time: f64,
    hip_height: f64,
    state: u32,
    t_state: f64,
    from: [[f64; 3]; 2],
    last_q_des: [f64; JOINT_COUNT],
    last_feet: [[f64; 3]; 2],
    /// IK flags of the last tick, per leg.
    pub ik_flags: [IkFlags; 2],
    period: f64,
    /// Ticks whose IK clamped a target.
    pub ik_clamped_ticks: u64,
}

impl Controller {
    /// A controller for `robot` configured by `config`.
    pub fn new(config: &Config, robot: &RobotModel) -> Result<Self, ControllerError> {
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
        let stance = [
            [s.foot_x, 0.5 * s.step_width, -s.hip_height],
            [s.foot_x, -0.5 * s.step_width, -s.hip_height],
        ];
        for side in Side::BOTH {
            let sol = kin.ik(side, &FootTarget::flat(stance[side.index()]));
            if !sol.flags.is_empty() {
                return Err(ControllerError::UnreachableStance {
                    file: config.file.display().to_string(),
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
            hip_height: s.hip_height,
            state: controller_state::WAITING,
            t_state: 0.0,
            from: stance,
            last_q_des: [0.0; JOINT_COUNT],
            last_feet: stance,
            ik_flags: [IkFlags::NONE; 2],
            period: config.period(),
            ik_clamped_ticks: 0,
        })
    }

    /// The current state (`ipc_schema::controller_state`).
    pub fn state(&self) -> u32 {
        self.state
    }

    /// The damping gain of damping commands.
    pub fn damping(&self) -> f64 {
        DAMPING
    }

    /// The sensor link was lost: stop sending motion targets until samples return.
    pub fn link_lost(&mut self) {
        self.state = controller_state::LINK_LOST;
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

    /// Foot targets and velocities in the hip frame at the current state time.
    fn feet(&self) -> ([[f64; 3]; 2], [[f64; 3]; 2]) {
        match self.state {
            controller_state::STAND_UP => {
                let (s, ds) = min_jerk(self.t_state / self.stand_up_time);
                let rate = ds / self.stand_up_time;
                let mut p = [[0.0; 3]; 2];
                let mut v = [[0.0; 3]; 2];
                for side in 0..2 {
                    for k in 0..3 {
                        let d = self.stance[side][k] - self.from[side][k];
                        p[side][k] = self.from[side][k] + d * s;
                        v[side][k] = d * rate;
                    }
                }
                (p, v)
            }
            _ => (self.stance, [[0.0; 3]; 2]),
        }
    }

    /// One control tick: `dt` is the true time since the previous tick (s).
    pub fn tick(&mut self, s: &SensorSample, dt: f64, out: &mut CommandSample) {
        let dt = if dt.is_finite() && dt > 0.0 {
            dt.min(0.1)
        } else {
            0.0
        };
        match self.state {
            controller_state::WAITING | controller_state::LINK_LOST => self.begin_stand_up(s),
            controller_state::STAND_UP => {
                self.t_state += dt;
                if self.t_state >= self.stand_up_time {
                    self.state = controller_state::STAND;
                    self.t_state = 0.0;
                }
            }
            _ => self.t_state += dt,
        }
        let (feet, vel) = self.feet();
        self.last_feet = feet;
        out.seq = s.seq;
        out.schema_version = SCHEMA_VERSION;
        out.mode = if self.state == controller_state::STAND {
            command_mode::HOLD
        } else {
            command_mode::ACTIVE
        };
        let mut clamped = false;
        for side in Side::BOTH {
            let i = side.index();
            let o = side.joint_offset();
            let mut last = [0.0; LEG_JOINTS];
            last.copy_from_slice(&self.last_q_des[o..o + LEG_JOINTS]);
            let target = FootTarget::flat(feet[i]);
            let sol = self.kin.ik_or(side, &target, &last);
            let velocity = FootVelocity {
                linear: vel[i],
                yaw_rate: 0.0,
            };
            let (qd, _) = self
                .kin
                .joint_velocities(side, &target, &velocity, self.period);
            self.ik_flags[i] = sol.flags;
            clamped |= !sol.flags.is_empty();
            out.q_des[o..o + LEG_JOINTS].copy_from_slice(&sol.q);
            out.qd_des[o..o + LEG_JOINTS].copy_from_slice(&qd);
        }
        if clamped {
            self.ik_clamped_ticks += 1;
        }
        out.kp = self.kp;
        out.kd = self.kd;
        self.last_q_des = out.q_des;
    }

    /// Answers an operator's gait request (walking arrives with the gait controller).
    pub fn handle_request(&mut self, req: &GaitRequest) -> GaitReply {
        let mut reply = GaitReply::zeroed();
        reply.id = req.id;
        match req.kind {
            gait_request_kind::START | gait_request_kind::STOP | gait_request_kind::SET => {
                reply.reason = refusal::WRONG_STATE;
            }
            _ => reply.reason = refusal::UNKNOWN_KIND,
        }
        reply
    }

    /// Fills the controller's part of a telemetry record.
    pub fn fill_record(&self, r: &mut crate::telemetry::TickRecord) {
        r.state = self.state;
        r.foot_target = self.last_feet;
        r.ik_flags = [self.ik_flags[0].bits(), self.ik_flags[1].bits()];
    }

    /// Fills the controller's part of the status sample.
    pub fn fill_status(&self, st: &mut ControllerStatus) {
        st.state = self.state;
        st.phase = 0.0;
        st.omega = 0.0;
        st.current.hip_height = self.hip_height;
        st.target.hip_height = self.hip_height;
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
