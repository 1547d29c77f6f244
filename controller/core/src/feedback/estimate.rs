//! What the robot's own sensors say about its body: the pelvis attitude and rate from the IMU,
//! and each sole's pose relative to the pelvis from the leg kinematics of the measured joints.
//! No ground truth of the simulator is read (`pelvis_position`, `pelvis_velocity` and
//! `disturbance_force` of the sample are for analysis only).
//!
//! # Frames
//! - pelvis frame P: the IMU's (origin midway between the hips, x forward, y left, z up);
//! - heading frame H: at the pelvis origin, z up (gravity-aligned), x the pelvis x axis
//!   projected onto the horizontal plane. The DMPs' hip frame is P, which is H when the pelvis
//!   is upright: the walk's task-space targets are meant in H.
//!
//! R = R_H←P is the pelvis *tilt*: the IMU's orientation with its yaw removed.

use nalgebra::{Rotation3, UnitQuaternion, Vector3};

use ipc_schema::{SensorSample, LEG_JOINTS};

use crate::ik::LegKinematics;
use crate::leg::Leg;

/// Time step of the central difference that turns measured joint rates into sole velocities
/// (s): small against the gait's time scale (0.7 s steps), large against rounding.
const RATE_STEP: f64 = 1e-3;

/// The body's state from the IMU and the leg kinematics of one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyEstimate {
    /// The pelvis tilt R_H←P.
    pub tilt: Rotation3<f64>,
    /// Rotation about the heading frame's x axis (rad, positive: left side up).
    pub roll: f64,
    /// Rotation about its y axis (rad, positive: leaning forward).
    pub pitch: f64,
    /// The pelvis angular velocity in H (rad/s).
    pub rate: Vector3<f64>,
    /// Each sole's reference point relative to the pelvis origin, in H (m), `[left, right]`.
    pub sole: [Vector3<f64>; 2],
    /// Its velocity relative to the pelvis origin as seen in the world, in H (m/s): the
    /// rotation of the pelvis (ω × p) plus the legs' own motion.
    pub sole_velocity: [Vector3<f64>; 2],
    /// Each foot's attitude in H: R_H←foot.
    pub foot: [Rotation3<f64>; 2],
}

impl BodyEstimate {
    /// The estimate from `s`. Allocation-free; a non-unit or non-finite orientation gives an
    /// upright pelvis (the sample check refuses such samples before the tick).
    pub fn of(s: &SensorSample, kin: &LegKinematics) -> Self {
        let [w, x, y, z] = s.pelvis_orientation;
        let q = nalgebra::Quaternion::new(w, x, y, z);
        let attitude = if q.norm().is_finite() && q.norm() > 0.5 {
            UnitQuaternion::from_quaternion(q)
        } else {
            UnitQuaternion::identity()
        };
        // ZYX: attitude = Rz(yaw)·Ry(pitch)·Rx(roll), so the tilt Rz(−yaw)·attitude is
        // Ry(pitch)·Rx(roll) and has the same roll and pitch.
        let (roll, pitch, yaw) = attitude.euler_angles();
        let tilt =
            Rotation3::from_axis_angle(&Vector3::z_axis(), -yaw) * attitude.to_rotation_matrix();
        let omega_p = Vector3::from(s.imu_angular_velocity);
        let rate = tilt * omega_p;
        let mut sole = [Vector3::zeros(); 2];
        let mut sole_velocity = [Vector3::zeros(); 2];
        let mut foot = [Rotation3::identity(); 2];
        for side in Leg::BOTH {
            let o = side.joint_offset();
            let q: [f64; LEG_JOINTS] = core::array::from_fn(|j| s.q[o + j]);
            let qd: [f64; LEG_JOINTS] = core::array::from_fn(|j| s.qd[o + j]);
            let pose = kin.fk(side, &q);
            let ahead: [f64; LEG_JOINTS] = core::array::from_fn(|j| q[j] + 0.5 * RATE_STEP * qd[j]);
            let behind: [f64; LEG_JOINTS] =
                core::array::from_fn(|j| q[j] - 0.5 * RATE_STEP * qd[j]);
            let pa = Vector3::from(kin.fk(side, &ahead).sole);
            let pb = Vector3::from(kin.fk(side, &behind).sole);
            let p = Vector3::from(pose.sole);
            let own = (pa - pb) / RATE_STEP;
            let i = side.index();
            sole[i] = tilt * p;
            sole_velocity[i] = tilt * (omega_p.cross(&p) + own);
            let r = &pose.rotation;
            foot[i] = tilt
                * Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
                    r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
                ));
        }
        Self {
            tilt,
            roll,
            pitch,
            rate,
            sole,
            sole_velocity,
            foot,
        }
    }
}
