//! Closed-form leg kinematics of the biped (Kajita's 6-DoF leg, `IK_leg.m`, in this model's
//! conventions).
//!
//! Each leg is hip yaw (z), hip roll (x), hip pitch (y) intersecting at the hip centre, knee (y),
//! ankle pitch (y) and ankle roll (x) intersecting at the ankle centre; at q = 0 the leg hangs
//! straight down, positive pitch swings the limb below the joint backwards and positive roll
//! swings it towards +y (see `configs/robot.toml`). Positions are in the pelvis frame (origin
//! midway between the hip centres, x forward, y left, z up); the left hip centre is at
//! (0, +hip_offset_y, 0), the right at (0, −hip_offset_y, 0). The foot reference point is the sole
//! point directly below the ankle centre, which is `ankle_height` above it.
//!
//! [`LegKinematics::ik`] places that point at a target with the sole flat and the foot turned by
//! a yaw about z. Because the foot is flat, the hip yaw equals the foot yaw, the hip roll is minus
//! the ankle roll and the hip pitch is minus knee plus ankle pitch; only the leg triangle and the
//! ankle angles need solving. Targets the leg cannot reach are clamped to a reachable pose and
//! flagged ([`IkFlags`]); the result is always finite and within the joint limits, and no input
//! makes it panic. Every call is a few dozen floating-point operations on stack arrays: no
//! allocation, no locks.
//!
//! ```
//! use dmpwalk_core::ik::{FootTarget, LegKinematics};
//! use dmpwalk_core::leg::Leg;
//! use dmpwalk_core::robot::RobotModel;
//! let text = include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/robot.toml"));
//! let robot = RobotModel::from_toml_str(text, "configs/robot.toml").unwrap();
//! let legs = LegKinematics::new(&robot);
//! let sol = legs.ik(Leg::Left, &FootTarget::flat([0.05, 0.09, -0.56]));
//! assert!(sol.flags.is_empty());
//! let pose = legs.fk(Leg::Left, &sol.q);
//! assert!((pose.sole[0] - 0.05).abs() < 1e-9);
//! ```

use core::f64::consts::TAU;
use core::ops::{BitOr, BitOrAssign};

use ipc_schema::{JOINT_COUNT, LEG_JOINTS};

use crate::chain;
use crate::leg::{Leg, PerLeg};
use crate::robot::{leg_joint, RobotModel};

mod numeric;
use numeric::Chain;

/// What the IK had to do to return a reachable pose. A plain `u16` underneath ([`IkFlags::bits`])
/// for telemetry: the low byte holds the condition bits, bit `8 + k` says leg joint `k` (hip yaw
/// = 0 … ankle roll = 5) was clamped at one of its limits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct IkFlags(u16);

impl IkFlags {
    /// Target reached exactly, foot flat with the asked yaw.
    pub const NONE: IkFlags = IkFlags(0);
    /// The ankle target was farther from the hip than the straightest knee allows; the leg points
    /// at it at full reach.
    pub const OUT_OF_REACH: IkFlags = IkFlags(1 << 0);
    /// The ankle target was closer to the hip than the most bent knee allows; the leg points at
    /// it (straight down if it is at the hip) at minimum reach.
    pub const TOO_CLOSE: IkFlags = IkFlags(1 << 1);
    /// At least one joint was clamped at a limit; which ones is in [`IkFlags::clamped_joints`].
    pub const JOINT_LIMIT: IkFlags = IkFlags(1 << 2);
    /// A target coordinate, the yaw (or, for velocities, a velocity or dt) was NaN or infinite;
    /// the fallback pose was returned.
    pub const NON_FINITE_INPUT: IkFlags = IkFlags(1 << 3);

    const JOINT_SHIFT: u32 = 8;

    /// The raw bits, for telemetry.
    pub const fn bits(self) -> u16 {
        self.0
    }

    /// Flags from raw bits (as read back from telemetry).
    pub const fn from_bits(bits: u16) -> Self {
        IkFlags(bits)
    }

    /// No flag set: the target was reached exactly.
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Every bit of `other` is set in `self`.
    pub const fn contains(self, other: IkFlags) -> bool {
        self.0 & other.0 == other.0
    }

    /// Bit `k` set: leg joint `k` (0 = hip yaw … 5 = ankle roll) was clamped at a limit.
    pub const fn clamped_joints(self) -> u8 {
        (self.0 >> Self::JOINT_SHIFT) as u8
    }

    /// Leg joint `k` was clamped at a limit.
    pub const fn joint_clamped(self, k: usize) -> bool {
        k < LEG_JOINTS && self.clamped_joints() & (1 << k) != 0
    }

    /// JOINT_LIMIT plus the bits of the leg joints in `mask` (bit k = leg joint k).
    const fn joints(mask: u8) -> IkFlags {
        if mask == 0 {
            IkFlags(0)
        } else {
            IkFlags(Self::JOINT_LIMIT.0 | (mask as u16) << Self::JOINT_SHIFT)
        }
    }
}

impl BitOr for IkFlags {
    type Output = IkFlags;
    fn bitor(self, rhs: IkFlags) -> IkFlags {
        IkFlags(self.0 | rhs.0)
    }
}

impl BitOrAssign for IkFlags {
    fn bitor_assign(&mut self, rhs: IkFlags) {
        self.0 |= rhs.0;
    }
}

/// Where one foot should be: the foot reference point (sole point below the ankle centre) in the
/// pelvis frame, and the foot's yaw about z; the sole is kept flat (parallel to the pelvis xy
/// plane).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FootTarget {
    /// Foot reference point in the pelvis frame (m).
    pub position: [f64; 3],
    /// Foot yaw about the pelvis z axis (rad); 0 = aligned with the pelvis frame.
    pub yaw: f64,
}

impl FootTarget {
    /// A flat foot aligned with the pelvis frame at `position`.
    pub const fn flat(position: [f64; 3]) -> Self {
        Self { position, yaw: 0.0 }
    }
}

/// The rate of change of a [`FootTarget`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FootVelocity {
    /// Velocity of the foot reference point in the pelvis frame (m/s).
    pub linear: [f64; 3],
    /// Rate of the foot yaw (rad/s).
    pub yaw_rate: f64,
}

/// One leg's joint angles (leg order: hip yaw, hip roll, hip pitch, knee, ankle pitch, ankle roll)
/// and what the IK had to do to get them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegSolution {
    /// Joint angles (rad), always finite and within the joint limits.
    pub q: [f64; LEG_JOINTS],
    /// Clamping and input conditions.
    pub flags: IkFlags,
}

/// A foot's pose from forward kinematics, in the pelvis frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootPose {
    /// The foot reference point (sole point below the ankle centre).
    pub sole: [f64; 3],
    /// The ankle centre.
    pub ankle: [f64; 3],
    /// The knee axis' point on the leg's line.
    pub knee: [f64; 3],
    /// The foot's orientation, row-major: column j is the foot's j-th axis in the pelvis frame
    /// (identity when the foot is flat and aligned).
    pub rotation: [[f64; 3]; 3],
}

/// A foot's motion relative to the pelvis, in the pelvis frame (the leg's own motion: the
/// pelvis' turn is not in it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FootRates {
    /// Velocity of the foot reference point ([`FootPose::sole`]) (m/s).
    pub velocity: [f64; 3],
    /// The foot's angular velocity (rad/s).
    pub angular: [f64; 3],
}

impl FootPose {
    /// Yaw of the foot's x axis about the pelvis z axis (rad).
    pub fn yaw(&self) -> f64 {
        self.rotation[1][0].atan2(self.rotation[0][0])
    }

    /// Angle between the sole's normal and the pelvis z axis (rad): 0 for a flat foot.
    pub fn tilt(&self) -> f64 {
        let r = &self.rotation;
        let horizontal = (r[0][2] * r[0][2] + r[1][2] * r[1][2]).sqrt();
        horizontal.atan2(r[2][2])
    }
}

/// Precomputed per-leg data: geometry from the [`RobotModel`], joint limits, reach and the
/// fallback pose. Build once at start-up; every method takes `&self`.
#[derive(Debug, Clone, PartialEq)]
pub struct LegKinematics {
    thigh: f64,
    shank: f64,
    ankle_height: f64,
    hip_offset_y: f64,
    /// `thigh² + shank²`.
    sum_sq: f64,
    /// `1 / (2·thigh·shank)`.
    inv_2ab: f64,
    reach_min: f64,
    reach_max: f64,
    /// Per leg, per leg joint: `[lo, hi]`.
    limits: PerLeg<[[f64; 2]; LEG_JOINTS]>,
    /// Per leg: the ankle-roll interval that keeps both rolls in range with a flat foot.
    roll: PerLeg<Interval>,
    /// Per leg: the straight-ish pose returned for non-finite input.
    safe: PerLeg<[f64; LEG_JOINTS]>,
    /// An imported robot's general chains; `None` for the built-in robot, whose legs are exactly
    /// the closed form's.
    chain: Option<PerLeg<Chain>>,
}

/// Which leg joints bind at each end of a coupled interval.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Interval {
    lo: f64,
    hi: f64,
    lo_mask: u8,
    hi_mask: u8,
}

/// Targets farther than this from the hip (m) are far beyond any leg: their vector is normalised
/// before it is squared, so that no intermediate overflows.
const HUGE: f64 = 1e100;

/// `x` limited to `[lo, hi]` (`lo ≤ hi`); NaN becomes `lo`. Unlike `f64::clamp` it never panics.
#[inline(always)]
fn limit(x: f64, lo: f64, hi: f64) -> f64 {
    x.max(lo).min(hi)
}

/// A leg's joint bit.
const fn bit(k: usize) -> u8 {
    1 << k
}

/// `x` limited to `[iv.lo, iv.hi]` and the mask of the joints whose limit bound it.
#[inline(always)]
fn limit_interval(x: f64, iv: &Interval) -> (f64, u8) {
    if x < iv.lo {
        (iv.lo, iv.lo_mask)
    } else if x > iv.hi {
        (iv.hi, iv.hi_mask)
    } else if x.is_nan() {
        (iv.lo, iv.lo_mask)
    } else {
        (x, 0)
    }
}

/// The intersection of `[a_lo, a_hi]` (joint `a`) and `[b_lo, b_hi]` (joint `b`), with the
/// binding joints' masks; `None` if empty.
fn intersect(a: [f64; 2], a_bit: u8, b: [f64; 2], b_bit: u8) -> Option<Interval> {
    let (lo, lo_mask) = match a[0].partial_cmp(&b[0]) {
        Some(core::cmp::Ordering::Greater) => (a[0], a_bit),
        Some(core::cmp::Ordering::Less) => (b[0], b_bit),
        _ => (a[0], a_bit | b_bit),
    };
    let (hi, hi_mask) = match a[1].partial_cmp(&b[1]) {
        Some(core::cmp::Ordering::Less) => (a[1], a_bit),
        Some(core::cmp::Ordering::Greater) => (b[1], b_bit),
        _ => (a[1], a_bit | b_bit),
    };
    (lo <= hi).then_some(Interval {
        lo,
        hi,
        lo_mask,
        hi_mask,
    })
}

impl LegKinematics {
    /// Geometry and limits from a validated model.
    pub fn new(model: &RobotModel) -> Self {
        let g = &model.geometry;
        let (a, b) = (g.thigh_length, g.shank_length);
        let sum_sq = a * a + b * b;
        let limits = PerLeg::from_fn(|leg| model.leg_limits(leg));
        // The knee range bounds the hip–ankle distance (the model guarantees it lies in [0, π]);
        // the legs share one reach, the tighter of the two.
        let knee_lo = limits.left[leg_joint::KNEE][0].max(limits.right[leg_joint::KNEE][0]);
        let knee_hi = limits.left[leg_joint::KNEE][1].min(limits.right[leg_joint::KNEE][1]);
        let reach = |knee: f64| (sum_sq + 2.0 * a * b * knee.cos()).max(0.0).sqrt();
        let roll = limits.map(|l| {
            let hip = l[leg_joint::HIP_ROLL];
            // Flat foot: ankle roll = −hip roll, so the ankle roll must also lie in −(hip range).
            intersect(
                l[leg_joint::ANKLE_ROLL],
                bit(leg_joint::ANKLE_ROLL),
                [-hip[1], -hip[0]],
                bit(leg_joint::HIP_ROLL),
            )
            .unwrap_or(Interval {
                // No flat-foot roll exists; clamp the ankle alone (the hip is clamped after).
                lo: l[leg_joint::ANKLE_ROLL][0],
                hi: l[leg_joint::ANKLE_ROLL][1],
                lo_mask: bit(leg_joint::ANKLE_ROLL) | bit(leg_joint::HIP_ROLL),
                hi_mask: bit(leg_joint::ANKLE_ROLL) | bit(leg_joint::HIP_ROLL),
            })
        });
        let mut kin = Self {
            thigh: a,
            shank: b,
            ankle_height: g.ankle_height,
            hip_offset_y: g.hip_offset_y,
            sum_sq,
            inv_2ab: 0.5 / (a * b),
            reach_min: reach(knee_hi),
            reach_max: reach(knee_lo),
            limits,
            roll,
            safe: PerLeg::splat([0.0; LEG_JOINTS]),
            chain: model.chain.as_ref().map(|c| PerLeg {
                left: Chain::new(&c.left),
                right: Chain::new(&c.right),
            }),
        };
        // The fallback: the foot flat straight below the hip, knee slightly bent.
        let depth = limit(0.98 * kin.reach_max, kin.reach_min, kin.reach_max);
        for side in Leg::BOTH {
            let hip = kin.hip(side);
            let target = FootTarget::flat([hip[0], hip[1], hip[2] - depth - kin.ankle_height]);
            kin.safe[side] = kin.solve(side, &target, &[0.0; LEG_JOINTS]).q;
        }
        kin
    }

    /// The hip centre of a leg in the pelvis frame (for an imported chain: x and z of the hip
    /// pitch anchor, y of the hip roll anchor).
    pub fn hip(&self, side: Leg) -> [f64; 3] {
        match &self.chain {
            None => self.ideal_hip(side),
            Some(c) => c[side].hip,
        }
    }

    /// The closed form's hip centre.
    fn ideal_hip(&self, side: Leg) -> [f64; 3] {
        [0.0, side.sign() * self.hip_offset_y, 0.0]
    }

    /// Whether the legs are an imported robot's general chains (IK refined numerically).
    pub fn is_general_chain(&self) -> bool {
        self.chain.is_some()
    }

    /// The smallest and largest hip-centre-to-ankle-centre distance the knee range allows (m).
    pub fn reach(&self) -> (f64, f64) {
        (self.reach_min, self.reach_max)
    }

    /// A leg's joint limits `[lo, hi]` in leg order.
    pub fn limits(&self, side: Leg) -> &[[f64; 2]; LEG_JOINTS] {
        &self.limits[side]
    }

    /// The pose returned for non-finite input when no usable fallback is given: foot flat below
    /// the hip, knee slightly bent.
    pub fn safe_pose(&self, side: Leg) -> [f64; LEG_JOINTS] {
        self.safe[side]
    }

    /// Joint angles that put the foot reference point at `target.position`, the sole flat and the
    /// foot at `target.yaw`. Non-finite input gives [`LegKinematics::safe_pose`].
    ///
    /// Unreachable targets are clamped, in this order, and flagged:
    /// - the yaw is wrapped into (−π, π] and clamped to the hip-yaw range (the position is still
    ///   reached; JOINT_LIMIT, hip yaw);
    /// - a hip→ankle vector longer than the straightest knee allows is shortened to full reach,
    ///   one shorter than the most bent knee allows is lengthened to minimum reach, keeping its
    ///   direction (OUT_OF_REACH / TOO_CLOSE; the knee is then at its limit but not flagged
    ///   JOINT_LIMIT);
    /// - a lean beyond what both rolls allow with a flat foot swings the leg sideways about the
    ///   hip to the limit, and a lean beyond what both pitches allow at this knee angle swings it
    ///   fore or aft to the limit; the hip–ankle distance and the flat sole are kept (JOINT_LIMIT,
    ///   with the binding joints). Only if the model's limits admit no flat foot at all is the
    ///   sole left tilted.
    #[inline]
    pub fn ik(&self, side: Leg, target: &FootTarget) -> LegSolution {
        self.solve(side, target, &self.safe[side])
    }

    /// As [`LegKinematics::ik`], but non-finite input returns `fallback` (typically the last
    /// command), limited to the joint ranges; a fallback that is itself not finite gives the safe
    /// pose.
    #[inline]
    pub fn ik_or(
        &self,
        side: Leg,
        target: &FootTarget,
        fallback: &[f64; LEG_JOINTS],
    ) -> LegSolution {
        self.solve(side, target, fallback)
    }

    /// Both legs into a wire-order joint array. `q` holds the previous command on entry: a leg
    /// whose target is not finite keeps it (see [`LegKinematics::ik_or`]).
    pub fn ik_both(
        &self,
        targets: &PerLeg<FootTarget>,
        q: &mut [f64; JOINT_COUNT],
    ) -> PerLeg<IkFlags> {
        let mut flags = PerLeg::splat(IkFlags::NONE);
        for side in Leg::BOTH {
            let o = side.joint_offset();
            let mut last = [0.0; LEG_JOINTS];
            last.copy_from_slice(&q[o..o + LEG_JOINTS]);
            let sol = self.solve(side, &targets[side], &last);
            q[o..o + LEG_JOINTS].copy_from_slice(&sol.q);
            flags[side] = sol.flags;
        }
        flags
    }

    /// Joint velocities that move the foot at `velocity` from `target`: the central difference
    /// of the IK over `dt`, `(ik(target + velocity·dt/2) − ik(target − velocity·dt/2)) / dt`.
    ///
    /// Differencing the IK, rather than inverting the Jacobian, keeps the result consistent with
    /// the clamping (a joint held at a limit gets no velocity) and bounded near the straight-knee
    /// singularity (by the joint range over `dt`); its error is O(dt²). Use the control period
    /// for `dt`. Non-finite input or a `dt` that is not positive gives zero velocities, flagged
    /// NON_FINITE_INPUT; the flags are those of both IK calls.
    pub fn joint_velocities(
        &self,
        side: Leg,
        target: &FootTarget,
        velocity: &FootVelocity,
        dt: f64,
    ) -> ([f64; LEG_JOINTS], IkFlags) {
        let v = velocity.linear;
        let half = 0.5 * dt;
        let step = |s: f64| FootTarget {
            position: [
                target.position[0] + s * v[0],
                target.position[1] + s * v[1],
                target.position[2] + s * v[2],
            ],
            yaw: target.yaw + s * velocity.yaw_rate,
        };
        let (ahead, behind) = (step(half), step(-half));
        let finite = |t: &FootTarget| t.position.iter().all(|x| x.is_finite()) && t.yaw.is_finite();
        if !(dt > 0.0 && dt.is_finite() && finite(&ahead) && finite(&behind)) {
            return ([0.0; LEG_JOINTS], IkFlags::NON_FINITE_INPUT);
        }
        let a = self.ik(side, &ahead);
        let b = self.ik(side, &behind);
        let inv_dt = 1.0 / dt;
        let qd = core::array::from_fn(|k| (a.q[k] - b.q[k]) * inv_dt);
        (qd, a.flags | b.flags)
    }

    #[inline(always)]
    fn solve(&self, side: Leg, target: &FootTarget, fallback: &[f64; LEG_JOINTS]) -> LegSolution {
        match &self.chain {
            None => self.closed_form(side, target, fallback),
            Some(c) => self.refined(side, &c[side], target, fallback),
        }
    }

    /// A general chain's IK: the closed form for the nearest ideal leg (about the chain's hip
    /// centre) as the seed, then Newton steps on the real chain ([`numeric`]). A target the seed
    /// had to clamp is replaced by the ideal leg's clamped pose, so the refinement aims at a
    /// reachable pose; the result is limited to the joint ranges (flagged) and always finite.
    fn refined(
        &self,
        side: Leg,
        chain: &Chain,
        target: &FootTarget,
        fallback: &[f64; LEG_JOINTS],
    ) -> LegSolution {
        // The hip centre where the hip yaw carries it (the yaw as the closed form will take it):
        // with that shift the seed is exact for a chain whose only offset is the yaw axis'.
        let yaw = target.yaw - TAU * (target.yaw / TAU).round();
        let [yaw_lo, yaw_hi] = self.limits[side][leg_joint::HIP_YAW];
        let hip = chain.hip_after_yaw(limit(yaw, yaw_lo, yaw_hi));
        let ideal = self.ideal_hip(side);
        let shift: [f64; 3] = core::array::from_fn(|i| ideal[i] - hip[i]);
        let seed_target = FootTarget {
            position: core::array::from_fn(|i| target.position[i] + shift[i]),
            yaw: target.yaw,
        };
        let seed = self.closed_form(side, &seed_target, fallback);
        if seed.flags.contains(IkFlags::NON_FINITE_INPUT) {
            return seed;
        }
        let (position, rotation) = if seed.flags.is_empty() {
            let (s, c) = target.yaw.sin_cos();
            (
                target.position,
                [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
            )
        } else {
            let pose = self.fk_ideal(side, &seed.q).0;
            (
                core::array::from_fn(|i| pose.sole[i] - shift[i]),
                pose.rotation,
            )
        };
        let mut q = seed.q;
        numeric::refine(chain, &position, &rotation, &mut q);
        let lim = &self.limits[side];
        let mut clamped = 0u8;
        for k in 0..LEG_JOINTS {
            let x = limit(q[k], lim[k][0], lim[k][1]);
            if x != q[k] {
                clamped |= bit(k);
            }
            q[k] = x;
        }
        LegSolution {
            q,
            flags: seed.flags | IkFlags::joints(clamped),
        }
    }

    /// The closed form (the built-in robot's whole IK; a general chain's seed).
    fn closed_form(
        &self,
        side: Leg,
        target: &FootTarget,
        fallback: &[f64; LEG_JOINTS],
    ) -> LegSolution {
        let lim = &self.limits[side];
        let [px, py, pz] = target.position;
        if !(px.is_finite() && py.is_finite() && pz.is_finite() && target.yaw.is_finite()) {
            return LegSolution {
                q: self.usable_fallback(side, fallback),
                flags: IkFlags::NON_FINITE_INPUT,
            };
        }
        let mut flags = IkFlags::NONE;
        let mut clamped = 0u8;

        // Hip yaw: with a flat foot it is the foot's yaw.
        let yaw = target.yaw - TAU * (target.yaw / TAU).round();
        let [yaw_lo, yaw_hi] = lim[leg_joint::HIP_YAW];
        let q0 = limit(yaw, yaw_lo, yaw_hi);
        if q0 != yaw {
            clamped |= bit(leg_joint::HIP_YAW);
        }
        let (s0, c0) = q0.sin_cos();

        // r: ankle centre → hip centre, in the (yawed, flat) foot frame.
        let mut d = [
            -px,
            side.sign() * self.hip_offset_y - py,
            -pz - self.ankle_height,
        ];
        let big = d[0].abs().max(d[1].abs()).max(d[2].abs());
        if big > HUGE {
            let s = 1.0 / big;
            d = [d[0] * s, d[1] * s, d[2] * s];
        }
        let mut r = [c0 * d[0] + s0 * d[1], -s0 * d[0] + c0 * d[1], d[2]];
        let len = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
        let c = if big > HUGE || len > self.reach_max {
            flags |= IkFlags::OUT_OF_REACH;
            let s = self.reach_max / len;
            r = [r[0] * s, r[1] * s, r[2] * s];
            self.reach_max
        } else if len < self.reach_min {
            flags |= IkFlags::TOO_CLOSE;
            if len > 1e-12 {
                let s = self.reach_min / len;
                r = [r[0] * s, r[1] * s, r[2] * s];
            } else {
                r = [0.0, 0.0, self.reach_min];
            }
            self.reach_min
        } else {
            len
        };

        // Knee from the leg triangle (the flexed branch, q3 ≥ 0).
        let [knee_lo, knee_hi] = lim[leg_joint::KNEE];
        let k = limit((c * c - self.sum_sq) * self.inv_2ab, -1.0, 1.0);
        let q3 = limit(k.acos(), knee_lo, knee_hi);
        let s3 = ((1.0 - k) * (1.0 + k)).sqrt();

        // Ankle roll: the lean of r towards +y, taken in (−π/2, π/2); w = Rx(q5)·r lies in the
        // foot's xz plane with w_z of r_z's sign.
        let sign_z = if r[2] < 0.0 { -1.0 } else { 1.0 };
        let (q5, roll_mask) = limit_interval((sign_z * r[1]).atan2(r[2].abs()), &self.roll[side]);
        clamped |= roll_mask;
        let wx = r[0];
        let wz = sign_z * (r[1] * r[1] + r[2] * r[2]).sqrt();

        // Ankle pitch: the angle from w to the thigh-plus-shank vector v (in the shank frame),
        // which the ankle pitch must rotate.
        let vx = -self.thigh * s3;
        let vz = self.thigh * k + self.shank;
        let q4_free = (vx * wz - vz * wx).atan2(vx * wx + vz * wz);
        let [ap_lo, ap_hi] = lim[leg_joint::ANKLE_PITCH];
        let [hp_lo, hp_hi] = lim[leg_joint::HIP_PITCH];
        let pitch = intersect(
            [ap_lo, ap_hi],
            bit(leg_joint::ANKLE_PITCH),
            [-q3 - hp_hi, -q3 - hp_lo],
            bit(leg_joint::HIP_PITCH),
        );
        let q4 = match pitch {
            Some(iv) => {
                let (q4, mask) = limit_interval(q4_free, &iv);
                clamped |= mask;
                q4
            }
            None => {
                clamped |= bit(leg_joint::ANKLE_PITCH) | bit(leg_joint::HIP_PITCH);
                limit(q4_free, ap_lo, ap_hi)
            }
        };

        // Flat foot: the hip undoes the knee and ankle. The final limits only trim rounding
        // (or, with limits that admit no flat foot, tilt the sole; flagged above).
        let [hr_lo, hr_hi] = lim[leg_joint::HIP_ROLL];
        let q = [
            q0,
            limit(-q5, hr_lo, hr_hi),
            limit(-(q3 + q4), hp_lo, hp_hi),
            q3,
            q4,
            q5,
        ];
        LegSolution {
            q,
            flags: flags | IkFlags::joints(clamped),
        }
    }

    /// `fallback` within the limits if finite, else the safe pose.
    fn usable_fallback(&self, side: Leg, fallback: &[f64; LEG_JOINTS]) -> [f64; LEG_JOINTS] {
        if fallback.iter().all(|x| x.is_finite()) {
            let lim = &self.limits[side];
            core::array::from_fn(|k| limit(fallback[k], lim[k][0], lim[k][1]))
        } else {
            self.safe[side]
        }
    }

    /// Forward kinematics: the foot's pose in the pelvis frame from a leg's joint angles (any
    /// angles; limits are not applied). For a general chain, `knee` is the knee anchor and
    /// `ankle` the ankle roll anchor, where the joints above carry them.
    pub fn fk(&self, side: Leg, q: &[f64; LEG_JOINTS]) -> FootPose {
        match &self.chain {
            None => self.fk_ideal(side, q).0,
            Some(c) => Self::pose_of(&numeric::forward(&c[side], q)),
        }
    }

    /// Forward kinematics with the foot's motion relative to the pelvis from the joint rates
    /// `qd` (rad/s): the pose of [`fk`](Self::fk) (the same numbers) and the foot's twist, from
    /// the joints' axes and anchors at `q` (one pass, no difference quotient).
    pub fn fk_rates(
        &self,
        side: Leg,
        q: &[f64; LEG_JOINTS],
        qd: &[f64; LEG_JOINTS],
    ) -> (FootPose, FootRates) {
        let (pose, screws) = match &self.chain {
            None => self.fk_ideal(side, q),
            Some(c) => {
                let pass = numeric::forward(&c[side], q);
                (Self::pose_of(&pass), Screws::from(&pass))
            }
        };
        let rates = screws.twist(&pose.sole, qd);
        (pose, rates)
    }

    fn pose_of(pass: &numeric::Pass) -> FootPose {
        FootPose {
            sole: pass.sole,
            ankle: pass.anchor[leg_joint::ANKLE_ROLL],
            knee: pass.anchor[leg_joint::KNEE],
            rotation: pass.rotation,
        }
    }

    /// The closed form's forward kinematics (the ideal leg), with its joints' screws.
    #[inline(always)]
    fn fk_ideal(&self, side: Leg, q: &[f64; LEG_JOINTS]) -> (FootPose, Screws) {
        let (s0, c0) = q[0].sin_cos();
        let (s1, c1) = q[1].sin_cos();
        let (s2, c2) = q[2].sin_cos();
        let (s3, c3) = q[3].sin_cos();
        let (s34, c34) = (q[3] + q[4]).sin_cos();
        let (s5, c5) = q[5].sin_cos();
        // Thigh: Rz(q0)·Rx(q1)·Ry(q2), by columns.
        let t0 = [c0 * c2 - s0 * s1 * s2, s0 * c2 + c0 * s1 * s2, -c1 * s2];
        let t1 = [-s0 * c1, c0 * c1, s1];
        let t2 = [c0 * s2 + s0 * s1 * c2, s0 * s2 - c0 * s1 * c2, c1 * c2];
        let hip = self.ideal_hip(side);
        let knee: [f64; 3] = core::array::from_fn(|i| hip[i] - self.thigh * t2[i]);
        // Shank z axis: (thigh · Ry(q3)) column 2.
        let ankle: [f64; 3] =
            core::array::from_fn(|i| knee[i] - self.shank * (s3 * t0[i] + c3 * t2[i]));
        // Foot: thigh · Ry(q3 + q4) · Rx(q5).
        let p0: [f64; 3] = core::array::from_fn(|i| c34 * t0[i] - s34 * t2[i]);
        let p2: [f64; 3] = core::array::from_fn(|i| s34 * t0[i] + c34 * t2[i]);
        let f1: [f64; 3] = core::array::from_fn(|i| c5 * t1[i] + s5 * p2[i]);
        let f2: [f64; 3] = core::array::from_fn(|i| -s5 * t1[i] + c5 * p2[i]);
        let sole = core::array::from_fn(|i| ankle[i] - self.ankle_height * f2[i]);
        // The hip's three axes meet at the hip centre; the knee and the ankle pitch turn about
        // the thigh's y axis (the pitch joints stay parallel), the ankle roll about the foot's x.
        let screws = Screws {
            axis: [[0.0, 0.0, 1.0], [c0, s0, 0.0], t1, t1, t1, p0],
            anchor: [hip, hip, hip, knee, ankle, ankle],
        };
        let pose = FootPose {
            sole,
            ankle,
            knee,
            rotation: core::array::from_fn(|i| [p0[i], f1[i], f2[i]]),
        };
        (pose, screws)
    }
}

/// A leg's joints at one pose, in the pelvis frame: each joint's unit axis (turning the wire's
/// positive way) and a point on it.
struct Screws {
    axis: [[f64; 3]; LEG_JOINTS],
    anchor: [[f64; 3]; LEG_JOINTS],
}

impl From<&numeric::Pass> for Screws {
    fn from(pass: &numeric::Pass) -> Self {
        Self {
            axis: pass.axis,
            anchor: pass.anchor,
        }
    }
}

impl Screws {
    /// Joint `k`'s column of the Jacobian of a point `p` carried by the leg: the point's
    /// velocity a_k × (p − c_k) and the angular velocity a_k per unit rate of the joint (the
    /// IK's Newton steps on general chains and the feedback's rates share it).
    #[inline(always)]
    fn column(&self, k: usize, p: &[f64; 3]) -> ([f64; 3], [f64; 3]) {
        let lever = chain::sub(p, &self.anchor[k]);
        (chain::cross(&self.axis[k], &lever), self.axis[k])
    }

    /// The twist of a point `p` carried by the leg at joint rates `qd`: its velocity
    /// Σ q̇_k a_k × (p − c_k) and the foot's angular velocity Σ q̇_k a_k.
    #[inline(always)]
    fn twist(&self, p: &[f64; 3], qd: &[f64; LEG_JOINTS]) -> FootRates {
        let mut velocity = [0.0; 3];
        let mut angular = [0.0; 3];
        for k in 0..LEG_JOINTS {
            let (v, w) = self.column(k, p);
            for i in 0..3 {
                velocity[i] += v[i] * qd[k];
                angular[i] += w[i] * qd[k];
            }
        }
        FootRates { velocity, angular }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::import::testing::Rng;

    const TOL: f64 = 1e-9;

    fn legs() -> LegKinematics {
        let text = include_str!("../../../configs/robot.toml");
        LegKinematics::new(&RobotModel::from_toml_str(text, "configs/robot.toml").unwrap())
    }

    fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
    }

    fn assert_within_limits(kin: &LegKinematics, side: Leg, q: &[f64; 6]) {
        for (k, (x, [lo, hi])) in q.iter().zip(kin.limits(side)).enumerate() {
            assert!(
                x.is_finite() && lo <= x && x <= hi,
                "{side:?} joint {k}: {x} not in [{lo}, {hi}]"
            );
        }
    }

    /// The rotation of a flat foot at `yaw`, within TOL.
    fn assert_flat(pose: &FootPose, yaw: f64) {
        let (s, c) = yaw.sin_cos();
        let expected = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
        let flat = pose
            .rotation
            .iter()
            .flatten()
            .zip(expected.iter().flatten())
            .all(|(a, b)| (a - b).abs() < TOL);
        assert!(
            flat,
            "rotation {:?} is not flat at yaw {yaw}",
            pose.rotation
        );
    }

    /// `fk_rates` against a central difference of `fk` (step h: error O(h²)).
    pub(super) fn assert_rates_match_fk(kin: &LegKinematics, rng: &mut Rng, poses: usize) {
        const H: f64 = 1e-6;
        for side in Leg::BOTH {
            for _ in 0..poses {
                let q: [f64; LEG_JOINTS] = core::array::from_fn(|_| rng.in_range(-0.8, 0.8));
                let qd: [f64; LEG_JOINTS] = core::array::from_fn(|_| rng.in_range(-6.0, 6.0));
                let (pose, rates) = kin.fk_rates(side, &q, &qd);
                assert_eq!(pose, kin.fk(side, &q), "the pose is fk's, bit for bit");
                let ahead = kin.fk(side, &core::array::from_fn(|k| q[k] + 0.5 * H * qd[k]));
                let behind = kin.fk(side, &core::array::from_fn(|k| q[k] - 0.5 * H * qd[k]));
                for i in 0..3 {
                    let v = (ahead.sole[i] - behind.sole[i]) / H;
                    assert!((rates.velocity[i] - v).abs() < 1e-6, "{side:?} {q:?} {i}");
                }
                // Angular velocity: the skew part of Ṙ·Rᵀ.
                let r = &pose.rotation;
                let rd: [[f64; 3]; 3] = core::array::from_fn(|i| {
                    core::array::from_fn(|j| (ahead.rotation[i][j] - behind.rotation[i][j]) / H)
                });
                let w = |a: usize, b: usize| (0..3).map(|k| rd[a][k] * r[b][k]).sum::<f64>();
                let omega = [w(2, 1), w(0, 2), w(1, 0)];
                for i in 0..3 {
                    assert!(
                        (rates.angular[i] - omega[i]).abs() < 1e-6,
                        "{side:?} {q:?} {i}"
                    );
                }
            }
        }
    }

    #[test]
    fn fk_rates_are_the_derivative_of_fk() {
        assert_rates_match_fk(&legs(), &mut Rng(5), 500);
    }

    #[test]
    fn zero_pose_hangs_straight_down() {
        let kin = legs();
        for side in Leg::BOTH {
            let pose = kin.fk(side, &[0.0; 6]);
            let y = side.sign() * 0.09;
            assert!(dist(&pose.sole, &[0.0, y, -0.67]) < 1e-15);
            assert!(dist(&pose.ankle, &[0.0, y, -0.60]) < 1e-15);
            assert!(dist(&pose.knee, &[0.0, y, -0.30]) < 1e-15);
            assert_flat(&pose, 0.0);
        }
    }

    #[test]
    fn fk_follows_the_sign_conventions() {
        let kin = legs();
        let a = 0.3;
        // Positive hip pitch swings the leg backwards, positive hip roll towards +y.
        let back = kin.fk(Leg::Left, &[0.0, 0.0, a, 0.0, 0.0, 0.0]);
        assert!((back.ankle[0] + 0.6 * a.sin()).abs() < 1e-15);
        let out = kin.fk(Leg::Left, &[0.0, a, 0.0, 0.0, 0.0, 0.0]);
        assert!((out.ankle[1] - (0.09 + 0.6 * a.sin())).abs() < 1e-15);
        // Positive knee swings the shank backwards.
        let knee = kin.fk(Leg::Right, &[0.0, 0.0, 0.0, a, 0.0, 0.0]);
        assert!((knee.ankle[0] + 0.3 * a.sin()).abs() < 1e-15);
        // Hip yaw turns the foot about z; a bent knee then moves the ankle sideways.
        let yawed = kin.fk(Leg::Left, &[0.5, 0.0, -a, 2.0 * a, -a, 0.0]);
        assert!((yawed.yaw() - 0.5).abs() < 1e-15 && yawed.tilt() < 1e-15);
        // Positive ankle pitch swings the foot (below the joint) backwards: the toes go down.
        let toes = kin.fk(Leg::Left, &[0.0, 0.0, 0.0, 0.0, a, 0.0]);
        assert!(toes.rotation[2][0] < 0.0 && (toes.tilt() - a).abs() < 1e-15);
    }

    #[test]
    fn ik_inverts_fk_over_the_flat_foot_workspace() {
        // Sample joint space on the flat-foot manifold (knee, ankle pitch, ankle roll, yaw free;
        // the hip follows), keep the poses within every limit, and solve for their soles.
        let kin = legs();
        let mut rng = Rng(1);
        let mut checked = 0;
        for side in Leg::BOTH {
            let lim = *kin.limits(side);
            for n in 0..40_000 {
                let yaw = if n % 2 == 0 {
                    0.0
                } else {
                    rng.in_range(lim[0][0], lim[0][1])
                };
                let q3 = rng.in_range(lim[3][0], lim[3][1]);
                let q4 = rng.in_range(lim[4][0], lim[4][1]);
                let q5 = rng.in_range(lim[5][0], lim[5][1]);
                let q = [yaw, -q5, -(q3 + q4), q3, q4, q5];
                if q.iter().zip(&lim).any(|(x, [lo, hi])| x < lo || x > hi) {
                    continue;
                }
                let pose = kin.fk(side, &q);
                let sol = kin.ik(
                    side,
                    &FootTarget {
                        position: pose.sole,
                        yaw,
                    },
                );
                // Poses right at the knee limits may be flagged by rounding; all others not.
                let interior = q3 > lim[3][0] + 1e-6 && q3 < lim[3][1] - 1e-6;
                if interior {
                    assert!(sol.flags.is_empty(), "{side:?} {q:?}: {:?}", sol.flags);
                }
                assert_within_limits(&kin, side, &sol.q);
                let back = kin.fk(side, &sol.q);
                assert!(
                    dist(&back.sole, &pose.sole) < TOL,
                    "{side:?} {q:?} -> {:?}",
                    sol.q
                );
                assert_flat(&back, yaw);
                for k in 0..6 {
                    assert!(
                        (sol.q[k] - q[k]).abs() < 1e-6,
                        "{side:?} {q:?} -> {:?}",
                        sol.q
                    );
                }
                checked += 1;
            }
        }
        assert!(checked > 20_000, "only {checked} poses inside the limits");
    }

    #[test]
    fn fk_of_ik_is_the_target_on_a_dense_grid() {
        // A grid over a box around each foot's working volume, at several yaws. Every target the
        // IK reports reached must be reached within TOL; flagged ones must be consistent.
        let kin = legs();
        let (reach_min, reach_max) = kin.reach();
        let mut reached = 0;
        let mut total = 0;
        for side in Leg::BOTH {
            let hip = kin.hip(side);
            for yaw in [0.0, 0.25, -0.5] {
                for ix in 0..=30 {
                    for iy in 0..=20 {
                        for iz in 0..=28 {
                            let p = [
                                -0.3 + 0.025 * ix as f64,
                                hip[1] - 0.25 + 0.025 * iy as f64,
                                -0.70 + 0.0125 * iz as f64,
                            ];
                            let sol = kin.ik(side, &FootTarget { position: p, yaw });
                            total += 1;
                            assert_within_limits(&kin, side, &sol.q);
                            let pose = kin.fk(side, &sol.q);
                            assert_flat(&pose, yaw);
                            let ankle_target = [p[0], p[1], p[2] + 0.07];
                            let c = dist(&pose.ankle, &hip);
                            if sol.flags.is_empty() {
                                reached += 1;
                                assert!(dist(&pose.sole, &p) < TOL, "{side:?} {p:?} yaw {yaw}");
                            } else if sol.flags.contains(IkFlags::OUT_OF_REACH) {
                                assert!((c - reach_max).abs() < TOL);
                                assert!(dist(&ankle_target, &hip) > reach_max - TOL);
                            } else if sol.flags.contains(IkFlags::TOO_CLOSE) {
                                assert!((c - reach_min).abs() < TOL);
                                assert!(dist(&ankle_target, &hip) < reach_min + TOL);
                            } else {
                                // Only joint limits: the leg keeps its length and swings.
                                assert!(sol.flags.contains(IkFlags::JOINT_LIMIT));
                                assert!((c - dist(&ankle_target, &hip)).abs() < TOL);
                                assert!(sol.flags.clamped_joints() != 0);
                            }
                        }
                    }
                }
            }
        }
        // The flat-foot workspace is a small part of the box: the ankle pitch's −0.9 limit
        // keeps a bent leg's foot close behind the hip.
        assert!(
            reached > 10_000,
            "only {reached} of {total} grid targets reached"
        );
        eprintln!("{reached} of {total} grid targets reached");
    }

    #[test]
    fn both_legs_mirror() {
        let kin = legs();
        let mut q = [0.0; JOINT_COUNT];
        let targets = PerLeg {
            left: FootTarget::flat([0.1, 0.12, -0.55]),
            right: FootTarget::flat([0.1, -0.12, -0.55]),
        };
        let flags = kin.ik_both(&targets, &mut q);
        assert_eq!(flags, PerLeg::splat(IkFlags::NONE));
        for k in 0..6 {
            let mirrored = if matches!(k, 0 | 1 | 5) {
                -q[6 + k]
            } else {
                q[6 + k]
            };
            assert!((q[k] - mirrored).abs() < 1e-12, "joint {k}: {q:?}");
        }
        for side in Leg::BOTH {
            let o = side.joint_offset();
            let leg: [f64; 6] = q[o..o + 6].try_into().unwrap();
            assert!(dist(&kin.fk(side, &leg).sole, &targets[side].position) < TOL);
        }
    }

    #[test]
    fn too_far_points_the_leg_at_the_target_at_full_reach() {
        let kin = legs();
        let (_, reach_max) = kin.reach();
        for side in Leg::BOTH {
            let hip = kin.hip(side);
            for dir in [
                [0.0, 0.0, -1.0],
                [0.3, 0.0, -1.0],
                [-0.3, 0.1 * side.sign(), -1.0],
            ] {
                let n = (dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]).sqrt();
                let u = [dir[0] / n, dir[1] / n, dir[2] / n];
                for scale in [1.0 + 1e-9, 1.01, 2.0, 1e3, 1e200, f64::MAX] {
                    let dist_ankle = reach_max * scale;
                    let p = [
                        hip[0] + u[0] * dist_ankle,
                        hip[1] + u[1] * dist_ankle,
                        hip[2] + u[2] * dist_ankle - 0.07,
                    ];
                    let sol = kin.ik(side, &FootTarget::flat(p));
                    assert_eq!(sol.flags, IkFlags::OUT_OF_REACH, "{side:?} {u:?} ×{scale}");
                    assert_within_limits(&kin, side, &sol.q);
                    let pose = kin.fk(side, &sol.q);
                    let expected = [
                        hip[0] + u[0] * reach_max,
                        hip[1] + u[1] * reach_max,
                        hip[2] + u[2] * reach_max,
                    ];
                    assert!(
                        dist(&pose.ankle, &expected) < TOL,
                        "{side:?} {u:?} ×{scale}"
                    );
                    assert_flat(&pose, 0.0);
                }
            }
        }
    }

    #[test]
    fn too_close_points_the_leg_at_the_target_at_minimum_reach() {
        let kin = legs();
        let (reach_min, _) = kin.reach();
        assert!((reach_min - 0.3 * (2.0 + 2.0 * 2.3f64.cos()).sqrt()).abs() < 1e-15);
        // With the knee at its 2.3 rad limit, a flat foot needs the ankle pitch in
        // [−0.9, −0.5]; at −0.7 the ankle lies 0.45 rad ahead of the hip's vertical.
        let u = [0.45f64.sin(), 0.0, -0.45f64.cos()];
        for side in Leg::BOTH {
            let hip = kin.hip(side);
            for frac in [0.999, 0.5, 1e-3] {
                let p = [
                    hip[0] + u[0] * frac * reach_min,
                    hip[1],
                    hip[2] + u[2] * frac * reach_min - 0.07,
                ];
                let sol = kin.ik(side, &FootTarget::flat(p));
                assert_eq!(sol.flags, IkFlags::TOO_CLOSE, "{side:?} ×{frac}");
                assert_within_limits(&kin, side, &sol.q);
                assert!((sol.q[3] - 2.3).abs() < 1e-12);
                assert!((sol.q[4] + 0.7).abs() < 1e-9, "{:?}", sol.q);
                let pose = kin.fk(side, &sol.q);
                let expected = [hip[0] + u[0] * reach_min, hip[1], hip[2] + u[2] * reach_min];
                assert!(dist(&pose.ankle, &expected) < TOL);
                assert_flat(&pose, 0.0);
            }
            // At the hip itself the leg points straight down; the most bent knee then needs
            // more ankle pitch than −0.9, so the leg also swings to that limit.
            let sol = kin.ik(side, &FootTarget::flat([hip[0], hip[1], hip[2] - 0.07]));
            assert!(sol
                .flags
                .contains(IkFlags::TOO_CLOSE | IkFlags::JOINT_LIMIT));
            assert!(sol.flags.joint_clamped(leg_joint::ANKLE_PITCH));
            assert_within_limits(&kin, side, &sol.q);
            assert!((dist(&kin.fk(side, &sol.q).ankle, &hip) - reach_min).abs() < TOL);
            // Above the hip (the foot frame's r_z < 0) stays finite and within limits.
            let sol = kin.ik(side, &FootTarget::flat([0.05, hip[1], 0.1]));
            assert!(sol.flags.contains(IkFlags::TOO_CLOSE));
            assert_within_limits(&kin, side, &sol.q);
        }
    }

    #[test]
    fn beyond_a_roll_limit_the_leg_swings_to_the_limit() {
        let kin = legs();
        for side in Leg::BOTH {
            let hip = kin.hip(side);
            // Far out sideways: the ankle roll (±0.35) binds before the hip roll.
            let p = [0.0, hip[1] + side.sign() * 0.3, -0.4 - 0.07];
            let sol = kin.ik(side, &FootTarget::flat(p));
            assert_eq!(sol.flags.bits() & 0xff, IkFlags::JOINT_LIMIT.bits());
            assert!(sol.flags.joint_clamped(leg_joint::ANKLE_ROLL));
            assert_within_limits(&kin, side, &sol.q);
            assert!((sol.q[5].abs() - 0.35).abs() < 1e-15);
            let pose = kin.fk(side, &sol.q);
            assert_flat(&pose, 0.0);
            assert!((dist(&pose.ankle, &hip) - 0.5).abs() < TOL);
            // The ankle stays on the target's side and height drops along the arc.
            assert!(side.sign() * (pose.ankle[1] - hip[1]) > 0.0);
            assert!(((pose.ankle[1] - hip[1]).abs() - 0.5 * 0.35f64.sin()).abs() < TOL);
        }
    }

    #[test]
    fn beyond_a_pitch_limit_the_leg_swings_to_the_limit() {
        let kin = legs();
        // Far forward and high with a bent knee: hip pitch −1.8 or ankle pitch −0.9 binds.
        let hip = kin.hip(Leg::Left);
        let p = [0.45, hip[1], -0.05 - 0.07];
        let sol = kin.ik(Leg::Left, &FootTarget::flat(p));
        assert!(sol.flags.contains(IkFlags::JOINT_LIMIT), "{:?}", sol.flags);
        let m = sol.flags.clamped_joints();
        assert!(m & (bit(leg_joint::ANKLE_PITCH) | bit(leg_joint::HIP_PITCH)) != 0);
        assert_within_limits(&kin, Leg::Left, &sol.q);
        let pose = kin.fk(Leg::Left, &sol.q);
        assert_flat(&pose, 0.0);
        assert!((dist(&pose.ankle, &hip) - dist(&[p[0], p[1], p[2] + 0.07], &hip)).abs() < TOL);
    }

    #[test]
    fn yaw_beyond_the_hip_range_is_clamped_and_the_position_kept() {
        let kin = legs();
        let p = [0.05, 0.09, -0.55];
        for (yaw, expected) in [
            (0.9, 0.5),
            (-2.0, -0.5),
            (TAU + 0.2, 0.2),
            (1e300, f64::NAN),
        ] {
            let sol = kin.ik(Leg::Left, &FootTarget { position: p, yaw });
            assert_within_limits(&kin, Leg::Left, &sol.q);
            let pose = kin.fk(Leg::Left, &sol.q);
            assert!(dist(&pose.sole, &p) < TOL, "yaw {yaw}");
            assert!(pose.tilt() < TOL);
            if expected.is_finite() {
                assert!(
                    (sol.q[0] - expected).abs() < 1e-12,
                    "yaw {yaw}: {:?}",
                    sol.q
                );
                assert_eq!(
                    sol.flags.is_empty(),
                    expected == 0.2,
                    "yaw {yaw}: {:?}",
                    sol.flags
                );
            }
            if !sol.flags.is_empty() {
                assert_eq!(sol.flags.bits(), IkFlags::JOINT_LIMIT.bits() | 1 << 8);
            }
        }
    }

    #[test]
    fn non_finite_input_gives_the_fallback() {
        let kin = legs();
        let good = [0.0, 0.09, -0.56];
        for side in Leg::BOTH {
            let safe = kin.safe_pose(side);
            assert_within_limits(&kin, side, &safe);
            let pose = kin.fk(side, &safe);
            assert_flat(&pose, 0.0);
            assert!(pose.ankle[0].abs() < TOL && (pose.ankle[1] - kin.hip(side)[1]).abs() < TOL);
            assert!(
                safe[3] > 0.05,
                "the safe pose keeps the knee bent: {safe:?}"
            );
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                for i in 0..4 {
                    let mut t = FootTarget::flat(good);
                    if i < 3 {
                        t.position[i] = bad;
                    } else {
                        t.yaw = bad;
                    }
                    let sol = kin.ik(side, &t);
                    assert_eq!(sol.flags, IkFlags::NON_FINITE_INPUT);
                    assert_eq!(sol.q, safe);
                    let last = [0.1, 0.0, -0.4, 0.8, -0.4, 0.0];
                    assert_eq!(kin.ik_or(side, &t, &last).q, last);
                    let wild = [9.0, -9.0, 9.0, -9.0, 9.0, f64::MIN];
                    assert_within_limits(&kin, side, &kin.ik_or(side, &t, &wild).q);
                    assert_eq!(kin.ik_or(side, &t, &[f64::NAN; 6]).q, safe);
                }
            }
        }
        // ik_both keeps the previous command of a leg with a bad target.
        let mut q = [0.0; JOINT_COUNT];
        q[..6].copy_from_slice(&[0.1, 0.0, -0.4, 0.8, -0.4, 0.0]);
        let flags = kin.ik_both(
            &PerLeg {
                left: FootTarget::flat([f64::NAN; 3]),
                right: FootTarget::flat([0.0, -0.09, -0.56]),
            },
            &mut q,
        );
        assert_eq!(
            flags,
            PerLeg {
                left: IkFlags::NON_FINITE_INPUT,
                right: IkFlags::NONE
            }
        );
        assert_eq!(q[..6], [0.1, 0.0, -0.4, 0.8, -0.4, 0.0]);
    }

    #[test]
    fn no_input_gives_nan_or_out_of_limits() {
        let kin = legs();
        let specials = [
            0.0,
            -0.0,
            1e-300,
            -1e-300,
            5e-324,
            1e-12,
            0.07,
            -0.07,
            0.09,
            -0.09,
            0.6,
            -0.6,
            0.67,
            -0.67,
            1.0,
            -1.0,
            1e10,
            -1e10,
            1e100,
            1e101,
            -1e200,
            f64::MAX,
            f64::MIN,
            f64::MIN_POSITIVE,
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
        ];
        for side in Leg::BOTH {
            for &x in &specials {
                for &y in &specials {
                    for &z in &specials {
                        for yaw in [0.0, 1.0, f64::MAX] {
                            let sol = kin.ik(
                                side,
                                &FootTarget {
                                    position: [x, y, z],
                                    yaw,
                                },
                            );
                            assert_within_limits(&kin, side, &sol.q);
                        }
                    }
                }
            }
            let mut rng = Rng(7);
            for _ in 0..100_000 {
                let p = [
                    rng.in_range(-1.5, 1.5),
                    rng.in_range(-1.5, 1.5),
                    rng.in_range(-1.5, 1.5),
                ];
                let sol = kin.ik(
                    side,
                    &FootTarget {
                        position: p,
                        yaw: rng.in_range(-4.0, 4.0),
                    },
                );
                assert_within_limits(&kin, side, &sol.q);
                assert!(kin.fk(side, &sol.q).sole.iter().all(|v| v.is_finite()));
            }
        }
    }

    #[test]
    fn joint_velocities_move_the_foot_at_the_asked_velocity() {
        let kin = legs();
        let dt = 1e-3;
        let mut rng = Rng(3);
        let mut checked = 0;
        for side in Leg::BOTH {
            let hip = kin.hip(side);
            for _ in 0..200 {
                let target = FootTarget {
                    position: [
                        rng.in_range(-0.08, 0.15),
                        hip[1] + rng.in_range(-0.05, 0.05),
                        rng.in_range(-0.62, -0.52),
                    ],
                    yaw: rng.in_range(-0.3, 0.3),
                };
                let vel = FootVelocity {
                    linear: [
                        rng.in_range(-1.0, 1.0),
                        rng.in_range(-0.3, 0.3),
                        rng.in_range(-0.5, 0.5),
                    ],
                    yaw_rate: rng.in_range(-1.0, 1.0),
                };
                let (qd, flags) = kin.joint_velocities(side, &target, &vel, dt);
                if !flags.is_empty() {
                    // At the edge of the flat-foot workspace (the ankle pitch's −0.9 limit).
                    continue;
                }
                checked += 1;
                // Move the joints along qd for a short h and compare with the foot's motion.
                let q = kin.ik(side, &target).q;
                let h = 1e-6;
                let qa: [f64; 6] = core::array::from_fn(|k| q[k] + h * qd[k]);
                let qb: [f64; 6] = core::array::from_fn(|k| q[k] - h * qd[k]);
                let (pa, pb) = (kin.fk(side, &qa), kin.fk(side, &qb));
                for i in 0..3 {
                    let v = (pa.sole[i] - pb.sole[i]) / (2.0 * h);
                    assert!(
                        (v - vel.linear[i]).abs() < 1e-3,
                        "axis {i}: {v} vs {:?}",
                        vel.linear
                    );
                }
                let yaw_rate = (pa.yaw() - pb.yaw()) / (2.0 * h);
                assert!((yaw_rate - vel.yaw_rate).abs() < 1e-3);
                assert!((pa.tilt() + pb.tilt()) / (2.0 * h) < 1e-3);
            }
        }
        assert!(checked > 300, "only {checked} samples inside the workspace");
        // Bad velocity or dt: zeros, flagged.
        let t = FootTarget::flat([0.0, 0.09, -0.56]);
        let v = FootVelocity {
            linear: [f64::NAN, 0.0, 0.0],
            yaw_rate: 0.0,
        };
        assert_eq!(
            kin.joint_velocities(Leg::Left, &t, &v, dt),
            ([0.0; 6], IkFlags::NON_FINITE_INPUT)
        );
        let v = FootVelocity::default();
        for bad_dt in [0.0, -1e-3, f64::NAN, f64::INFINITY] {
            assert_eq!(
                kin.joint_velocities(Leg::Left, &t, &v, bad_dt).1,
                IkFlags::NON_FINITE_INPUT
            );
        }
        // Stationary foot: zero velocities.
        let (qd, flags) = kin.joint_velocities(Leg::Left, &t, &v, dt);
        assert!(flags.is_empty() && qd.iter().all(|&x| x == 0.0));
    }

    #[test]
    fn flags_are_plain_bits() {
        let f = IkFlags::OUT_OF_REACH | IkFlags::joints(bit(2) | bit(4));
        assert_eq!(f.bits(), 0b1 | 0b100 | (0b10100 << 8));
        assert!(f.contains(IkFlags::JOINT_LIMIT) && f.joint_clamped(2) && !f.joint_clamped(3));
        assert!(!f.joint_clamped(40));
        assert_eq!(IkFlags::from_bits(f.bits()), f);
        assert!(IkFlags::default().is_empty());
    }
}

/// IK and FK of imported, general chains: signed axes, offsets between the hip joints, tilted
/// pitch axes (seeded random chains and targets).
#[cfg(test)]
mod chain_tests {
    use super::*;
    use crate::import::testing::{model, Rng};

    /// FK∘IK position tolerance (m) of the task.
    const TOL: f64 = 1e-6;

    fn rotation_error(pose: &FootPose, yaw: f64) -> f64 {
        let (s, c) = yaw.sin_cos();
        let want = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]];
        let mut e: f64 = 0.0;
        for i in 0..3 {
            for j in 0..3 {
                e = e.max((pose.rotation[i][j] - want[i][j]).abs());
            }
        }
        e
    }

    #[test]
    fn fk_rates_are_the_derivative_of_fk_on_offset_chains() {
        for seed in 0..5u64 {
            let kin = LegKinematics::new(&model(seed, 0.006, 0.01));
            assert!(kin.is_general_chain());
            super::tests::assert_rates_match_fk(&kin, &mut Rng(40 + seed), 200);
        }
    }

    #[test]
    fn fk_of_ik_reaches_random_targets_on_random_offset_chains() {
        let mut worst: f64 = 0.0;
        let mut solved = 0;
        for seed in 0..20u64 {
            let offset = 0.002 + 0.006 * (seed as f64 / 20.0);
            let robot = model(seed, offset, 0.01);
            let kin = LegKinematics::new(&robot);
            assert!(kin.is_general_chain());
            let mut rng = Rng(1000 + seed);
            for side in Leg::BOTH {
                let hip = kin.hip(side);
                for _ in 0..200 {
                    let target = FootTarget {
                        position: [
                            hip[0] + rng.in_range(-0.06, 0.08),
                            hip[1] + rng.in_range(-0.03, 0.03),
                            hip[2] - rng.in_range(0.27, 0.33),
                        ],
                        yaw: rng.in_range(-0.3, 0.3),
                    };
                    let sol = kin.ik(side, &target);
                    assert_within_limits(&kin, side, &sol.q);
                    if !sol.flags.is_empty() {
                        continue;
                    }
                    solved += 1;
                    let pose = kin.fk(side, &sol.q);
                    let d = (0..3)
                        .map(|i| (pose.sole[i] - target.position[i]).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    worst = worst.max(d);
                    assert!(d <= TOL, "seed {seed} {side:?} {target:?}: {d} m");
                    assert!(rotation_error(&pose, target.yaw) < 1e-6, "seed {seed}");
                }
            }
        }
        // Most of the box is inside the workspace: the check above ran on thousands of targets.
        assert!(solved > 6000, "only {solved} reachable targets");
        assert!(worst <= TOL);
    }

    #[test]
    fn unreachable_and_wild_targets_stay_finite_and_within_limits() {
        let kin = LegKinematics::new(&model(3, 0.006, 0.01));
        let mut rng = Rng(77);
        for side in Leg::BOTH {
            for _ in 0..20_000 {
                let scale = [0.01, 0.3, 1.0, 1e3, 1e300][(rng.next() * 5.0) as usize];
                let target = FootTarget {
                    position: [
                        scale * rng.in_range(-1.0, 1.0),
                        scale * rng.in_range(-1.0, 1.0),
                        scale * rng.in_range(-1.0, 1.0),
                    ],
                    yaw: rng.in_range(-4.0, 4.0),
                };
                let sol = kin.ik(side, &target);
                assert_within_limits(&kin, side, &sol.q);
                assert!(kin.fk(side, &sol.q).sole.iter().all(|x| x.is_finite()));
            }
            for bad in [f64::NAN, f64::INFINITY] {
                let sol = kin.ik(side, &FootTarget::flat([0.0, bad, -0.3]));
                assert_eq!(sol.flags, IkFlags::NON_FINITE_INPUT);
                assert_eq!(sol.q, kin.safe_pose(side));
            }
        }
    }

    #[test]
    fn chain_fk_with_signed_axes_turns_each_joint_the_wire_way() {
        // Whatever the model's axis sign, a positive wire knee angle swings the shank backwards
        // (the ankle moves to −x) and a positive wire hip roll moves the foot to +y.
        for seed in 0..8u64 {
            let kin = LegKinematics::new(&model(seed, 0.004, 0.0));
            for side in Leg::BOTH {
                let zero = kin.fk(side, &[0.0; 6]);
                let mut q = [0.0; 6];
                q[leg_joint::KNEE] = 0.3;
                assert!(
                    kin.fk(side, &q).ankle[0] < zero.ankle[0] - 0.01,
                    "seed {seed}"
                );
                let mut q = [0.0; 6];
                q[leg_joint::HIP_ROLL] = 0.2;
                assert!(
                    kin.fk(side, &q).sole[1] > zero.sole[1] + 0.01,
                    "seed {seed}"
                );
                let mut q = [0.0; 6];
                q[leg_joint::HIP_YAW] = 0.4;
                assert!((kin.fk(side, &q).yaw() - 0.4).abs() < 1e-9, "seed {seed}");
            }
        }
    }

    fn assert_within_limits(kin: &LegKinematics, side: Leg, q: &[f64; LEG_JOINTS]) {
        for (k, &x) in q.iter().enumerate() {
            let [lo, hi] = kin.limits(side)[k];
            assert!(
                x.is_finite() && lo <= x && x <= hi,
                "joint {k} = {x} not in [{lo}, {hi}]"
            );
        }
    }
}
