//! The per-tick record: what the loop saw and the controller did in one tick, filled in place
//! inside the tick (plain `Copy` data, no allocation) and handed to the runtime's telemetry
//! writer, which turns it into CSV and MCAP off the loop.

use ipc_schema::JOINT_COUNT;

/// One tick, as the loop saw it. Plain data, `Copy`: filled in place in the tick.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickRecord {
    /// Sensor sequence number answered.
    pub seq: u64,
    /// Sensor time (s).
    pub time: f64,
    /// Controller state (`ipc_schema::controller_state`).
    pub state: u32,
    /// Left-leg oscillator phase φ (rad).
    pub phase: f64,
    /// Oscillator frequency ω (rad/s).
    pub omega: f64,
    /// The six DMPs' outputs y: left x, y, z, right x, y, z (m).
    pub dmp_y: [f64; 6],
    /// The six DMPs' offsets g (m).
    pub dmp_g: [f64; 6],
    /// The six DMPs' amplitudes r (m).
    pub dmp_r: [f64; 6],
    /// Foot targets in the hip frame, [left, right] (m).
    pub foot_target: [[f64; 3]; 2],
    /// Joint position setpoints (rad).
    pub q_des: [f64; JOINT_COUNT],
    /// Measured joint positions (rad).
    pub q: [f64; JOINT_COUNT],
    /// Contact flags, [left, right].
    pub contact: [u32; 2],
    /// Normal foot forces (N).
    pub foot_force: [f64; 2],
    /// Pelvis position, world (m).
    pub pelvis: [f64; 3],
    /// Torso tilt (rad).
    pub tilt: f64,
    /// Pelvis orientation, world from pelvis (w, x, y, z); the writer turns it into roll,
    /// pitch and yaw.
    pub orientation: [f64; 4],
    /// IK flags per leg (bits of [`crate::ik::IkFlags`]).
    pub ik_flags: [u16; 2],
    /// The foot whose Z DMP the ground adaptation adjusted at this tick, or -1.
    pub adjust_foot: i32,
    /// That DMP's offset g before and after (m).
    pub adjust_g: [f64; 2],
    /// That DMP's amplitude r before and after (m).
    pub adjust_r: [f64; 2],
    /// Estimated ground height under each foot relative to the nominal level (m).
    pub ground: [f64; 2],
    /// The body's shift towards the support's ground (m).
    pub body: f64,
    /// Balance feedback, columns [`crate::feedback::TELEMETRY_COLUMNS`] (zero when off).
    pub feedback: [f64; crate::feedback::TELEMETRY_COLUMNS.len()],
    /// Wake-up lateness (ns; 0 in lockstep).
    pub lateness_ns: u64,
    /// Compute time of the previous tick (ns).
    pub compute_ns: u64,
    /// 1 if this tick ran on the last good sample inside a gap in the samples (ridden through).
    pub ridden_through: u32,
    /// Gaps in the sensor samples so far.
    pub link_gaps: u64,
    /// Safe stops so far.
    pub safe_stops: u64,
}

impl TickRecord {
    /// All zero.
    pub const fn zeroed() -> Self {
        Self {
            seq: 0,
            time: 0.0,
            state: 0,
            phase: 0.0,
            omega: 0.0,
            dmp_y: [0.0; 6],
            dmp_g: [0.0; 6],
            dmp_r: [0.0; 6],
            foot_target: [[0.0; 3]; 2],
            q_des: [0.0; JOINT_COUNT],
            q: [0.0; JOINT_COUNT],
            contact: [0; 2],
            foot_force: [0.0; 2],
            pelvis: [0.0; 3],
            tilt: 0.0,
            orientation: [1.0, 0.0, 0.0, 0.0],
            ik_flags: [0; 2],
            adjust_foot: -1,
            adjust_g: [0.0; 2],
            adjust_r: [0.0; 2],
            ground: [0.0; 2],
            body: 0.0,
            feedback: [0.0; crate::feedback::TELEMETRY_COLUMNS.len()],
            lateness_ns: 0,
            compute_ns: 0,
            ridden_through: 0,
            link_gaps: 0,
            safe_stops: 0,
        }
    }
}
