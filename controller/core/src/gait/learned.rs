//! A learned gait: six rhythmic DMPs (x, y, z of each foot in the hip frame) learned from one
//! demonstration, with the task-variable mapping measured from it, and kinematic rollouts; or
//! learned from several, with parameters that follow the task variables ([`super::multi`]).
//!
//! Phase origin: the demonstration's first sample is phase 0 of the left leg; the right foot's
//! DMPs are learned at phase π of the same sample, so at run time both legs share one
//! oscillator and stay exactly half a period apart at any ω.

use std::sync::Arc;

use crate::dmp::{
    learn_detailed, Axis, BipedError, BipedPrimitives, DemoChannel, DemoError, DemonstrationSet,
    DmpError, DmpParams, Formulation, LearnOptions, LearnedModel, LearnedSpan, Leg, ModelDocument,
    ModelFileError, ModulationError, ParamsError, PeriodSpec, Provenance, StepError,
};

use super::demo_csv::{Demonstration, DemonstrationError};
use super::multi::MultiGait;
use super::pattern::Feet;
use super::task::{DmpParameters, TaskError, TaskEstimate, TaskMapping, TaskRequest};
use crate::leg::PerLeg;

/// The primitives' names, `[leg][axis]`, as in the model file and the CSV columns.
pub const DMP_NAMES: PerLeg<[&str; 3]> = PerLeg {
    left: ["left_x", "left_y", "left_z"],
    right: ["right_x", "right_y", "right_z"],
};

/// Why a gait could not be learned, built or rolled out.
#[derive(Debug, thiserror::Error)]
pub enum LearnedGaitError {
    /// The demonstration cannot be learned.
    #[error(transparent)]
    Demo(#[from] DemoError),
    /// The formulation's constants are invalid.
    #[error(transparent)]
    Params(#[from] ParamsError),
    /// The model lacks a primitive or has inconsistent phase offsets.
    #[error(transparent)]
    Biped(#[from] BipedError),
    /// Its task variables could not be measured.
    #[error("measuring the demonstration's task variables: {0}")]
    Task(#[from] TaskError),
    /// A parameter change was refused.
    #[error(transparent)]
    Modulation(#[from] ModulationError),
    /// Integration failed.
    #[error(transparent)]
    Step(#[from] StepError),
    /// A rollout produced an invalid trajectory.
    #[error(transparent)]
    Trajectory(#[from] DemonstrationError),
    /// A DMP refused its parameters.
    #[error(transparent)]
    Dmp(#[from] DmpError),
    /// The demonstrations of a multi-demonstration model do not fit together.
    #[error("several demonstrations: {0}")]
    Regression(String),
    /// A set of demonstrations could not be assembled.
    #[error(transparent)]
    Set(#[from] ModelFileError),
}

/// Learns the six DMPs from `demo` (one period when `period` is `SinglePeriod`).
pub fn learn_gait(
    demo: &Demonstration,
    params: &DmpParams,
    period: PeriodSpec,
    provenance: Provenance,
) -> Result<LearnedModel, LearnedGaitError> {
    learn_gait_detailed(demo, params, period, provenance).map(|(model, _)| model)
}

/// As [`learn_gait`], also saying which period and cycles were used.
pub fn learn_gait_detailed(
    demo: &Demonstration,
    params: &DmpParams,
    period: PeriodSpec,
    provenance: Provenance,
) -> Result<(LearnedModel, LearnedSpan), LearnedGaitError> {
    learn_gait_shifted(demo, params, period, provenance, 0.0)
}

/// As [`learn_gait_detailed`] with the first sample learned at phase `shift` (rad) of the left
/// leg (π + `shift` of the right).
fn learn_gait_shifted(
    demo: &Demonstration,
    params: &DmpParams,
    period: PeriodSpec,
    provenance: Provenance,
    shift: f64,
) -> Result<(LearnedModel, LearnedSpan), LearnedGaitError> {
    let formulation = Formulation::new(*params)?;
    let columns: Vec<Vec<f64>> = (0..6)
        .map(|k| {
            demo.feet()
                .iter()
                .map(|f| if k < 3 { f.left[k] } else { f.right[k - 3] })
                .collect()
        })
        .collect();
    let channels: Vec<DemoChannel<'_>> = (0..6)
        .map(|k| {
            let leg = Leg::BOTH[k / 3];
            let mut c = DemoChannel::for_leg(DMP_NAMES[leg][k % 3], &columns[k], leg);
            if shift != 0.0 {
                c.phase_offset += shift;
            }
            c
        })
        .collect();
    let (mut model, span) = learn_detailed(
        &formulation,
        demo.time(),
        &channels,
        period,
        &LearnOptions::default(),
    )?;
    model.set_provenance(provenance);
    Ok((model, span))
}

/// One demonstration of a set: the record, how its period is known, where it came from.
#[derive(Debug, Clone)]
pub struct SetMember<'a> {
    /// The record.
    pub demo: &'a Demonstration,
    /// Its period.
    pub period: PeriodSpec,
    /// Its provenance (source).
    pub provenance: Provenance,
}

/// What the left foot's lift-off is located by: the phase where its height first rises
/// through half of its clearance. A mid-height crossing is sharp (the foot moves fastest
/// there) and, for swings of one shape at any period, at the same share of the cycle.
const LIFT_OFF_LEVEL: f64 = 0.5;

/// Learns several demonstrations of one gait into a [`DemonstrationSet`]: each as
/// [`learn_gait_detailed`] does, then every one after the first is learned again with its
/// phase shifted so that its left foot lifts off at the first one's phase ([`lift_off_phase`]),
/// so the weights of all describe the same instant of the cycle at the same phase (a capture
/// may start anywhere in the cycle). `com_above_hip` is needed to measure the gaits.
pub fn learn_gait_set(
    members: &[SetMember<'_>],
    params: &DmpParams,
    provenance: Provenance,
    com_above_hip: f64,
) -> Result<(DemonstrationSet, Vec<LearnedSpan>), LearnedGaitError> {
    let mut models = Vec::with_capacity(members.len());
    let mut spans = Vec::with_capacity(members.len());
    let mut reference_phase = 0.0;
    for (k, m) in members.iter().enumerate() {
        let (model, span) = learn_gait_detailed(m.demo, params, m.period, m.provenance.clone())?;
        let phase = lift_off_phase(&LearnedGait::new(model.clone(), com_above_hip)?)?;
        if k == 0 {
            reference_phase = phase;
            models.push(model);
            spans.push(span);
            continue;
        }
        // Learned again at the period found above (the same record, so the same period).
        let shift = wrap(reference_phase - phase);
        let (aligned, _) = learn_gait_shifted(
            m.demo,
            params,
            PeriodSpec::Known(model.period()),
            m.provenance.clone(),
            shift,
        )?;
        models.push(aligned);
        spans.push(span);
    }
    Ok((DemonstrationSet::new(provenance, models)?, spans))
}

/// An angle in (−π, π].
fn wrap(a: f64) -> f64 {
    let t = core::f64::consts::TAU;
    let w = a.rem_euclid(t);
    if w > 0.5 * t {
        w - t
    } else {
        w
    }
}

/// The phase (rad, [0, 2π)) of the left foot's lift-off on `model`'s rollout at its own task
/// variables: where its height first rises through [`LIFT_OFF_LEVEL`] of its clearance.
pub fn lift_off_phase(model: &LearnedGait) -> Result<f64, LearnedGaitError> {
    let period = model.learned().period();
    let roll = model.rollout(&TaskRequest::of(model.base()), 1, ROLLOUT_DT)?;
    let z: Vec<f64> = roll.feet().iter().map(|f| f.left[2]).collect();
    let (lo, hi) = z
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), &v| {
            (l.min(v), h.max(v))
        });
    let level = lo + LIFT_OFF_LEVEL * (hi - lo);
    let n = z.len() - 1; // the last sample repeats the first period's start
    (0..n)
        .map(|i| (i, (i + 1) % n))
        .find(|&(i, j)| z[i] < level && z[j] >= level)
        .map(|(i, j)| {
            let a = (level - z[i]) / (z[j] - z[i]);
            let t = (i as f64 + a) * ROLLOUT_DT;
            (core::f64::consts::TAU * t / period).rem_euclid(core::f64::consts::TAU)
        })
        .ok_or_else(|| LearnedGaitError::Regression("the left foot never lifts".into()))
}

/// A learned gait and its task-variable mapping.
#[derive(Debug, Clone)]
pub struct LearnedGait {
    learned: LearnedModel,
    mapping: TaskMapping,
    /// Several demonstrations: the parameters at each request.
    shape: Option<Arc<MultiGait>>,
}

const AXES: [Axis; 3] = [Axis::X, Axis::Y, Axis::Z];

/// Time step of kinematic rollouts (s): the control period.
pub const ROLLOUT_DT: f64 = 1e-3;

impl LearnedGait {
    /// Wraps a learned model; its base task variables are measured on one period of its own
    /// rollout (so a model learned from any demonstration, computed or captured, maps).
    /// `com_above_hip` is the robot's centre-of-mass height above the hip (m).
    pub fn new(learned: LearnedModel, com_above_hip: f64) -> Result<Self, LearnedGaitError> {
        let mut g0 = Feet::default();
        let mut r0 = Feet::default();
        let mut prims = BipedPrimitives::from_model(&learned, DMP_NAMES)?;
        for leg in Leg::BOTH {
            for (k, axis) in AXES.iter().enumerate() {
                let d = prims.dmp(leg, *axis);
                g0[leg][k] = d.goal();
                r0[leg][k] = d.amplitude();
            }
        }
        let period = learned.period();
        // Measured on the limit cycle: the first period from rest is a transient.
        prims.settle_on_limit_cycle(ROLLOUT_DT)?;
        let demo = rollout_primitives(prims, period, 1, ROLLOUT_DT, None, None)?;
        let base = TaskEstimate::from_feet(&demo, period)?;
        Ok(Self {
            learned,
            mapping: TaskMapping {
                base,
                g0,
                r0,
                com_above_hip,
                x_offset: 0.0,
            },
            shape: None,
        })
    }

    /// A gait learned from several demonstrations ([`super::multi`]). Its mapping and
    /// primitives are the first demonstration's; [`LearnedGait::mapping_for`] and
    /// [`LearnedGait::primitives_for`] give them at any request.
    pub fn from_set(set: DemonstrationSet, com_above_hip: f64) -> Result<Self, LearnedGaitError> {
        let shape = MultiGait::new(set, com_above_hip)?;
        let mut model = Self::new(shape.reference().clone(), com_above_hip)?;
        model.shape = Some(Arc::new(shape));
        Ok(model)
    }

    /// The gait of a model file's content, one demonstration or several.
    pub fn from_document(
        document: ModelDocument,
        com_above_hip: f64,
    ) -> Result<Self, LearnedGaitError> {
        match document {
            ModelDocument::One(m) => Self::new(m, com_above_hip),
            ModelDocument::Several(set) => Self::from_set(set, com_above_hip),
        }
    }

    /// The multi-demonstration shape, if the gait was learned from several.
    pub fn shape(&self) -> Option<&Arc<MultiGait>> {
        self.shape.as_ref()
    }

    /// The mapping that gives the parameters at `req`: the learned one, or for several
    /// demonstrations the one anchored at `req`.
    pub fn mapping_for(&self, req: &TaskRequest) -> TaskMapping {
        match &self.shape {
            Some(shape) => shape.mapping_at(req, self.mapping.x_offset),
            None => self.mapping,
        }
    }

    /// Fresh DMPs with the weights for `req` (the learned ones for one demonstration).
    pub fn primitives_for(&self, req: &TaskRequest) -> Result<BipedPrimitives, LearnedGaitError> {
        let mut prims = self.primitives()?;
        if let Some(shape) = &self.shape {
            shape.apply_weights(req, &mut prims)?;
        }
        Ok(prims)
    }

    /// The learned model.
    pub fn learned(&self) -> &LearnedModel {
        &self.learned
    }

    /// The task-variable mapping.
    pub fn mapping(&self) -> &TaskMapping {
        &self.mapping
    }

    /// The demonstration's own task variables.
    pub fn base(&self) -> &TaskEstimate {
        &self.mapping.base
    }

    /// A fresh set of the six DMPs, at rest, phase 0, the learned ω.
    pub fn primitives(&self) -> Result<BipedPrimitives, LearnedGaitError> {
        Ok(BipedPrimitives::from_model(&self.learned, DMP_NAMES)?)
    }

    /// Generalises to `req` by changing parameters only and rolls out `periods` cycles on the
    /// limit cycle, sampled at `1/dt`, starting at phase 0.
    pub fn rollout(
        &self,
        req: &TaskRequest,
        periods: u32,
        dt: f64,
    ) -> Result<Demonstration, LearnedGaitError> {
        let p = self.mapping_for(req).parameters(req, 1.0);
        let mut prims = self.primitives_for(req)?;
        apply_immediately(&mut prims, &p)?;
        rollout_primitives(
            prims,
            2.0 * core::f64::consts::PI / p.omega,
            periods,
            dt,
            None,
            None,
        )
    }

    /// As [`LearnedGait::rollout`] from `from`, switching the targets to `to` (through the DMPs'
    /// filters, as a live command would) at time `switch_at`.
    pub fn rollout_with_change(
        &self,
        from: &TaskRequest,
        to: &TaskRequest,
        switch_at: f64,
        duration: f64,
        dt: f64,
    ) -> Result<Demonstration, LearnedGaitError> {
        let p = self.mapping_for(from).parameters(from, 1.0);
        let q = self.mapping_for(to).parameters(to, 1.0);
        let mut prims = self.primitives_for(from)?;
        apply_immediately(&mut prims, &p)?;
        let steps = (duration / dt).round() as u32;
        let period = steps as f64 * dt;
        let shape = self.shape.as_ref().map(|s| (s.as_ref(), *to));
        rollout_primitives(prims, period, 1, dt, Some((switch_at, q)), shape)
    }
}

/// Sets ω, g and r at once and puts the DMPs on their limit cycle.
fn apply_immediately(
    prims: &mut BipedPrimitives,
    p: &DmpParameters,
) -> Result<(), LearnedGaitError> {
    prims.oscillator_mut().set_omega(p.omega)?;
    for leg in Leg::BOTH {
        for (k, axis) in AXES.iter().enumerate() {
            let d = prims.dmp_mut(leg, *axis);
            d.set_goal_immediately(p.g[leg][k])?;
            d.set_amplitude_immediately(p.r[leg][k])?;
        }
    }
    prims.settle_on_limit_cycle(ROLLOUT_DT)?;
    Ok(())
}

/// Sets the filtered targets of ω, g and r (a live change).
pub fn apply_targets(
    prims: &mut BipedPrimitives,
    p: &DmpParameters,
) -> Result<(), ModulationError> {
    prims.oscillator_mut().set_omega(p.omega)?;
    for leg in Leg::BOTH {
        for (k, axis) in AXES.iter().enumerate() {
            let d = prims.dmp_mut(leg, *axis);
            d.set_goal(p.g[leg][k])?;
            d.set_amplitude(p.r[leg][k])?;
        }
    }
    Ok(())
}

/// `shape`: for several demonstrations, the gait and the request whose weights the change
/// switches to.
fn rollout_primitives(
    mut prims: BipedPrimitives,
    period: f64,
    periods: u32,
    dt: f64,
    change: Option<(f64, DmpParameters)>,
    shape: Option<(&MultiGait, TaskRequest)>,
) -> Result<Demonstration, LearnedGaitError> {
    let n = ((period * periods as f64) / dt - 1e-9).ceil() as usize;
    let mut time = Vec::with_capacity(n + 1);
    let mut feet = Vec::with_capacity(n + 1);
    let current = |prims: &BipedPrimitives| {
        let y = |leg: Leg, axis: Axis| prims.dmp(leg, axis).output().y;
        Feet {
            left: [
                y(Leg::Left, Axis::X),
                y(Leg::Left, Axis::Y),
                y(Leg::Left, Axis::Z),
            ],
            right: [
                y(Leg::Right, Axis::X),
                y(Leg::Right, Axis::Y),
                y(Leg::Right, Axis::Z),
            ],
        }
    };
    time.push(0.0);
    feet.push(current(&prims));
    let mut pending = change;
    for k in 1..=n {
        let t = k as f64 * dt;
        if let Some((at, p)) = pending {
            if t > at {
                apply_targets(&mut prims, &p)?;
                if let Some((shape, to)) = &shape {
                    shape.apply_weights(to, &mut prims)?;
                }
                pending = None;
            }
        }
        let out = prims.tick(dt)?;
        time.push(t);
        feet.push(out.feet.map(|axes| axes.map(|o| o.y)));
    }
    Ok(Demonstration::new(time, feet)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::pattern::{GaitParameters, ReferencePattern};

    fn base() -> (ReferencePattern, LearnedGait) {
        let pattern = ReferencePattern::new(GaitParameters::PROTOTYPE).unwrap();
        let demo = pattern.sample(1000.0, 1).unwrap();
        let learned = learn_gait(
            &demo,
            &DmpParams::default(),
            PeriodSpec::SinglePeriod,
            Provenance::default(),
        )
        .unwrap();
        (pattern, LearnedGait::new(learned, 0.0).unwrap())
    }

    fn rmse(a: &Demonstration, b: &Demonstration, leg: usize) -> f64 {
        let n = a.len().min(b.len());
        let mut s = 0.0;
        for i in 0..n {
            let (p, q) = if leg == 0 {
                (a.feet()[i].left, b.feet()[i].left)
            } else {
                (a.feet()[i].right, b.feet()[i].right)
            };
            s += (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f64>();
        }
        (s / n as f64).sqrt()
    }

    #[test]
    fn rollout_at_the_demonstrations_task_variables_reproduces_it() {
        let (pattern, model) = base();
        let demo = pattern.sample(1000.0, 1).unwrap();
        let req = TaskRequest::of(model.base());
        let roll = model.rollout(&req, 1, 1e-3).unwrap();
        for leg in 0..2 {
            let e = rmse(&demo, &roll, leg);
            // Issue 4: at most 1 mm per foot over a steady period.
            assert!(e < 1e-3, "leg {leg}: RMSE {e}");
        }
    }

    #[test]
    fn task_variables_do_what_they_say() {
        let (_, model) = base();
        let req = TaskRequest::of(model.base());
        let x_range = |d: &Demonstration| {
            let xs: Vec<f64> = d.feet().iter().map(|f| f.left[0]).collect();
            xs.iter().cloned().fold(f64::MIN, f64::max)
                - xs.iter().cloned().fold(f64::MAX, f64::min)
        };
        let r0 = model.rollout(&req, 1, 1e-3).unwrap();
        // Step length ×1.3 at the same step period: X range ×1.3 within 1%.
        let k = 1.3;
        let longer = TaskRequest {
            step_length: req.step_length * k,
            speed: req.speed * k,
            ..req
        };
        let r1 = model.rollout(&longer, 1, 1e-3).unwrap();
        let ratio = x_range(&r1) / x_range(&r0);
        assert!((ratio - k).abs() < 0.01 * k, "X range ratio {ratio}");
        // Clearance: swing peak above the stance level equals the new clearance within 1 mm.
        let high = TaskRequest {
            clearance: 0.06,
            ..req
        };
        let r2 = model.rollout(&high, 1, 1e-3).unwrap();
        let zs: Vec<f64> = r2.feet().iter().map(|f| f.right[2]).collect();
        let peak = zs.iter().cloned().fold(f64::MIN, f64::max);
        let low = zs.iter().cloned().fold(f64::MAX, f64::min);
        assert!((peak - low - 0.06).abs() < 1e-3, "clearance {}", peak - low);
        // Hip height: Z shifts by the difference.
        let lower = TaskRequest {
            hip_height: req.hip_height + 0.02,
            ..req
        };
        let r3 = model.rollout(&lower, 1, 1e-3).unwrap();
        let dz = r3.feet()[100].left[2] - r0.feet()[100].left[2];
        assert!((dz + 0.02).abs() < 1e-9, "Z shift {dz}");
        // Speed at a fixed step length: the period scales as the mapping says (ω = πv/s).
        let fast = TaskRequest {
            speed: req.speed * 1.25,
            ..req
        };
        let p = model.mapping().parameters(&fast, 1.0);
        assert!((p.omega - core::f64::consts::PI * fast.speed / fast.step_length).abs() < 1e-12);
    }

    #[test]
    fn legs_stay_half_a_period_apart() {
        let (_, model) = base();
        let req = TaskRequest {
            speed: model.base().speed * 1.4,
            ..TaskRequest::of(model.base())
        };
        let period = 2.0 * core::f64::consts::PI / model.mapping().parameters(&req, 1.0).omega;
        let roll = model.rollout(&req, 2, 1e-3).unwrap();
        let half = (0.5 * period / 1e-3).round() as usize;
        let n = (period / 1e-3).round() as usize;
        for i in 0..n {
            let l = roll.feet()[i].left;
            let r = roll.feet()[i + half].right;
            // x and z equal, y mirrored about the feet's centre line; period/2 falls between
            // samples by at most half a step (0.5 ms), hence the tolerance.
            assert!(
                (l[0] - r[0]).abs() < 2e-4 && (l[2] - r[2]).abs() < 2e-4,
                "{i}"
            );
            assert!((l[1] + r[1]).abs() < 2e-4, "{i}");
        }
    }

    #[test]
    fn a_change_mid_rollout_is_continuous_and_converges() {
        let (_, model) = base();
        let from = TaskRequest::of(model.base());
        let to = TaskRequest {
            step_length: from.step_length * 1.25,
            clearance: 0.05,
            hip_height: from.hip_height - 0.01,
            ..from
        };
        let dt = 1e-3;
        let roll = model.rollout_with_change(&from, &to, 1.0, 5.0, dt).unwrap();
        let f = roll.feet();
        // Continuity: no step of a coordinate larger than its top speed allows (1 m/s · dt), and
        // velocity changes bounded (no velocity jump): |Δ²y| ≤ 20 m/s² · dt².
        for i in 2..f.len() {
            for k in 0..3 {
                let d1 = f[i].left[k] - f[i - 1].left[k];
                let d0 = f[i - 1].left[k] - f[i - 2].left[k];
                assert!(d1.abs() < 1.0 * dt, "jump at {i}");
                assert!(
                    (d1 - d0).abs() < 20.0 * dt * dt,
                    "velocity jump at {i}: {}",
                    d1 - d0
                );
            }
        }
        // Within one period after the change the walk is on the new pattern.
        let target = model.rollout(&to, 3, dt).unwrap();
        let p_new = 2.0 * core::f64::consts::PI / model.mapping().parameters(&to, 1.0).omega;
        let start = ((1.0 + p_new) / dt) as usize;
        let zs: Vec<f64> = f[start..].iter().map(|x| x.left[2]).collect();
        let zt: Vec<f64> = target.feet().iter().map(|x| x.left[2]).collect();
        let (lo, hi) = (
            zs.iter().cloned().fold(f64::MAX, f64::min),
            zs.iter().cloned().fold(f64::MIN, f64::max),
        );
        let (tlo, thi) = (
            zt.iter().cloned().fold(f64::MAX, f64::min),
            zt.iter().cloned().fold(f64::MIN, f64::max),
        );
        assert!(
            (lo - tlo).abs() < 1e-3 && (hi - thi).abs() < 1e-3,
            "{lo} {hi} vs {tlo} {thi}"
        );
    }
}
