//! Task variables ↔ DMP parameters: the paper's claim that in task space the DMPs' r, ω and g
//! relate directly to step length, hip height, foot clearance and forward velocity, made into
//! a documented, tested mapping.
//!
//! # What a demonstration does
//! [`TaskEstimate::from_feet`] measures the task variables of any demonstration in the hip
//! frame (the project's reference pattern or an external motion capture) over one period:
//! - hip height h = −(lowest sole z); clearance c = z range of a foot;
//! - step width w = distance between the feet's mean lateral positions (midpoints of their y
//!   ranges);
//! - forward speed v: at every instant the lower foot is the stance foot, fixed on the ground, so
//!   the hip moves at −ẋ of that foot; v is its mean over the period, and the step length is
//!   s = v·T/2 (two steps per cycle of period T);
//! - double-support fraction: the share of the cycle with both feet at the lowest level.
//!
//! # The mapping (per coordinate, both legs alike)
//! With the demonstration's learned parameters (g₀, r₀) per DMP and its estimate
//! (s₀, v₀, c₀, h₀, w₀), a request (s, v, c, h, w) becomes:
//!
//! | coordinate | parameter | rule |
//! |---|---|---|
//! | all | ω | ω = π·v/s (a cycle of two steps of length s at speed v) |
//! | X | r | r = r₀·s/s₀ (step length scales the stride) |
//! | X | g | g = g₀ + x_offset (the feet's fore-aft centre, fixed) |
//! | Y | g | g = g₀ ± (w − w₀)/2 (step width moves the feet apart) |
//! | Y | r | r = r₀·A(T′, h)/A(T₀, h₀), A the linear inverted pendulum's closed-form sway |
//! | Z | r | r = r₀·c/c₀ (clearance scales the swing bump) |
//! | Z | g | g = (g₀ − r₀) − (h − h₀) + r (the stance sole stays at −h) |
//!
//! The start/stop ramp λ ∈ [0, 1] multiplies every r (Z's g follows, so the stance sole stays
//! on the ground): at λ = 0 the DMPs rest at their offsets, which is the standing pose.
//!
//! Lateral sway is not a free parameter of the paper; deriving its amplitude from the pendulum
//! for the commanded step period keeps the walk dynamically consistent at other speeds.

use super::demo_csv::Demonstration;
use super::pattern::lipm_sway_amplitude;

/// Why task variables could not be measured or mapped.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TaskError {
    /// Too few samples in the period.
    #[error("the demonstration has {0} samples in one period; at least 20 are needed")]
    TooShort(usize),
    /// The period is not positive or longer than the record.
    #[error("period {period} s does not fit the record of {duration} s")]
    BadPeriod {
        /// Period asked.
        period: f64,
        /// Record length.
        duration: f64,
    },
    /// The demonstration does not walk forward (no stance-foot motion).
    #[error("the demonstration does not walk forward (measured speed {0} m/s)")]
    NotWalking(f64),
    /// The feet never leave the ground.
    #[error("the demonstration's feet never lift (clearance {0} m)")]
    NoClearance(f64),
}

/// Task variables measured from a demonstration (metres, seconds).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct TaskEstimate {
    /// s: forward distance per step.
    pub step_length: f64,
    /// v: mean forward speed.
    pub speed: f64,
    /// c: peak lift of a foot above the stance level.
    pub clearance: f64,
    /// h: hip height above the stance sole.
    pub hip_height: f64,
    /// w: lateral distance between the feet's mean positions.
    pub step_width: f64,
    /// Share of the cycle with both feet on the ground.
    pub double_support_fraction: f64,
    /// T: period of the gait cycle (two steps).
    pub cycle_period: f64,
}

impl TaskEstimate {
    /// Measures one period of `demo` starting at its first sample.
    pub fn from_feet(demo: &Demonstration, period: f64) -> Result<Self, TaskError> {
        let t = demo.time();
        let feet = demo.feet();
        let duration = demo.duration();
        if !(period > 0.0 && period <= duration + 1e-9) {
            return Err(TaskError::BadPeriod { period, duration });
        }
        let t0 = t[0];
        // Samples in [t0, t0 + T).
        let n = t.iter().take_while(|&&ti| ti < t0 + period - 1e-9).count();
        if n < 20 {
            return Err(TaskError::TooShort(n));
        }
        let z = |i: usize, leg: usize| {
            if leg == 0 {
                feet[i].left[2]
            } else {
                feet[i].right[2]
            }
        };
        let mut zmin = f64::INFINITY;
        let mut zmax = [f64::NEG_INFINITY; 2];
        let mut zlo = [f64::INFINITY; 2];
        let mut ylo = [f64::INFINITY; 2];
        let mut yhi = [f64::NEG_INFINITY; 2];
        for i in 0..n {
            for leg in 0..2 {
                let p = if leg == 0 {
                    feet[i].left
                } else {
                    feet[i].right
                };
                zmin = zmin.min(p[2]);
                zmax[leg] = zmax[leg].max(p[2]);
                zlo[leg] = zlo[leg].min(p[2]);
                ylo[leg] = ylo[leg].min(p[1]);
                yhi[leg] = yhi[leg].max(p[1]);
            }
        }
        let clearance = 0.5 * ((zmax[0] - zlo[0]) + (zmax[1] - zlo[1]));
        if clearance < 1e-4 {
            return Err(TaskError::NoClearance(clearance));
        }
        // A foot is down when within 1e-5 of the clearance of the lowest level: exact contact in
        // a computed pattern, whose swing bump leaves the ground as u³; a noisy capture would
        // need a wider band.
        let band = 1e-5 * clearance;
        let x = |i: usize, leg: usize| {
            if leg == 0 {
                feet[i].left[0]
            } else {
                feet[i].right[0]
            }
        };
        let mut distance = 0.0;
        let mut both = 0.0;
        for i in 0..n {
            let j = (i + 1) % n;
            let dt = if i + 1 < n {
                t[i + 1] - t[i]
            } else {
                t0 + period - t[i]
            };
            if z(i, 0) <= zmin + band && z(i, 1) <= zmin + band {
                both += dt;
            }
            // Hip displacement over the interval: minus the stance foot's, the stance foot being
            // the lower one (fixed on the ground). Level feet are both down; average them.
            let dx = |leg: usize| x(j, leg) - x(i, leg);
            let dz = z(i, 0) - z(i, 1);
            let stance_dx = if dz.abs() <= 1e-9 {
                0.5 * (dx(0) + dx(1))
            } else if dz < 0.0 {
                dx(0)
            } else {
                dx(1)
            };
            distance -= stance_dx;
        }
        let speed = distance / period;
        if speed.is_nan() || speed <= 1e-4 {
            return Err(TaskError::NotWalking(speed));
        }
        Ok(Self {
            step_length: 0.5 * distance,
            speed,
            clearance,
            hip_height: -zmin,
            step_width: 0.5 * (ylo[0] + yhi[0]) - 0.5 * (ylo[1] + yhi[1]),
            double_support_fraction: both / period,
            cycle_period: period,
        })
    }

    /// The step period T/2.
    pub fn step_period(&self) -> f64 {
        0.5 * self.cycle_period
    }
}

/// What a user asks of the walk.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskRequest {
    /// Step length (m).
    pub step_length: f64,
    /// Forward speed (m/s).
    pub speed: f64,
    /// Foot clearance (m).
    pub clearance: f64,
    /// Hip height (m).
    pub hip_height: f64,
    /// Step width (m).
    pub step_width: f64,
}

impl TaskRequest {
    /// The demonstration's own task variables.
    pub fn of(e: &TaskEstimate) -> Self {
        Self {
            step_length: e.step_length,
            speed: e.speed,
            clearance: e.clearance,
            hip_height: e.hip_height,
            step_width: e.step_width,
        }
    }

    /// The step period s/v (s).
    pub fn step_period(&self) -> f64 {
        self.step_length / self.speed
    }
}

/// The six DMPs' parameters for one request: `[leg][axis]` with legs left, right and axes
/// x, y, z.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DmpParameters {
    /// Oscillator frequency ω (rad/s).
    pub omega: f64,
    /// Offsets g.
    pub g: [[f64; 3]; 2],
    /// Amplitudes r.
    pub r: [[f64; 3]; 2],
}

/// The mapping from task variables to DMP parameters for one learned gait.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskMapping {
    /// What the demonstration does.
    pub base: TaskEstimate,
    /// Its learned offsets g₀, `[leg][axis]`.
    pub g0: [[f64; 3]; 2],
    /// Its learned amplitudes r₀.
    pub r0: [[f64; 3]; 2],
    /// Centre-of-mass height above the hip, for the pendulum's sway (m).
    pub com_above_hip: f64,
    /// Fore-aft offset of the feet's centre from the demonstration's (m).
    pub x_offset: f64,
}

impl TaskMapping {
    fn sway(&self, step_period: f64, hip_height: f64) -> f64 {
        lipm_sway_amplitude(
            self.base.step_width,
            step_period,
            self.base.double_support_fraction,
            hip_height + self.com_above_hip,
        )
    }

    /// DMP parameters for `req` with the amplitude ramp `lambda` ∈ [0, 1]. Pure, allocation-free.
    pub fn parameters(&self, req: &TaskRequest, lambda: f64) -> DmpParameters {
        let lambda = lambda.clamp(0.0, 1.0);
        let b = &self.base;
        let sway_ratio =
            self.sway(req.step_period(), req.hip_height) / self.sway(b.step_period(), b.hip_height);
        let mut p = DmpParameters {
            omega: core::f64::consts::PI * req.speed / req.step_length,
            ..DmpParameters::default()
        };
        for leg in 0..2 {
            let side = if leg == 0 { 1.0 } else { -1.0 };
            let [gx, gy, gz] = self.g0[leg];
            let [rx, ry, rz] = self.r0[leg];
            p.r[leg][0] = lambda * rx * req.step_length / b.step_length;
            p.g[leg][0] = gx + self.x_offset;
            p.r[leg][1] = lambda * ry * sway_ratio;
            p.g[leg][1] = gy + side * 0.5 * (req.step_width - b.step_width);
            p.r[leg][2] = lambda * rz * req.clearance / b.clearance;
            p.g[leg][2] = (gz - rz) - (req.hip_height - b.hip_height) + p.r[leg][2];
        }
        p
    }

    /// As [`TaskMapping::parameters`] with the start/stop ramp staged per axis
    /// ([`staged_ramp`]): the lateral sway builds up first, then the step (X) and the lift (Z).
    pub fn parameters_staged(&self, req: &TaskRequest, lambda: f64) -> DmpParameters {
        let [lx, ly, lz] = staged_ramp(lambda);
        let px = self.parameters(req, lx);
        let py = self.parameters(req, ly);
        let pz = self.parameters(req, lz);
        let mut p = px;
        for leg in 0..2 {
            p.g[leg][1] = py.g[leg][1];
            p.r[leg][1] = py.r[leg][1];
            p.g[leg][2] = pz.g[leg][2];
            p.r[leg][2] = pz.r[leg][2];
        }
        p
    }

    /// The feet in the hip frame when the DMPs rest (λ = 0): the standing pose of `req`.
    pub fn standing_feet(&self, req: &TaskRequest) -> [[f64; 3]; 2] {
        let p = self.parameters(req, 0.0);
        [p.g[0], p.g[1]]
    }
}

fn sway_lead() -> f64 {
    static V: std::sync::OnceLock<f64> = std::sync::OnceLock::new();
    *V.get_or_init(|| {
        std::env::var("DMPWALK_SWAY_LEAD")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(0.0)
    })
}

/// Per-axis ramps `[x, y, z]` for the overall ramp λ ∈ [0, 1].
pub fn staged_ramp(lambda: f64) -> [f64; 3] {
    let l = lambda.clamp(0.0, 1.0);
    let lead = sway_lead();
    if lead <= 0.0 {
        return [l; 3];
    }
    let y = (l / lead).min(1.0);
    let xz = ((l - lead) / (1.0 - lead)).clamp(0.0, 1.0);
    [xz, y, xz]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gait::pattern::{GaitParameters, ReferencePattern};

    fn params(ds: f64) -> GaitParameters {
        GaitParameters {
            double_support_fraction: ds,
            ..GaitParameters::PROTOTYPE
        }
    }

    #[test]
    fn estimate_recovers_the_reference_patterns_parameters() {
        for ds in [0.0, 0.1, 0.2] {
            let p = params(ds);
            let pattern = ReferencePattern::new(p).unwrap();
            let demo = pattern.sample(1000.0, 1).unwrap();
            let e = TaskEstimate::from_feet(&demo, pattern.cycle_period()).unwrap();
            // The hip displacement is a sum of stance-foot differences, exact but for the few
            // samples next to lift-off and touchdown where the swing sole is within 1e-9 m of
            // the ground and is averaged with the stance foot (it moves by ~1e-8 m there).
            assert!((e.step_length - p.step_length).abs() < 1e-7, "{ds}: {e:?}");
            assert!((e.speed - p.forward_speed()).abs() < 1e-6, "{ds}: {e:?}");
            assert!((e.clearance - p.clearance).abs() < 1e-6, "{ds}: {e:?}");
            assert!((e.hip_height - p.hip_height).abs() < 1e-12, "{ds}: {e:?}");
            assert!((e.step_width - p.step_width).abs() < 1e-6, "{ds}: {e:?}");
            assert!(
                // The band counts ~4 ms around each lift-off and touchdown as double support.
                (e.double_support_fraction - ds).abs() < 0.02,
                "{ds}: {}",
                e.double_support_fraction
            );
        }
    }

    fn mapping() -> TaskMapping {
        let base = TaskEstimate {
            step_length: 0.2,
            speed: 0.2,
            clearance: 0.04,
            hip_height: 0.56,
            step_width: 0.18,
            double_support_fraction: 0.0,
            cycle_period: 2.0,
        };
        TaskMapping {
            base,
            g0: [[0.01, 0.09, -0.54], [0.01, -0.09, -0.54]],
            r0: [[0.13, 0.05, 0.02], [0.13, 0.05, 0.02]],
            com_above_hip: 0.0,
            x_offset: 0.0,
        }
    }

    #[test]
    fn base_request_gives_the_learned_parameters() {
        let m = mapping();
        let p = m.parameters(&TaskRequest::of(&m.base), 1.0);
        assert!((p.omega - core::f64::consts::PI).abs() < 1e-12);
        for leg in 0..2 {
            for k in 0..3 {
                assert!((p.g[leg][k] - m.g0[leg][k]).abs() < 1e-12);
                assert!((p.r[leg][k] - m.r0[leg][k]).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn each_task_variable_moves_its_parameters() {
        let m = mapping();
        let base = TaskRequest::of(&m.base);
        let p0 = m.parameters(&base, 1.0);
        // Step length at the same step period: X amplitude scales, ω unchanged, sway unchanged.
        let p = m.parameters(
            &TaskRequest {
                step_length: 0.3,
                speed: 0.3,
                ..base
            },
            1.0,
        );
        assert!((p.r[0][0] / p0.r[0][0] - 1.5).abs() < 1e-12);
        assert!((p.omega - p0.omega).abs() < 1e-12);
        assert!((p.r[0][1] - p0.r[0][1]).abs() < 1e-12);
        // Faster at the same step length: ω up, sway (shorter period) down.
        let p = m.parameters(&TaskRequest { speed: 0.4, ..base }, 1.0);
        assert!((p.omega / p0.omega - 2.0).abs() < 1e-12);
        assert!(p.r[0][1] < p0.r[0][1]);
        // Clearance: Z amplitude scales and the stance level g − r stays.
        let p = m.parameters(
            &TaskRequest {
                clearance: 0.06,
                ..base
            },
            1.0,
        );
        assert!((p.r[1][2] / p0.r[1][2] - 1.5).abs() < 1e-12);
        assert!(((p.g[1][2] - p.r[1][2]) - (p0.g[1][2] - p0.r[1][2])).abs() < 1e-12);
        // Hip height: Z shifts down by the difference.
        let p = m.parameters(
            &TaskRequest {
                hip_height: 0.58,
                ..base
            },
            1.0,
        );
        assert!((p.g[0][2] - p0.g[0][2] + 0.02).abs() < 1e-12);
        // Step width: the feet move apart symmetrically.
        let p = m.parameters(
            &TaskRequest {
                step_width: 0.22,
                ..base
            },
            1.0,
        );
        assert!((p.g[0][1] - p0.g[0][1] - 0.02).abs() < 1e-12);
        assert!((p.g[1][1] - p0.g[1][1] + 0.02).abs() < 1e-12);
    }

    #[test]
    fn at_rest_the_feet_stand_on_the_ground() {
        let m = mapping();
        let base = TaskRequest::of(&m.base);
        let feet = m.standing_feet(&base);
        for f in feet {
            assert!((f[2] + base.hip_height).abs() < 1e-12, "{f:?}");
        }
        let p = m.parameters(&base, 0.0);
        assert!(p.r.iter().flatten().all(|&r| r == 0.0));
    }
}
