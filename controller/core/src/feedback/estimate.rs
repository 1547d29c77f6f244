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

/// The body's state from the IMU and the leg kinematics of one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyEstimate {
    /// The pelvis tilt R_H←P.
    pub tilt: Rotation3<f64>,
    /// Rotation about the heading frame's x axis (rad, positive: left side up).
    pub roll: f64,
    /// Rotation about its y axis (rad, positive: leaning forward).
    pub pitch: f64,
    /// The pelvis heading: the IMU's yaw about the vertical (rad, in (−π, π]).
    pub yaw: f64,
    /// The pelvis angular velocity in H (rad/s).
    pub rate: Vector3<f64>,
    /// Each sole's reference point relative to the pelvis origin, in H (m), `[left, right]`.
    pub sole: [Vector3<f64>; 2],
    /// Its velocity relative to the pelvis origin as seen in the world, in H (m/s): the
    /// rotation of the pelvis (ω × p) plus the legs' own motion.
    pub sole_velocity: [Vector3<f64>; 2],
    /// Each foot's attitude in H: R_H←foot.
    pub foot: [Rotation3<f64>; 2],
    /// Each foot's angular velocity in the world, in H (rad/s): the pelvis' plus the leg's.
    pub foot_rate: [Vector3<f64>; 2],
    /// Each sole's tilt in H, `[roll, pitch]` (rad): [`sole_tilt`] of `foot`.
    pub foot_tilt: [[f64; 2]; 2],
}

/// A sole's tilt from its attitude in H, `[roll, pitch]` (rad): about x (the left side up) and
/// about y (the toe down), from where the sole's normal points.
pub fn sole_tilt(foot: &Rotation3<f64>) -> [f64; 2] {
    let n = foot * Vector3::z();
    [(-n.y).atan2(n.z), n.x.atan2(n.z)]
}

/// A foot's yaw in H (rad): the heading of its x axis about the vertical.
pub fn foot_yaw(foot: &Rotation3<f64>) -> f64 {
    let m = foot.matrix();
    m[(1, 0)].atan2(m[(0, 0)])
}

/// A foot pose's rotation as a matrix.
fn rotation(pose: &crate::ik::FootPose) -> Rotation3<f64> {
    let r = &pose.rotation;
    Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
        r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
    ))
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
        let mut foot_rate = [Vector3::zeros(); 2];
        let mut foot_tilt = [[0.0; 2]; 2];
        for side in Leg::BOTH {
            let o = side.joint_offset();
            let q: [f64; LEG_JOINTS] = core::array::from_fn(|j| s.q[o + j]);
            let qd: [f64; LEG_JOINTS] = core::array::from_fn(|j| s.qd[o + j]);
            let (pose, own) = kin.fk_rates(side, &q, &qd);
            let p = Vector3::from(pose.sole);
            let i = side.index();
            sole[i] = tilt * p;
            sole_velocity[i] = tilt * (omega_p.cross(&p) + Vector3::from(own.velocity));
            foot[i] = tilt * rotation(&pose);
            foot_tilt[i] = sole_tilt(&foot[i]);
            foot_rate[i] = tilt * (omega_p + Vector3::from(own.angular));
        }
        Self {
            tilt,
            roll,
            pitch,
            yaw,
            rate,
            sole,
            sole_velocity,
            foot,
            foot_rate,
            foot_tilt,
        }
    }
}
