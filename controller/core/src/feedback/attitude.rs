//! Torso attitude: hip and ankle strategy from the IMU's tilt and rate.
//!
//! The torso is rigid on the pelvis, so the torso's attitude is the pelvis tilt (roll ψ, pitch
//! θ, [`BodyEstimate`]). With the stance sole on the ground, the leg's chain fixes the pelvis
//! attitude: for pitch, θ = θ_foot − (q_hip + q_knee + q_ankle), and for roll
//! ψ = ψ_foot − (q_hip_roll + q_ankle_roll). A tilt is undone by turning the stance leg's joints
//! by it: at the ankle (the whole body turns about the ankle: ankle strategy) or at the hip
//! (the torso turns about the hip: hip strategy). The term adds, to the stance leg's IK
//! setpoints,
//!
//! Δq_ankle = k_a ∘ (ψ, θ) + d_a ∘ (ψ̇, θ̇),   Δq_hip = k_h ∘ (ψ, θ) + d_h ∘ (ψ̇, θ̇)
//!
//! (roll joints get the roll part, pitch joints the pitch part; both legs' roll axes point
//! along +x, so the signs are the same on both sides), clamped to `max_correction`. k = 1
//! removes the tilt within one servo response if the sole stays put. "Stance" is weighted by
//! the share of the body's weight each sole carries (normal forces), so the correction moves
//! from one leg to the other through the load transfer.
//!
//! The swing leg's targets are meant in the gravity-aligned heading frame (the DMPs' hip frame
//! with the pelvis upright). With `swing_level` = s, a share s of the tilt is turned out of the
//! swing foot's target (its position rotated by R(sψ, sθ)ᵀ into the pelvis frame) and the foot
//! is tilted back by the same angles at its ankle, so that it lands level and where the
//! pattern meant it even when the body leans. The stance leg's targets are left in the pelvis
//! frame (its sole is on the ground).

use nalgebra::{Rotation3, Vector3};

use ipc_schema::LEG_JOINTS;

use super::{bounded, estimate, BodyEstimate, RangeError};
use crate::leg::Leg;
use crate::robot::leg_joint;
use crate::walk::FeetTargets;

/// `[feedback.attitude]`
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttitudeConfig {
    /// Whether the term acts.
    pub enabled: bool,
    /// k_a: stance ankle correction per tilt, `[roll, pitch]` (rad/rad).
    pub ankle_kp: [f64; 2],
    /// d_a: per tilt rate, `[roll, pitch]` (rad per rad/s).
    pub ankle_kd: [f64; 2],
    /// k_h: stance hip correction per tilt, `[roll, pitch]` (rad/rad).
    pub hip_kp: [f64; 2],
    /// d_h: per tilt rate, `[roll, pitch]` (rad per rad/s).
    pub hip_kd: [f64; 2],
    /// Tilts within this of upright ask for no stance correction (rad): the walk's own sway
    /// of the pelvis (about ±1.5° on level ground, the stance leg giving under the body's
    /// weight) is not a disturbance.
    pub tilt_dead_band: f64,
    /// Tilt rates within this ask for none either (rad/s; the level walk stays within
    /// ±0.3 rad/s).
    pub rate_dead_band: f64,
    /// s: share of the tilt turned out of the swing foot's target (0 to 1).
    pub swing_level: f64,
    /// Largest correction of any joint (rad).
    pub max_correction: f64,
    /// Share of the heading error (the pelvis yaw against its yaw when the walk started) that
    /// the feet's yaw targets take out (0 to 1): the swing foot lands turned back towards the
    /// walk's heading, the stance leg's hip yaw turns the pelvis back over its foot.
    pub heading: f64,
    /// Time constant of those yaw targets (s).
    pub heading_time_constant: f64,
}

impl AttitudeConfig {
    /// Off.
    pub const OFF: Self = Self {
        enabled: false,
        ankle_kp: [0.0; 2],
        ankle_kd: [0.0; 2],
        hip_kp: [0.0; 2],
        hip_kd: [0.0; 2],
        tilt_dead_band: 0.0,
        rate_dead_band: 0.0,
        swing_level: 0.0,
        max_correction: 0.0,
        heading: 0.0,
        heading_time_constant: 0.2,
    };

    pub(crate) fn check(&self) -> Result<(), RangeError> {
        const KP: &str = "rad/rad";
        const KD: &str = "rad per rad/s";
        bounded("attitude.ankle_kp[0]", self.ankle_kp[0], 0.0, 5.0, KP)?;
        bounded("attitude.ankle_kp[1]", self.ankle_kp[1], 0.0, 5.0, KP)?;
        bounded("attitude.ankle_kd[0]", self.ankle_kd[0], 0.0, 1.0, KD)?;
        bounded("attitude.ankle_kd[1]", self.ankle_kd[1], 0.0, 1.0, KD)?;
        bounded("attitude.hip_kp[0]", self.hip_kp[0], 0.0, 5.0, KP)?;
        bounded("attitude.hip_kp[1]", self.hip_kp[1], 0.0, 5.0, KP)?;
        bounded("attitude.hip_kd[0]", self.hip_kd[0], 0.0, 1.0, KD)?;
        bounded("attitude.hip_kd[1]", self.hip_kd[1], 0.0, 1.0, KD)?;
        bounded(
            "attitude.swing_level",
            self.swing_level,
            0.0,
            1.0,
            "share of the tilt",
        )?;
        bounded(
            "attitude.max_correction",
            self.max_correction,
            0.0,
            0.5,
            "rad",
        )
    }
}

/// The term's state.
#[derive(Debug, Clone, Default)]
pub struct Attitude {
    /// The last stance ankle correction, for telemetry.
    correction: [f64; 2],
    /// The heading the walk started with (rad), once seen.
    heading_ref: Option<f64>,
    /// The feet's yaw targets relative to the pelvis, `[left, right]` (rad).
    yaw: [f64; 2],
}

/// `a − b` wrapped to (−π, π].
fn angle_diff(a: f64, b: f64) -> f64 {
    let pi = core::f64::consts::PI;
    let d = (a - b).rem_euclid(2.0 * pi);
    if d > pi {
        d - 2.0 * pi
    } else {
        d
    }
}

impl Attitude {
    /// The last stance ankle correction `[roll, pitch]` of a fully loaded leg (rad).
    pub fn correction(&self) -> [f64; 2] {
        self.correction
    }

    /// The feet's yaw targets relative to the pelvis, `[left, right]` (rad).
    pub fn yaw(&self) -> [f64; 2] {
        self.yaw
    }

    /// A new walk: its heading is the one at its first tick.
    pub fn reset(&mut self) {
        self.heading_ref = None;
        self.yaw = [0.0; 2];
    }

    /// One tick: rotates the swing targets in `feet` and returns the joint corrections.
    pub fn tick(
        &mut self,
        cfg: &AttitudeConfig,
        est: &BodyEstimate,
        load: [f64; 2],
        feet: &mut FeetTargets,
        dt: f64,
    ) -> [[f64; LEG_JOINTS]; 2] {
        if cfg.heading > 0.0 {
            let reference = *self.heading_ref.get_or_insert(est.yaw);
            let error = angle_diff(est.yaw, reference);
            let a = (dt / cfg.heading_time_constant).min(1.0);
            let m = cfg.max_correction;
            for leg in 0..2 {
                // Stance: the foot's yaw on the ground against the walk's heading, so that the
                // pelvis comes back to it over the planted foot; swing: land turned back.
                let foot_yaw = estimate::foot_yaw(&est.foot[leg]);
                let stance = foot_yaw + error;
                let swing = -error;
                let want =
                    (cfg.heading * (load[leg] * stance + (1.0 - load[leg]) * swing)).clamp(-m, m);
                self.yaw[leg] += a * (want - self.yaw[leg]);
            }
        }
        let tilt = [est.roll, est.pitch];
        let m = cfg.max_correction;
        let beyond = |v: f64, band: f64| v - v.clamp(-band, band);
        let dev = tilt.map(|t| beyond(t, cfg.tilt_dead_band));
        let rate = [est.rate.x, est.rate.y].map(|r| beyond(r, cfg.rate_dead_band));
        let ankle: [f64; 2] = core::array::from_fn(|k| {
            (cfg.ankle_kp[k] * dev[k] + cfg.ankle_kd[k] * rate[k]).clamp(-m, m)
        });
        let hip: [f64; 2] = core::array::from_fn(|k| {
            (cfg.hip_kp[k] * dev[k] + cfg.hip_kd[k] * rate[k]).clamp(-m, m)
        });
        let level_tilt = tilt.map(|t| t.clamp(-m, m));
        self.correction = ankle;
        let mut dq = [[0.0; LEG_JOINTS]; 2];
        for leg in 0..2 {
            let w = load[leg];
            let level = cfg.swing_level * (1.0 - w);
            dq[leg][leg_joint::ANKLE_ROLL] = w * ankle[0] - level * level_tilt[0];
            dq[leg][leg_joint::ANKLE_PITCH] = w * ankle[1] - level * level_tilt[1];
            dq[leg][leg_joint::HIP_ROLL] = w * hip[0];
            dq[leg][leg_joint::HIP_PITCH] = w * hip[1];
            if level > 0.0 {
                // Heading frame → pelvis frame for a share `level` of the tilt.
                let r =
                    Rotation3::from_euler_angles(level * level_tilt[0], level * level_tilt[1], 0.0);
                let p = r.inverse() * Vector3::from(feet.position[Leg::BOTH[leg]]);
                let v = r.inverse() * Vector3::from(feet.velocity[Leg::BOTH[leg]]);
                feet.position[Leg::BOTH[leg]] = p.into();
                feet.velocity[Leg::BOTH[leg]] = v.into();
            }
        }
        dq
    }
}
