//! Foot placement from the divergent component of motion (capture point).
//!
//! # The law
//! With the centre of mass c relative to the stance sole (heading frame, horizontal) and
//! ω₀ = √(g/z_c) the linear inverted pendulum's rate, the divergent component of motion is
//!
//! ξ = c + ċ/ω₀,   and with the support fixed at p:  ξ̇ = ω₀(ξ − p),
//!
//! so an error e = ξ − ξ_ref grows as e(t) = e(t_s)·exp(ω₀(t − t_s)) until the next foot is
//! down. Once per step, when the swing has gone `sample_share` of its way, the error is measured
//! and predicted to the planned touchdown, t_r = (1 − sample_share)·T_swing later:
//!
//! e_td = e(t_s)·exp(ω₀·t_r),   Δg = K ∘ e_td   (clamped)
//!
//! and the swing foot's X and Y goals g move by Δg (through the DMPs' goal filter, so the foot
//! moves there smoothly in the air). In the pendulum, K = 1 puts the new support under the
//! predicted error and removes it in one step (deadbeat); K < 1 removes a share of it per step.
//! The offset stays while that foot stands (the hip moves over it as planned) and is replaced
//! at its next swing, so a disturbance that is gone leaves no trace after two steps.
//!
//! # Measured and reference ξ
//! Measured: c − p from the stance leg's forward kinematics of the measured joints, rotated by
//! the IMU's tilt; ċ from the measured joint rates and the IMU's angular rate
//! ([`BodyEstimate`]). The centre of mass is taken fixed in the pelvis frame at
//! `com_above_hip` above the hip line (the legs' share moves it by a few millimetres, the same
//! in both). Reference: the same quantities from the DMPs' commanded stance foot (position and
//! velocity in the hip frame, pelvis upright): what the unperturbed pattern implies at that
//! phase. The stance foot is the one the pattern puts in stance (the other one swings).

use nalgebra::Vector2;

use super::{bounded, BodyEstimate, RangeError};
use crate::leg::Leg;
use crate::walk::Walker;

/// `[feedback.placement]`
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlacementConfig {
    /// Whether the term acts.
    pub enabled: bool,
    /// K: goal shift per predicted touchdown error of ξ, `[x, y]` (m/m; 1 is the pendulum's
    /// deadbeat gain).
    pub gain: [f64; 2],
    /// Share of the swing after which the error is measured (0 to 1).
    pub sample_share: f64,
    /// The error the unperturbed walk shows at the sample point, `[x, y]` (m; y towards the
    /// swing side), from the stance leg's give under the body's weight and the servos' lag:
    /// subtracted before the gain. Measured on level ground with the gain at 0 (README,
    /// "Balance feedback").
    pub bias: [f64; 2],
    /// Measured errors within this (per axis) move nothing, and larger ones by their excess
    /// (m): the walk's own residuals after the bias are a few millimetres.
    pub dead_band: f64,
    /// Largest shift of a goal, `[x, y]` (m).
    pub max_shift: [f64; 2],
    /// Largest lateral shift towards the other foot (m): keeps the legs from crossing.
    pub max_inward: f64,
}

impl PlacementConfig {
    /// Off.
    pub const OFF: Self = Self {
        enabled: false,
        gain: [0.0; 2],
        sample_share: 0.5,
        bias: [0.0; 2],
        dead_band: 0.0,
        max_shift: [0.0; 2],
        max_inward: 0.0,
    };

    pub(crate) fn check(&self) -> Result<(), RangeError> {
        bounded("placement.gain[0]", self.gain[0], 0.0, 3.0, "m/m")?;
        bounded("placement.gain[1]", self.gain[1], 0.0, 3.0, "m/m")?;
        bounded(
            "placement.sample_share",
            self.sample_share,
            0.05,
            0.95,
            "share of the swing",
        )?;
        bounded("placement.bias[0]", self.bias[0], -0.05, 0.05, "m")?;
        bounded("placement.bias[1]", self.bias[1], -0.05, 0.05, "m")?;
        bounded("placement.dead_band", self.dead_band, 0.0, 0.1, "m")?;
        bounded("placement.max_shift[0]", self.max_shift[0], 0.0, 0.2, "m")?;
        bounded("placement.max_shift[1]", self.max_shift[1], 0.0, 0.2, "m")?;
        bounded("placement.max_inward", self.max_inward, 0.0, 0.1, "m")
    }
}

/// The term's state.
#[derive(Debug, Clone)]
pub struct Placement {
    com_above_hip: f64,
    omega0: f64,
    /// This swing's error has been measured, per leg.
    sampled: [bool; 2],
    /// The goal shifts in effect, `[leg][x, y]` (m).
    offsets: [[f64; 2]; 2],
    /// The last measured error of ξ (m), for telemetry.
    error: [f64; 2],
}

impl Placement {
    /// For a centre of mass `com_above_hip` above the hip line (m) and the pendulum's ω₀ (1/s).
    pub fn new(com_above_hip: f64, omega0: f64) -> Self {
        Self {
            com_above_hip,
            omega0,
            sampled: [false; 2],
            offsets: [[0.0; 2]; 2],
            error: [0.0; 2],
        }
    }

    /// The goal shifts in effect, `[leg][x, y]` (m).
    pub fn offsets(&self) -> [[f64; 2]; 2] {
        self.offsets
    }

    /// The last measured error of ξ, `[x, y]` (m).
    pub fn dcm_error(&self) -> [f64; 2] {
        self.error
    }

    /// No step in progress; no shift.
    pub fn reset(&mut self) {
        self.sampled = [false; 2];
        self.offsets = [[0.0; 2]; 2];
        self.error = [0.0; 2];
    }

    /// ξ − ξ_ref of the stance leg `stance` (heading frame, horizontal; m).
    pub fn error(&self, est: &BodyEstimate, walker: &Walker, stance: usize) -> Vector2<f64> {
        let com_p = nalgebra::Vector3::new(0.0, 0.0, self.com_above_hip);
        let com = est.tilt * com_p;
        let d = com - est.sole[stance];
        let d_dot = est.rate.cross(&com) - est.sole_velocity[stance];
        let xi = d.xy() + d_dot.xy() / self.omega0;
        let f = walker.feet();
        let p = nalgebra::Vector3::from(f.position[Leg::BOTH[stance]]);
        let v = nalgebra::Vector3::from(f.velocity[Leg::BOTH[stance]]);
        let xi_ref = (com_p - p).xy() - v.xy() / self.omega0;
        xi - xi_ref
    }

    /// One tick: measures the error once per swing and shifts that swing's goals.
    pub fn tick(&mut self, cfg: &PlacementConfig, est: &BodyEstimate, walker: &mut Walker) {
        let (_, omega) = walker.phase_and_omega();
        let swing = walker.swing_span();
        for leg in 0..2 {
            let share = walker.leg_phase(leg) / swing;
            if share >= 1.0 {
                self.sampled[leg] = false;
                continue;
            }
            if self.sampled[leg] || share < cfg.sample_share {
                continue;
            }
            self.sampled[leg] = true;
            // Towards the other foot is −y for the left leg, +y for the right.
            let outward = if leg == 0 { 1.0 } else { -1.0 };
            let e =
                self.error(est, walker, 1 - leg) - Vector2::new(cfg.bias[0], outward * cfg.bias[1]);
            self.error = [e.x, e.y];
            let t_rest = (1.0 - share) * swing / omega;
            let grow = (self.omega0 * t_rest).exp();
            for k in 0..2 {
                let excess = e[k] - e[k].clamp(-cfg.dead_band, cfg.dead_band);
                let shift = cfg.gain[k] * excess * grow;
                let (lo, hi) = if k == 1 {
                    let inward = cfg.max_inward.min(cfg.max_shift[1]);
                    if outward > 0.0 {
                        (-inward, cfg.max_shift[1])
                    } else {
                        (-cfg.max_shift[1], inward)
                    }
                } else {
                    (-cfg.max_shift[0], cfg.max_shift[0])
                };
                self.offsets[leg][k] = shift.clamp(lo, hi);
            }
        }
        walker.set_placement(self.offsets);
    }
}
