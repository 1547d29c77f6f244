//! The general leg chain of an imported robot: per leg, six revolute joints given by the axis and
//! a point on it (the anchor) in the pelvis frame at q = 0, and the sole under the ankle.
//!
//! The built-in robot needs none of this: its axes are exactly z, x, y, y, y, x and meet where
//! [`crate::ik`]'s closed form assumes. A robot imported from its own MJCF (`dmpwalk robot
//! import`, issue 18) has axes of either sign, small offsets between the hip joints and a pitch
//! axis a fraction of a millimetre off the roll axis. Its robot file carries the chain
//! (`[chain.left]`, `[chain.right]`); [`check_chain`] says whether the controller's kinematics
//! can work with it (each axis near its role's axis, the pitch axes parallel, the offsets that
//! the closed form assumes to be zero small, the legs mirrored) and names the joint or offset that
//! breaks an assumption.
//!
//! Signs. The wire keeps the project's convention for every robot (positive pitch about +y,
//! roll about +x, yaw about +z, knee flexion positive). A model joint whose axis points the other
//! way has `sign = −1`: wire angle = sign × model angle, so its rotation is about
//! `sign × axis` ([`ChainJoint::wire_axis`]), which lies near the role's canonical axis.

use crate::leg::{Leg, PerLeg};
use crate::robot::leg_joint;

/// The canonical axis of each leg joint (hip yaw z, hip roll x, hip pitch y, knee y, ankle
/// pitch y, ankle roll x).
pub const CANONICAL_AXES: [[f64; 3]; 6] = [
    [0.0, 0.0, 1.0],
    [1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
    [1.0, 0.0, 0.0],
];

/// The role of each leg joint, for messages.
pub const ROLES: [&str; 6] = [
    "hip yaw",
    "hip roll",
    "hip pitch",
    "knee",
    "ankle pitch",
    "ankle roll",
];

/// Largest angle between a joint's axis and its role's axis (rad, about 5.7°): beyond it the
/// closed-form seed of the numeric IK is too far off.
pub const AXIS_TOL: f64 = 0.1;
/// Largest angle between the knee or ankle pitch axis and the hip pitch axis (rad, about 2.9°).
pub const PARALLEL_TOL: f64 = 0.05;
/// Largest offset where the closed form assumes axes meet, as a fraction of the leg length (hip
/// pitch anchor to sole reference, vertically).
pub const MAX_OFFSET_FRACTION: f64 = 0.1;
/// Largest difference between a left anchor and the mirror image of the right one (m).
pub const MIRROR_TOL: f64 = 0.005;
/// Largest angle between a left axis and the mirror image of the right one (rad).
pub const MIRROR_ANGLE_TOL: f64 = 0.05;
/// How far a unit axis may be from length 1 as written.
pub const UNIT_TOL: f64 = 1e-6;

/// One revolute joint of a leg chain, in the pelvis frame at q = 0.
#[derive(Debug, Clone, PartialEq)]
pub struct ChainJoint {
    /// The model's joint name.
    pub name: String,
    /// Unit axis with the model's sign.
    pub axis: [f64; 3],
    /// A point on the axis (m).
    pub anchor: [f64; 3],
    /// +1 or −1: wire angle = sign × model angle.
    pub sign: f64,
}

impl ChainJoint {
    /// The axis the wire angle turns about (`sign × axis`), near the role's canonical axis.
    pub fn wire_axis(&self) -> [f64; 3] {
        self.axis.map(|a| self.sign * a)
    }
}

/// One leg's chain: the six joints in leg order and the sole.
#[derive(Debug, Clone, PartialEq)]
pub struct LegChain {
    /// Hip yaw … ankle roll.
    pub joints: [ChainJoint; 6],
    /// The model's sole geoms.
    pub sole_geoms: Vec<String>,
    /// The point of the sole's bottom plane directly below the ankle-roll anchor (m): the foot
    /// reference point the IK places.
    pub sole_reference: [f64; 3],
    /// The sole's centre on its bottom plane (m).
    pub sole_centre: [f64; 3],
    /// The sole's extent along x (m).
    pub sole_length: f64,
    /// The sole's extent along y (m).
    pub sole_width: f64,
}

/// An offset the closed-form kinematics assumes to be zero, measured on an imported chain.
#[derive(Debug, Clone, PartialEq)]
pub struct Offset {
    /// The leg.
    pub leg: Leg,
    /// What is measured (`"hip yaw (l_hip_yaw) to hip roll (l_hip_roll) axis distance"`).
    pub what: String,
    /// Its size (m).
    pub size: f64,
}

/// What [`check_chain`] measured: every offset, for the importer to print.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ChainReport {
    /// The offsets, both legs.
    pub offsets: Vec<Offset>,
    /// The largest offset allowed (m).
    pub max_offset: f64,
}

/// Why a chain does not fit the controller's leg kinematics. Each names the leg and the joint
/// (role and model name) or the offset.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ChainError {
    /// An axis or point that is not finite, or an axis that is not of unit length.
    #[error("{leg} leg, {role} joint \"{name}\": {what}")]
    Malformed {
        /// The leg.
        leg: Leg,
        /// The joint's role.
        role: &'static str,
        /// The model's joint name.
        name: String,
        /// What is wrong.
        what: String,
    },
    /// An axis too far from its role's axis.
    #[error(
        "{leg} leg, {role} joint \"{name}\": axis {axis:?} is {angle_deg:.2}° from ±{expected}; \
         allowed: at most {tol_deg:.2}° (the leg order is hip yaw, hip roll, hip pitch, knee, \
         ankle pitch, ankle roll)"
    )]
    AxisOff {
        /// The leg.
        leg: Leg,
        /// The joint's role.
        role: &'static str,
        /// The model's joint name.
        name: String,
        /// The axis as given.
        axis: [f64; 3],
        /// `"z"`, `"x"` or `"y"`.
        expected: &'static str,
        /// The angle to the nearer of ±expected (degrees).
        angle_deg: f64,
        /// The tolerance (degrees).
        tol_deg: f64,
    },
    /// A `sign` that is not ±1 or disagrees with the axis.
    #[error(
        "{leg} leg, {role} joint \"{name}\": sign = {sign} but its axis points {expected} \
         (sign must be +1 if the axis is along +{dir}, −1 if along −{dir})"
    )]
    Sign {
        /// The leg.
        leg: Leg,
        /// The joint's role.
        role: &'static str,
        /// The model's joint name.
        name: String,
        /// The sign as given.
        sign: f64,
        /// `"along +y"` …
        expected: String,
        /// `"y"` …
        dir: &'static str,
    },
    /// Knee or ankle pitch not parallel to hip pitch.
    #[error(
        "{leg} leg, {role} joint \"{name}\" is {angle_deg:.2}° from parallel to the hip pitch \
         joint \"{hip}\"; allowed: at most {tol_deg:.2}°"
    )]
    NotParallel {
        /// The leg.
        leg: Leg,
        /// The joint's role.
        role: &'static str,
        /// The model's joint name.
        name: String,
        /// The hip pitch joint's name.
        hip: String,
        /// The angle (degrees).
        angle_deg: f64,
        /// The tolerance (degrees).
        tol_deg: f64,
    },
    /// An offset where the closed form assumes axes meet, too large for its numeric refinement.
    #[error(
        "{leg} leg: {what} is {size:.6} m; allowed: at most {max:.6} m ({fraction} of the leg \
         length)"
    )]
    Offset {
        /// The leg.
        leg: Leg,
        /// What is measured.
        what: String,
        /// Its size (m).
        size: f64,
        /// The largest allowed (m).
        max: f64,
        /// `MAX_OFFSET_FRACTION`.
        fraction: f64,
    },
    /// A leg whose links do not hang down in order (knee below hip, ankle below knee, sole below
    /// ankle) at q = 0.
    #[error("{leg} leg: {what}")]
    Shape {
        /// The leg.
        leg: Leg,
        /// What is wrong.
        what: String,
    },
    /// The legs are not mirror images within tolerance.
    #[error(
        "the legs are not mirrored: {role} joints \"{left}\" and \"{right}\": {what} differs by \
         {size:.6} (allowed: {tol})"
    )]
    NotMirrored {
        /// The joint's role (or `"sole reference"`).
        role: &'static str,
        /// The left name.
        left: String,
        /// The right name.
        right: String,
        /// `"anchor (m)"` or `"axis (rad)"`.
        what: &'static str,
        /// The difference.
        size: f64,
        /// The tolerance.
        tol: f64,
    },
}

pub(crate) fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(crate) fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub(crate) fn sub(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

pub(crate) fn norm(a: &[f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

/// Angle between the lines along unit `a` and unit `b` (rad, in [0, π/2]).
fn line_angle(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    norm(&cross(a, b)).atan2(dot(a, b).abs())
}

/// Shortest distance between the line through `p` along unit `a` and the line through `q` along
/// unit `b`.
pub fn line_distance(p: &[f64; 3], a: &[f64; 3], q: &[f64; 3], b: &[f64; 3]) -> f64 {
    let d = sub(q, p);
    let n = cross(a, b);
    let s = norm(&n);
    if s < 1e-9 {
        norm(&cross(&d, a))
    } else {
        dot(&d, &n).abs() / s
    }
}

const AXIS_LETTER: [&str; 6] = ["z", "x", "y", "y", "y", "x"];

/// The mirror image of an axis direction under y → −y, as a line direction.
fn mirror(v: &[f64; 3]) -> [f64; 3] {
    [v[0], -v[1], v[2]]
}

/// Checks both legs' chains against the assumptions of [`crate::ik`] and returns the measured
/// offsets. See the module doc for what is checked.
pub fn check_chain(legs: &PerLeg<LegChain>) -> Result<ChainReport, ChainError> {
    let mut report = ChainReport::default();
    for (leg, chain) in legs.iter() {
        check_leg(leg, chain, &mut report)?;
    }
    // Mirrored legs: anchors and axis lines reflected in the xz plane.
    for k in 0..6 {
        let (l, r) = (&legs.left.joints[k], &legs.right.joints[k]);
        let d = norm(&sub(&l.anchor, &mirror(&r.anchor)));
        // The anchor is any point on the axis: compare the axis lines' distance at the anchor.
        let line = norm(&cross(&sub(&l.anchor, &mirror(&r.anchor)), &l.axis));
        if line.min(d) > MIRROR_TOL {
            return Err(ChainError::NotMirrored {
                role: ROLES[k],
                left: l.name.clone(),
                right: r.name.clone(),
                what: "anchor (m)",
                size: line.min(d),
                tol: MIRROR_TOL,
            });
        }
        let angle = line_angle(&l.axis, &mirror(&r.axis));
        if angle > MIRROR_ANGLE_TOL {
            return Err(ChainError::NotMirrored {
                role: ROLES[k],
                left: l.name.clone(),
                right: r.name.clone(),
                what: "axis (rad)",
                size: angle,
                tol: MIRROR_ANGLE_TOL,
            });
        }
    }
    let d = norm(&sub(
        &legs.left.sole_reference,
        &mirror(&legs.right.sole_reference),
    ));
    if d > MIRROR_TOL {
        return Err(ChainError::NotMirrored {
            role: "sole reference",
            left: legs.left.sole_geoms.join(","),
            right: legs.right.sole_geoms.join(","),
            what: "anchor (m)",
            size: d,
            tol: MIRROR_TOL,
        });
    }
    Ok(report)
}

fn check_leg(leg: Leg, chain: &LegChain, report: &mut ChainReport) -> Result<(), ChainError> {
    let j = &chain.joints;
    for (k, joint) in j.iter().enumerate() {
        let malformed = |what: String| ChainError::Malformed {
            leg,
            role: ROLES[k],
            name: joint.name.clone(),
            what,
        };
        if !joint
            .axis
            .iter()
            .chain(&joint.anchor)
            .all(|x| x.is_finite())
        {
            return Err(malformed(format!(
                "axis {:?} or anchor {:?} is not finite",
                joint.axis, joint.anchor
            )));
        }
        let n = norm(&joint.axis);
        if (n - 1.0).abs() > UNIT_TOL {
            return Err(malformed(format!(
                "axis {:?} has length {n}; allowed: 1 ± {UNIT_TOL}",
                joint.axis
            )));
        }
        let canonical = &CANONICAL_AXES[k];
        let angle = line_angle(&joint.axis, canonical);
        if angle > AXIS_TOL {
            return Err(ChainError::AxisOff {
                leg,
                role: ROLES[k],
                name: joint.name.clone(),
                axis: joint.axis,
                expected: AXIS_LETTER[k],
                angle_deg: angle.to_degrees(),
                tol_deg: AXIS_TOL.to_degrees(),
            });
        }
        let along = dot(&joint.axis, canonical);
        let expected = if along < 0.0 { -1.0 } else { 1.0 };
        if joint.sign != expected {
            return Err(ChainError::Sign {
                leg,
                role: ROLES[k],
                name: joint.name.clone(),
                sign: joint.sign,
                expected: format!(
                    "along {}{}",
                    if along < 0.0 { '-' } else { '+' },
                    AXIS_LETTER[k]
                ),
                dir: AXIS_LETTER[k],
            });
        }
    }
    let hp = leg_joint::HIP_PITCH;
    for k in [leg_joint::KNEE, leg_joint::ANKLE_PITCH] {
        let angle = line_angle(&j[k].axis, &j[hp].axis);
        if angle > PARALLEL_TOL {
            return Err(ChainError::NotParallel {
                leg,
                role: ROLES[k],
                name: j[k].name.clone(),
                hip: j[hp].name.clone(),
                angle_deg: angle.to_degrees(),
                tol_deg: PARALLEL_TOL.to_degrees(),
            });
        }
    }
    if !chain
        .sole_reference
        .iter()
        .chain(&chain.sole_centre)
        .all(|x| x.is_finite())
    {
        return Err(ChainError::Shape {
            leg,
            what: "the sole reference or centre is not finite".into(),
        });
    }
    let z = |k: usize| j[k].anchor[2];
    let (hip_z, knee_z, ankle_z) = (z(hp), z(leg_joint::KNEE), z(leg_joint::ANKLE_ROLL));
    let sole_z = chain.sole_reference[2];
    for (upper, lower, what) in [
        (
            hip_z,
            knee_z,
            "the knee anchor must lie below the hip pitch anchor",
        ),
        (
            knee_z,
            z(leg_joint::ANKLE_PITCH),
            "the ankle pitch anchor must lie below the knee anchor",
        ),
        (
            ankle_z,
            sole_z,
            "the sole reference must lie below the ankle roll anchor",
        ),
    ] {
        if lower >= upper {
            return Err(ChainError::Shape {
                leg,
                what: format!("{what} at q = 0 (z {lower} vs {upper})"),
            });
        }
    }
    let max = MAX_OFFSET_FRACTION * (hip_z - sole_z);
    report.max_offset = max;
    let name = |k: usize| format!("{} ({})", ROLES[k], j[k].name);
    let axis_pair = |a: usize, b: usize| {
        (
            format!("{} to {} axis distance", name(a), name(b)),
            line_distance(&j[a].anchor, &j[a].axis, &j[b].anchor, &j[b].axis),
        )
    };
    // The leg line at q = 0: knee axis and ankle centre straight below the hip centre (x, y).
    let hip_point = j[hp].anchor;
    let xz = |k: usize| {
        let d = sub(&j[k].anchor, &hip_point);
        d[0].abs()
    };
    let roll_y = |k: usize| (j[k].anchor[1] - j[leg_joint::HIP_ROLL].anchor[1]).abs();
    let offsets = [
        axis_pair(leg_joint::HIP_YAW, leg_joint::HIP_ROLL),
        axis_pair(leg_joint::HIP_ROLL, leg_joint::HIP_PITCH),
        axis_pair(leg_joint::HIP_YAW, leg_joint::HIP_PITCH),
        axis_pair(leg_joint::ANKLE_PITCH, leg_joint::ANKLE_ROLL),
        (
            format!(
                "{} x offset from the hip pitch anchor",
                name(leg_joint::KNEE)
            ),
            xz(leg_joint::KNEE),
        ),
        (
            format!(
                "{} x offset from the hip pitch anchor",
                name(leg_joint::ANKLE_PITCH)
            ),
            xz(leg_joint::ANKLE_PITCH),
        ),
        (
            format!(
                "{} y offset from the hip roll axis",
                name(leg_joint::ANKLE_ROLL)
            ),
            roll_y(leg_joint::ANKLE_ROLL),
        ),
        (
            "sole reference horizontal offset from the ankle roll anchor".to_string(),
            {
                let d = sub(&chain.sole_reference, &j[leg_joint::ANKLE_ROLL].anchor);
                (d[0] * d[0] + d[1] * d[1]).sqrt()
            },
        ),
    ];
    for (what, size) in offsets {
        if size > max || size.is_nan() {
            return Err(ChainError::Offset {
                leg,
                what,
                size,
                max,
                fraction: MAX_OFFSET_FRACTION,
            });
        }
        report.offsets.push(Offset { leg, what, size });
    }
    Ok(())
}

/// Leg-geometry best fit of a chain, in the closed form's terms ([`crate::robot::Geometry`]'s
/// leg fields), averaged over both legs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegFit {
    /// Mean |y| of the hip roll anchors.
    pub hip_offset_y: f64,
    /// Hip pitch anchor to knee anchor, in the xz plane.
    pub thigh_length: f64,
    /// Knee anchor to ankle pitch anchor, in the xz plane.
    pub shank_length: f64,
    /// Ankle roll anchor height above the sole reference.
    pub ankle_height: f64,
}

/// The closed form's leg geometry that best matches the chains.
pub fn fit(legs: &PerLeg<LegChain>) -> LegFit {
    let xz = |a: &[f64; 3], b: &[f64; 3]| {
        let d = sub(a, b);
        (d[0] * d[0] + d[2] * d[2]).sqrt()
    };
    let mean = |f: &dyn Fn(&LegChain) -> f64| 0.5 * (f(&legs.left) + f(&legs.right));
    LegFit {
        hip_offset_y: mean(&|c| c.joints[leg_joint::HIP_ROLL].anchor[1].abs()),
        thigh_length: mean(&|c| {
            xz(
                &c.joints[leg_joint::HIP_PITCH].anchor,
                &c.joints[leg_joint::KNEE].anchor,
            )
        }),
        shank_length: mean(&|c| {
            xz(
                &c.joints[leg_joint::KNEE].anchor,
                &c.joints[leg_joint::ANKLE_PITCH].anchor,
            )
        }),
        ankle_height: mean(&|c| c.joints[leg_joint::ANKLE_ROLL].anchor[2] - c.sole_reference[2]),
    }
}
