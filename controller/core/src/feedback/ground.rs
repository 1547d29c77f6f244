//! Ground: where the sole actually meets the ground, for the impact-triggered g/r adaptation
//! ([`crate::walk::AdaptationConfig`]).
//!
//! Without this term the adaptation measures each foot's height at its reference point (the
//! sole point below the ankle). A sole that lands across an edge, with its toe or heel on the
//! edge and the other end in the air, is tilted: its reference point is then not where it
//! touches, and the ground height it reports is off by up to half a sole length times the tilt.
//! With the term, a foot's height is that of its contact:
//!
//! - where its sole's corner load cells carry weight (`foot_corner_force`, at least
//!   `min_corner_force` in all), the centre of pressure p_cop = Σ Fᵢcᵢ / Σ Fᵢ over the corners cᵢ
//!   of the sole (foot frame), placed by the foot's measured pose:
//!   h = (p_sole + R_foot·p_cop)_z in the gravity-aligned heading frame;
//! - otherwise (in the air, or a robot without corner cells) the lowest point of the sole at
//!   its measured attitude, min over the corners of (p_sole + R_foot·cᵢ)_z: the point that meets
//!   the ground first.
//!
//! For a flat sole both are its reference point's height, so on level ground the adaptation
//! sees what it saw without the term.

use nalgebra::Vector3;

use ipc_schema::SensorSample;

use super::{bounded, BodyEstimate, RangeError};
use crate::robot::Geometry;

/// `[feedback.ground]`
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundConfig {
    /// Whether the term acts.
    pub enabled: bool,
    /// Total corner load above which the centre of pressure places the contact (N).
    pub min_corner_force: f64,
    /// Share of a loaded sole's measured tilt taken into its ankle (0 to 1): the sole lies on
    /// the ground as it is, the pelvis stays upright.
    pub conform: f64,
    /// Time constant of that correction (s).
    pub conform_time_constant: f64,
    /// Largest correction (rad).
    pub max_conform: f64,
}

impl GroundConfig {
    /// Off.
    pub const OFF: Self = Self {
        enabled: false,
        min_corner_force: 0.0,
        conform: 0.0,
        conform_time_constant: 0.05,
        max_conform: 0.0,
    };

    pub(crate) fn check(&self) -> Result<(), RangeError> {
        bounded(
            "ground.min_corner_force",
            self.min_corner_force,
            0.0,
            2000.0,
            "N",
        )?;
        bounded(
            "ground.conform",
            self.conform,
            0.0,
            1.0,
            "share of the sole's tilt",
        )?;
        bounded(
            "ground.conform_time_constant",
            self.conform_time_constant,
            0.002,
            1.0,
            "s",
        )?;
        bounded("ground.max_conform", self.max_conform, 0.0, 0.5, "rad")
    }
}

/// The term's geometry and state.
#[derive(Debug, Clone)]
pub struct Ground {
    /// The sole's corners relative to the foot reference point, foot frame, in the wire's
    /// order (front-left, front-right, rear-left, rear-right).
    corners: [Vector3<f64>; 4],
    /// The ankle corrections in effect, `[leg][roll, pitch]` (rad).
    conform: [[f64; 2]; 2],
}

impl Ground {
    /// For the robot's sole geometry.
    pub fn new(g: &Geometry) -> Self {
        let front = g.foot_centre_x + 0.5 * g.foot_length;
        let rear = g.foot_centre_x - 0.5 * g.foot_length;
        let half = 0.5 * g.foot_width;
        Self {
            corners: [
                Vector3::new(front, half, 0.0),
                Vector3::new(front, -half, 0.0),
                Vector3::new(rear, half, 0.0),
                Vector3::new(rear, -half, 0.0),
            ],
            conform: [[0.0; 2]; 2],
        }
    }

    /// The ankle corrections in effect, `[leg][roll, pitch]` (rad).
    pub fn conform(&self) -> [[f64; 2]; 2] {
        self.conform
    }

    /// No correction.
    pub fn reset(&mut self) {
        self.conform = [[0.0; 2]; 2];
    }

    /// One tick of the conforming ankles: each sole's measured tilt in the heading frame (IMU
    /// and leg kinematics), weighted by the share `load[leg]` of the weight it carries, is
    /// followed with the time constant, so a sole lying tilted on an edge keeps its ankle
    /// there and the pelvis upright. A flat sole (level ground) asks for nothing.
    pub fn conform_tick(
        &mut self,
        cfg: &GroundConfig,
        est: &BodyEstimate,
        load: [f64; 2],
        dt: f64,
    ) -> [[f64; 2]; 2] {
        let a = (dt / cfg.conform_time_constant).min(1.0);
        let m = cfg.max_conform;
        for leg in 0..2 {
            let n = est.foot[leg] * Vector3::z();
            // Tilts of the sole about x (roll: ankle roll) and y (pitch: ankle pitch).
            let tilt = [(-n.y).atan2(n.z), n.x.atan2(n.z)];
            for k in 0..2 {
                let want = (cfg.conform * load[leg] * tilt[k]).clamp(-m, m);
                self.conform[leg][k] += a * (want - self.conform[leg][k]);
            }
        }
        self.conform
    }

    /// Each sole's contact height relative to the pelvis origin, gravity-aligned (m).
    pub fn contact_heights(
        &self,
        cfg: &GroundConfig,
        est: &BodyEstimate,
        s: &SensorSample,
    ) -> [f64; 2] {
        core::array::from_fn(|leg| {
            let forces = &s.foot_corner_force[4 * leg..4 * leg + 4];
            let total: f64 = forces.iter().map(|f| f.max(0.0)).sum();
            let point = |c: &Vector3<f64>| (est.sole[leg] + est.foot[leg] * c).z;
            if total >= cfg.min_corner_force && total > 0.0 {
                let cop = self
                    .corners
                    .iter()
                    .zip(forces)
                    .fold(Vector3::zeros(), |acc, (c, f)| acc + c * f.max(0.0))
                    / total;
                point(&cop)
            } else {
                self.corners.iter().map(point).fold(f64::INFINITY, f64::min)
            }
        })
    }
}
