//! When the robot has fallen: the one rule the run summary, the experiments, the daemon's
//! readiness check and the tests apply.
//!
//! A fall is the pelvis below [`FALL_HEIGHT_FRACTION`] of the commanded hip height, or the torso
//! tilted more than [`FALL_TILT_DEG`] from vertical.
//!
//! ```
//! use dmpwalk_core::fall::{fallen, tilt_from_quaternion};
//! let upright = [1.0, 0.0, 0.0, 0.0];
//! assert!(!fallen(0.55, tilt_from_quaternion(&upright), 0.56));
//! assert!(fallen(0.30, 0.0, 0.56)); // crouched below 70 % of the hip height
//! ```

/// The pelvis below this share of the hip height is a fall: a walk's deepest dip (the stance
/// leg's compliance, a step down) stays above 90 %, a robot on its knees or back is below 50 %.
pub const FALL_HEIGHT_FRACTION: f64 = 0.7;

/// A torso tilted more than this from vertical (degrees) is a fall: the open-loop walk's
/// largest tilt is a few degrees, and past about 30° no stance recovers.
pub const FALL_TILT_DEG: f64 = 30.0;

/// Torso tilt from vertical (rad) of the pelvis orientation (w, x, y, z), world from pelvis: the
/// angle between the pelvis z axis and the world's.
#[inline]
pub fn tilt_from_quaternion(q: &[f64; 4]) -> f64 {
    let c = 1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]);
    c.clamp(-1.0, 1.0).acos()
}

/// Whether a robot with its pelvis `pelvis_height` above the ground (m) and its torso tilted
/// `tilt` (rad) has fallen, for a commanded hip height `hip_height` (m).
#[inline]
pub fn fallen(pelvis_height: f64, tilt: f64, hip_height: f64) -> bool {
    pelvis_height < FALL_HEIGHT_FRACTION * hip_height || tilt > FALL_TILT_DEG.to_radians()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tilt_of_known_rotations() {
        assert!(tilt_from_quaternion(&[1.0, 0.0, 0.0, 0.0]).abs() < 1e-12);
        let a: f64 = 0.3;
        let q = [(a / 2.0).cos(), (a / 2.0).sin(), 0.0, 0.0];
        assert!((tilt_from_quaternion(&q) - a).abs() < 1e-12);
        // Yaw is not tilt.
        let q = [(a / 2.0).cos(), 0.0, 0.0, (a / 2.0).sin()];
        assert!(tilt_from_quaternion(&q).abs() < 1e-7);
    }

    #[test]
    fn the_rule_at_its_edges() {
        assert!(!fallen(0.56, 0.05, 0.56));
        assert!(fallen(0.17, 1.57, 0.56), "lying");
        assert!(fallen(0.35, 0.1, 0.56), "crouched below 70%");
        assert!(fallen(0.55, 35f64.to_radians(), 0.56), "tilted");
        assert!(!fallen(0.7 * 0.56, 0.0, 0.56), "exactly 70% is standing");
    }
}
