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
use crate::leg::Leg;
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
    /// A loaded sole turning slower than this lies on the ground (rad/s).
    pub still_rate: f64,
    /// A loaded end turning its other end down faster than this means no ground there (rad/s).
    pub fall_rate: f64,
    /// A centre of pressure this close to an end of the sole may sit on an edge (m): the sole's
    /// tilt is then not taken for the ground's slope.
    pub edge_band: f64,
    /// An early impact whose centre of pressure lies this far ahead of the foot reference
    /// point or more came at the toe (m, sole frame): the toe met a riser on its way down or
    /// the rim of higher ground that reaches only under the toe. The walk's own centre of
    /// pressure runs from 0 to about +5 cm in single support, so a sole whose part on the
    /// higher ground starts ahead of that run cannot carry the body there.
    pub toe_edge: f64,
    /// Share of the ground's measured slope that the walk follows (0 to 1): the feet's height
    /// targets are sheared along the slope (a foot x ahead of the hip is held
    /// `share · tan(slope) · x` higher, so the stance foot going back under the body lifts the
    /// body with the ground under it), the soles' heights the adaptation measures are levelled
    /// by the same shear (on an even slope its estimates stay where they are), and the swing
    /// sole is pitched to the slope so that it lands flat. The slope is the stance sole's pitch
    /// while it lies still and loaded with its centre of pressure inside it (not on an end: not
    /// across an edge), low-pass filtered.
    pub slope: f64,
    /// Time constant of the slope's filter (s).
    pub slope_time_constant: f64,
    /// Slopes within this of level are taken as level (rad): the level walk's soles stay
    /// within about ±1° of flat. From there the followed slope grows to the whole measured one
    /// at twice the band (continuous, and without the dead band's offset on a real slope).
    pub slope_dead_band: f64,
    /// Share of the gravity lean on the followed slope (0 to 1): the feet's targets move
    /// `share · z_c · tan(slope)` forward of the hip (z_c the centre of mass' height), so that
    /// the body's weight sits that far behind its support going down (and ahead going up) and
    /// gravity along the slope does not speed the walk up (or slow it down) against its timing.
    pub slope_lean: f64,
    /// How much higher than such an impact the foot is held until its planned touchdown (m):
    /// above the rim, so that it is set down beyond it (on the higher ground, or across the rim
    /// with the heel on the level it came from) rather than hanging at the riser.
    pub rim_lift: f64,
    /// An early impact at least this far above the planned stance level holds the foot where
    /// its partner's level is met (a step the partner has climbed: the rise within 3 mm of the
    /// partner's ground less the foot's own); elsewhere the adaptation's 1.2 cm stays (m).
    pub hold_from: f64,
    /// A loaded stance sole lying toe up by more than this beyond the followed slope, its
    /// centre of pressure within `edge_band` of its heel, tips back over a rim (a sole set down
    /// across a riser's nosing, or with its heel just short of it) (rad).
    pub tip_pitch: f64,
    /// While a stance sole tips back, the walk's time (the shared oscillator and the DMPs) runs
    /// at this share of real time (1: as always), so the swing foot does not carry on its step
    /// while the body rolls back over that rim.
    pub tip_time_share: f64,
    /// While a foot searches for lower ground (its planned touchdown passed without contact:
    /// the adaptation's continued descent), the walk's time runs at this share of real time
    /// (1: as always).
    pub search_time_share: f64,
}

/// Share of the body's weight from which a sole counts as standing on the ground: more than a
/// touch, less than the single support's whole weight.
const LOADED: f64 = 0.25;

impl GroundConfig {
    /// Off.
    pub const OFF: Self = Self {
        enabled: false,
        min_corner_force: 0.0,
        conform: 0.0,
        conform_time_constant: 0.05,
        max_conform: 0.0,
        still_rate: 0.0,
        fall_rate: 0.0,
        edge_band: 0.0,
        toe_edge: 1.0,
        slope: 0.0,
        slope_time_constant: 0.3,
        slope_dead_band: 0.03,
        slope_lean: 0.0,
        rim_lift: 0.0,
        hold_from: crate::walk::HOLD_FROM,
        tip_pitch: 0.06,
        tip_time_share: 1.0,
        search_time_share: 1.0,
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
        bounded("ground.max_conform", self.max_conform, 0.0, 0.5, "rad")?;
        bounded("ground.still_rate", self.still_rate, 0.0, 5.0, "rad/s")?;
        bounded("ground.fall_rate", self.fall_rate, 0.0, 5.0, "rad/s")?;
        bounded("ground.edge_band", self.edge_band, 0.0, 0.1, "m")?;
        bounded("ground.toe_edge", self.toe_edge, -0.5, 1.0, "m")?;
        bounded("ground.slope", self.slope, 0.0, 1.0, "share of the slope")?;
        bounded(
            "ground.slope_time_constant",
            self.slope_time_constant,
            0.01,
            10.0,
            "s",
        )?;
        bounded(
            "ground.slope_dead_band",
            self.slope_dead_band,
            0.0,
            0.3,
            "rad",
        )?;
        bounded(
            "ground.slope_lean",
            self.slope_lean,
            0.0,
            1.0,
            "share of the lean",
        )?;
        bounded("ground.rim_lift", self.rim_lift, 0.0, 0.1, "m")?;
        bounded("ground.hold_from", self.hold_from, 0.0, 0.05, "m")?;
        bounded("ground.tip_pitch", self.tip_pitch, 0.0, 0.5, "rad")?;
        bounded(
            "ground.tip_time_share",
            self.tip_time_share,
            0.05,
            1.0,
            "share of real time",
        )?;
        bounded(
            "ground.search_time_share",
            self.search_time_share,
            0.05,
            3.0,
            "share of real time",
        )
    }
}

/// What a sole's four corner load cells say, in the sole's own frame (x forward from the foot
/// reference point, y left).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SoleContact {
    /// The normal force on the sole (N): the corners' sum.
    pub force: f64,
    /// The centre of pressure `[x, y]` (m), meaningful while `force` > 0.
    pub cop: [f64; 2],
}

/// The term's geometry and state.
#[derive(Debug, Clone)]
pub struct Ground {
    /// The sole's corners relative to the foot reference point, foot frame, in the wire's
    /// order (front-left, front-right, rear-left, rear-right).
    corners: [Vector3<f64>; 4],
    /// The ankle corrections in effect, `[leg][roll, pitch]` (rad).
    conform: [[f64; 2]; 2],
    /// Each sole's falling end, followed, `[leg][roll, pitch]`: +1 the toe or the left side,
    /// -1 the heel or the right side, 0 none.
    falling: [[f64; 2]; 2],
    /// The ground's slope along the heading (rad, > 0 descending), as measured.
    slope: f64,
    /// The sole's extent: heel and toe x (m).
    heel: f64,
    toe: f64,
    /// Half the sole's width (m).
    half_width: f64,
    /// The centre of mass' height above the soles (m), for the lean.
    com_height: f64,
}

impl Ground {
    /// For the robot's sole geometry, its centre of mass `com_height` (m) above the soles.
    pub fn new(g: &Geometry, com_height: f64) -> Self {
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
            falling: [[0.0; 2]; 2],
            half_width: half,
            slope: 0.0,
            heel: rear,
            toe: front,
            com_height,
        }
    }

    /// Each sole's corner loads as a force and a centre of pressure.
    pub fn sole_contacts(&self, s: &SensorSample) -> [SoleContact; 2] {
        core::array::from_fn(|leg| {
            let f = &s.foot_corner_force[4 * leg..4 * leg + 4];
            let force: f64 = f.iter().map(|v| v.max(0.0)).sum();
            if force > 0.0 {
                let cop = self
                    .corners
                    .iter()
                    .zip(f)
                    .fold(Vector3::zeros(), |acc, (c, v)| acc + c * v.max(0.0))
                    / force;
                SoleContact {
                    force,
                    cop: [cop.x, cop.y],
                }
            } else {
                SoleContact::default()
            }
        })
    }

    /// The ankle corrections in effect, `[leg][roll, pitch]` (rad).
    pub fn conform(&self) -> [[f64; 2]; 2] {
        self.conform
    }

    /// No correction.
    pub fn reset(&mut self) {
        self.conform = [[0.0; 2]; 2];
        self.falling = [[0.0; 2]; 2];
        self.slope = 0.0;
    }

    /// The slope the walk follows (rad, > 0 descending): 0 within the dead band b of level,
    /// the whole measured slope s beyond 2b, and s·(|s| − b)/b between.
    pub fn expected_slope(&self, cfg: &GroundConfig) -> f64 {
        let s = self.slope;
        let b = cfg.slope_dead_band;
        let weight = if b > 0.0 {
            ((s.abs() - b) / b).clamp(0.0, 1.0)
        } else {
            1.0
        };
        cfg.slope * weight * s
    }

    /// The ground's rise per metre forward that the walk follows (m/m): −tan of
    /// [`Ground::expected_slope`].
    pub fn rise(&self, cfg: &GroundConfig) -> f64 {
        -self.expected_slope(cfg).tan()
    }

    /// Whether a stance sole (at least half the weight) tips back over a rim: see
    /// [`GroundConfig::tip_pitch`].
    pub fn tipping_back(
        &self,
        cfg: &GroundConfig,
        est: &BodyEstimate,
        load: [f64; 2],
        contacts: &[SoleContact; 2],
    ) -> bool {
        (0..2).any(|leg| {
            let c = &contacts[leg];
            load[leg] >= 0.5
                && c.force >= cfg.min_corner_force
                && c.cop[0] < self.heel + cfg.edge_band
                && self.expected_slope(cfg) - est.foot_tilt[leg][1] > cfg.tip_pitch
        })
    }

    /// Before the walker's tick: measures the slope under the stance sole (still, loaded, its
    /// centre of pressure inside it).
    pub fn slope_tick(
        &mut self,
        cfg: &GroundConfig,
        est: &BodyEstimate,
        load: [f64; 2],
        contacts: &[SoleContact; 2],
        dt: f64,
    ) {
        for leg in 0..2 {
            let c = &contacts[leg];
            let inside = c.force >= cfg.min_corner_force
                && c.cop[0] > self.heel + cfg.edge_band
                && c.cop[0] < self.toe - cfg.edge_band;
            let still = est.foot_rate[leg].norm() < cfg.still_rate;
            if load[leg] >= 0.6 && inside && still {
                let a = (dt / cfg.slope_time_constant).min(1.0);
                self.slope += a * (est.foot_tilt[leg][1] - self.slope);
            }
        }
    }

    /// The feet's targets (heading frame, relative to the pelvis origin) on the followed
    /// slope: moved forward by the lean, then sheared along it (z += rise · x, and the same
    /// for the velocities). On level ground (and within the dead band) nothing moves.
    pub fn shear(&self, cfg: &GroundConfig, feet: &mut crate::walk::FeetTargets) {
        let rise = self.rise(cfg);
        if rise == 0.0 {
            return;
        }
        let lean = -cfg.slope_lean * self.com_height * rise;
        for leg in Leg::BOTH {
            feet.position[leg][0] += lean;
            feet.position[leg][2] += rise * feet.position[leg][0];
            feet.velocity[leg][2] += rise * feet.velocity[leg][0];
        }
    }

    /// One tick of the conforming ankles: the ankle follows the ground under a loaded sole, so
    /// the pelvis stays upright over a sole lying tilted (on an edge, a slope, rough ground).
    ///
    /// - **An end falls**: the sole turns one end down (toe or heel, left or right side),
    ///   faster than `fall_rate`, and its centre of pressure (the pivot) is not within
    ///   `edge_band` of that end: there is no ground under it (the sole lies across an edge or
    ///   a stair's nosing, its load on the edge, in the middle of the sole or behind it). The ankle turns with the sole at its measured
    ///   rate, as long as it keeps turning that way, so the sole settles onto whatever is below
    ///   and the body does not turn with it.
    /// - **Lying still** (slower than `still_rate`): the sole has the ground's attitude; the
    ///   correction moves to a share `conform` of its tilt with the time constant. Not when
    ///   its centre of pressure sits within `edge_band` of the end the tilt lowers: that sole
    ///   stands on its rim, tipped by the body leaning over it, and is held as below.
    /// - Otherwise the correction is held. In particular a sole turning about its loaded rim
    ///   with the other end rising (the whole body tipping over the sole's edge) is not
    ///   followed: the stiff ankle keeps pushing against it, and the ankle never chases a
    ///   rotation it causes.
    /// - An unloaded sole's correction returns to 0, so it lands flat.
    ///
    /// On level ground the soles lie flat and nothing moves.
    pub fn conform_tick(
        &mut self,
        cfg: &GroundConfig,
        est: &BodyEstimate,
        load: [f64; 2],
        contacts: &[SoleContact; 2],
        dt: f64,
    ) -> [[f64; 2]; 2] {
        let a = (dt / cfg.conform_time_constant).min(1.0);
        let m = cfg.max_conform;
        for leg in 0..2 {
            // Tilts of the sole about x (roll: ankle roll) and y (pitch: ankle pitch), and their
            // rates.
            let tilt = est.foot_tilt[leg];
            let rate = [est.foot_rate[leg].x, est.foot_rate[leg].y];
            if load[leg] < LOADED {
                // In the air: flat, or parallel to the slope it is sent out for.
                let want = [0.0, self.expected_slope(cfg).clamp(-m, m)];
                for k in 0..2 {
                    self.conform[leg][k] += a * (want[k] - self.conform[leg][k]);
                }
                self.falling[leg] = [0.0; 2];
                continue;
            }
            let c = &contacts[leg];
            let bearing = c.force >= cfg.min_corner_force;
            let still = est.foot_rate[leg].norm() < cfg.still_rate;
            // The sole's extent and its centre of pressure per axis: across (y, for roll) and
            // along (x, for pitch).
            let extent = [(-self.half_width, self.half_width), (self.heel, self.toe)];
            let cop = [c.cop[1], c.cop[0]];
            for k in 0..2 {
                let corr = &mut self.conform[leg][k];
                // Roll > 0 lowers the right side (y < 0), pitch > 0 the toe (x > 0): the end
                // the turn lowers, +1 the high end of the extent, -1 the low one.
                let lowered = if (k == 1) == (rate[k] > 0.0) {
                    1.0
                } else {
                    -1.0
                };
                // The sole pivots about its centre of pressure. At the lowered end's rim it is
                // the body tipping over that rim (the other end rises); anywhere else the
                // lowered end is falling: no ground under it (the sole lies across an edge or
                // a nosing, its load there or behind it).
                let (lo, hi) = extent[k];
                // Whether the load sits at the rim of the end `end` (+1 high, -1 low).
                let at_rim = |end: f64| {
                    if end > 0.0 {
                        cop[k] >= hi - cfg.edge_band
                    } else {
                        cop[k] <= lo + cfg.edge_band
                    }
                };
                let off_rim = !at_rim(lowered);
                // Once faster than `fall_rate`, the sole is followed until it stops turning
                // that way.
                let falling = &mut self.falling[leg][k];
                let same_way = *falling == lowered;
                let fast = rate[k].abs() > if same_way { 0.0 } else { cfg.fall_rate };
                *falling = if bearing && off_rim && fast && (same_way || *falling == 0.0) {
                    lowered
                } else {
                    0.0
                };
                // A still sole tilted down at the end its load sits on stands on that rim with
                // the other end in the air: its tilt is the body's lean over the rim, not the
                // ground's attitude. Taking it into the ankle would let the body lean further,
                // and a slow lean keeps the sole "still" while it grows (long single supports
                // of slow, long steps fell that way): held instead, like a tipping body.
                let tilted_end = if (k == 1) == (tilt[k] > 0.0) {
                    1.0
                } else {
                    -1.0
                };
                let on_rim = bearing && at_rim(tilted_end);
                if *falling != 0.0 {
                    *corr = (*corr + rate[k] * dt).clamp(-m, m);
                } else if still && !on_rim {
                    let want = (cfg.conform * tilt[k]).clamp(-m, m);
                    *corr += a * (want - *corr);
                }
            }
        }
        self.conform
    }

    /// Each sole's contact height relative to the pelvis origin, gravity-aligned (m), less the
    /// followed slope's rise at its x (the frame the sheared targets are meant in).
    pub fn contact_heights(
        &self,
        cfg: &GroundConfig,
        est: &BodyEstimate,
        s: &SensorSample,
    ) -> [f64; 2] {
        core::array::from_fn(|leg| {
            let forces = &s.foot_corner_force[4 * leg..4 * leg + 4];
            let total: f64 = forces.iter().map(|f| f.max(0.0)).sum();
            // Levelled by the followed slope's shear, as the targets are sheared.
            let rise = self.rise(cfg);
            let point = |c: &Vector3<f64>| {
                let p = est.sole[leg] + est.foot[leg] * c;
                p.z - rise * p.x
            };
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
