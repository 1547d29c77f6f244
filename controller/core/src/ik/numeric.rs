//! Kinematics of a general leg chain (an imported robot's, [`crate::chain`]): forward kinematics
//! as a product of exponentials, and the IK's refinement of the closed-form seed by damped Newton
//! steps on the foot's full pose.
//!
//! Each joint k turns by its wire angle q_k about its wire-signed unit axis a_k through its anchor
//! c_k (both in the pelvis frame at q = 0), so the leg's motion is
//! T(q) = E_0(q_0) · … · E_5(q_5), E_k(θ) = (R(a_k, θ), (I − R(a_k, θ)) c_k),
//! and the foot frame is T(q) applied to the foot at q = 0 (sole reference point, rotation I).
//!
//! The refinement solves T(q)·foot = target (position and rotation, six equations in six
//! unknowns) from the closed form's answer for the nearest ideal leg. Offsets of the size an
//! imported chain may have (at most a tenth of the leg length, [`crate::chain`]) leave the seed
//! within Newton's basin, so a few steps reach rounding level. Each step is one forward pass (the
//! Jacobian's columns are the world axes and anchors it visits) and one 6×6 Cholesky solve on the
//! stack; the damping grows with the residual so that a step near the straight-knee singularity
//! stays short. Everything is fixed-size: no allocation.

use nalgebra::{Matrix6, Vector6};

use super::Screws;
use crate::chain::{cross, dot, LegChain};

/// Newton steps at most (each ≈ 100 ns); a reachable target converges in 2–4.
pub const MAX_STEPS: usize = 8;
/// Residual (m, and rad for the rotation) below which the refinement stops: a hundredth of the
/// 1e-6 m the task asks of FK∘IK; from a seed a few millimetres off, two steps get there.
pub const CONVERGED: f64 = 1e-8;
/// Largest change of one joint angle in one step (rad).
const MAX_STEP: f64 = 0.3;

/// A chain in the solver's form: wire-signed unit axes, anchors, the foot reference point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Chain {
    pub axis: [[f64; 3]; 6],
    pub anchor: [[f64; 3]; 6],
    pub reference: [f64; 3],
    /// The hip centre the closed-form seed is solved about: x and z of the hip pitch anchor, y
    /// of the hip roll anchor.
    pub hip: [f64; 3],
}

impl Chain {
    pub fn new(c: &LegChain) -> Self {
        let unit = |v: [f64; 3]| {
            let n = dot(&v, &v).sqrt();
            v.map(|x| x / n)
        };
        let j = &c.joints;
        Self {
            axis: core::array::from_fn(|k| unit(j[k].wire_axis())),
            anchor: core::array::from_fn(|k| j[k].anchor),
            reference: c.sole_reference,
            hip: [j[2].anchor[0], j[1].anchor[1], j[2].anchor[2]],
        }
    }
}

impl Chain {
    /// The hip centre after the hip yaw joint turns by `yaw` (finite; NaN propagates).
    #[inline(always)]
    pub fn hip_after_yaw(&self, yaw: f64) -> [f64; 3] {
        let a = &self.anchor[0];
        let arm = core::array::from_fn(|i| self.hip[i] - a[i]);
        let turned = apply(&rotation(&self.axis[0], yaw), &arm);
        core::array::from_fn(|i| a[i] + turned[i])
    }
}

type Mat3 = [[f64; 3]; 3];

/// `a · b` for row-major 3×3 matrices.
#[inline(always)]
fn mul(a: &Mat3, b: &Mat3) -> Mat3 {
    core::array::from_fn(|i| {
        core::array::from_fn(|j| a[i][0] * b[0][j] + a[i][1] * b[1][j] + a[i][2] * b[2][j])
    })
}

#[inline(always)]
fn apply(r: &Mat3, v: &[f64; 3]) -> [f64; 3] {
    core::array::from_fn(|i| r[i][0] * v[0] + r[i][1] * v[1] + r[i][2] * v[2])
}

/// Rotation by `angle` about unit `a` (Rodrigues).
#[inline(always)]
fn rotation(a: &[f64; 3], angle: f64) -> Mat3 {
    let (s, c) = angle.sin_cos();
    let v = 1.0 - c;
    let [x, y, z] = *a;
    [
        [c + x * x * v, x * y * v - z * s, x * z * v + y * s],
        [y * x * v + z * s, c + y * y * v, y * z * v - x * s],
        [z * x * v - y * s, z * y * v + x * s, c + z * z * v],
    ]
}

/// The chain's pose at `q`: foot rotation and reference point, and each joint's world axis and
/// anchor (the Jacobian's ingredients).
pub(crate) struct Pass {
    pub rotation: Mat3,
    pub sole: [f64; 3],
    pub axis: [[f64; 3]; 6],
    pub anchor: [[f64; 3]; 6],
}

/// Forward kinematics of a chain (any angles).
#[inline]
pub(crate) fn forward(c: &Chain, q: &[f64; 6]) -> Pass {
    let mut r: Mat3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    let mut t = [0.0; 3];
    let mut axis = [[0.0; 3]; 6];
    let mut anchor = [[0.0; 3]; 6];
    for k in 0..6 {
        // The joint's axis and anchor where the joints above have carried them.
        axis[k] = apply(&r, &c.axis[k]);
        let rc = apply(&r, &c.anchor[k]);
        anchor[k] = core::array::from_fn(|i| rc[i] + t[i]);
        // T ← T · E_k: R ← R·R_k, t ← t + R·c − R·R_k·c.
        r = mul(&r, &rotation(&c.axis[k], q[k]));
        let rrc = apply(&r, &c.anchor[k]);
        t = core::array::from_fn(|i| t[i] + rc[i] - rrc[i]);
    }
    let p = apply(&r, &c.reference);
    Pass {
        rotation: r,
        sole: core::array::from_fn(|i| p[i] + t[i]),
        axis,
        anchor,
    }
}

/// Residual of `pass` against the target (position, rotation as the axis-angle vector that would
/// turn the foot onto the target for small errors).
#[inline(always)]
fn residual(pass: &Pass, position: &[f64; 3], target: &Mat3) -> Vector6<f64> {
    let col = |m: &Mat3, j: usize| [m[0][j], m[1][j], m[2][j]];
    let mut e_r = [0.0; 3];
    for j in 0..3 {
        let x = cross(&col(&pass.rotation, j), &col(target, j));
        for i in 0..3 {
            e_r[i] += 0.5 * x[i];
        }
    }
    Vector6::new(
        position[0] - pass.sole[0],
        position[1] - pass.sole[1],
        position[2] - pass.sole[2],
        e_r[0],
        e_r[1],
        e_r[2],
    )
}

/// Damped Newton refinement of `q` towards the foot pose (`position`, `target` rotation). Returns
/// the angles and the final residual's largest component; angles stay finite (a step that would
/// not be is not taken).
pub(crate) fn refine(c: &Chain, position: &[f64; 3], target: &Mat3, q: &mut [f64; 6]) -> f64 {
    let mut pass = forward(c, q);
    let mut e = residual(&pass, position, target);
    for _ in 0..MAX_STEPS {
        let size = e.amax();
        if size.is_nan() || size <= CONVERGED {
            break;
        }
        let mut jac = Matrix6::<f64>::zeros();
        let screws = Screws::from(&pass);
        for k in 0..6 {
            let (v, w) = screws.column(k, &pass.sole);
            for i in 0..3 {
                jac[(i, k)] = v[i];
                jac[(i + 3, k)] = w[i];
            }
        }
        let jt = jac.transpose();
        let damping = 1e-12 + 1e-3 * e.norm_squared();
        let normal = jt * jac + Matrix6::identity() * damping;
        let Some(chol) = normal.cholesky() else {
            break;
        };
        let step = chol.solve(&(jt * e));
        let next: [f64; 6] = core::array::from_fn(|k| q[k] + step[k].clamp(-MAX_STEP, MAX_STEP));
        if !next.iter().all(|x| x.is_finite()) {
            break;
        }
        *q = next;
        pass = forward(c, q);
        e = residual(&pass, position, target);
    }
    e.amax()
}
