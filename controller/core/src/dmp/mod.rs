//! Rhythmic dynamic movement primitives (Table I of the paper), learned from
//! one demonstration and modulated online. Pure Rust, no I/O, no allocation
//! and no panics in any per-step call.
//!
//! # Formulation (Table I)
//! One DMP per foot coordinate (x, y, z of each foot: six):
//!
//! | | |
//! |---|---|
//! | transformation system | τ·ż = α_z·(β_z·(g − y) − z) + f,  τ·ẏ = z |
//! | canonical system      | φ̇ = ω,  φ ∈ [0, 2π) (Table I's τ·φ̇ = ω, read with τ = 1/ω, see below) |
//! | forcing term          | f(φ, r) = r · Σ_i ψ_i(φ)·w_i / Σ_i ψ_i(φ) |
//! | basis                 | ψ_i(φ) = exp(h_i·(cos(φ − c_i) − 1)),  c_i = 2πi/N,  i = 0…N−1 |
//!
//! - y: the coordinate (m, hip frame); z = τ·ẏ its scaled velocity.
//! - g: offset, the middle of the oscillation; r: amplitude, its half range
//!   (both metric when learned, see [`learn`]); ω: angular frequency (rad/s).
//! - φ: phase; α_z, β_z: gains (β_z = α_z/4 is critically damped).
//! - ψ_i: von Mises kernels with centres c_i and width h_i = h (one width
//!   for all); w_i: weights (Table I's σ̄_i). Table I prints
//!   exp(−h_i(cos(φ − c_i) − 1)), which peaks at c_i + π and grows without
//!   bound in h; we use the standard, bounded form above (max 1 at c_i).
//!
//! # Convention: ω and τ
//! **ω is the oscillator's angular frequency in rad/s: φ̇ = ω, period
//! T = 2π/ω, and the transformation system's time constant is τ = 1/ω**
//! (Ijspeert et al. 2013: τ = T/2π). Changing ω therefore rescales the whole
//! DMP in time and keeps its shape. There is no separate τ anywhere in the
//! API; every function takes or returns ω (rad/s) or a period T (s).
//! (Published libraries use τ = T/2π, τ = T, or τ = 1/speed; none of those is
//! a parameter here.)
//!
//! # Defaults ([`DmpParams::default`])
//! | constant | default | why |
//! |---|---|---|
//! | α_z | 25 | the common literature value |
//! | β_z | α_z/4 = 6.25 | critical damping: a perturbation decays as (1 + α_z s/2)e^{−α_z s/2}, s = ωt, ≈ 1e-32 after one period |
//! | N | 50 | RMSE < 1e-4 of the range on a gait (table below); N = 20 already meets 1 % |
//! | h | 2.5·N = 125 | neighbours overlap at ψ = 0.37; at N = 50 wider kernels fit marginally better (h = N: 5.5e-6, 7.1e-7, 2.0e-5) and narrower worse (h = 4N: 1.7e-5, 1.5e-5, 3.6e-5), and 2.5N keeps the evaluated window small (13 kernels) |
//! | α_g | α_z/2 = 12.5 | goal filter τ·ġ = α_g(g_target − g): time constant 1/(α_g·ω), 1.3 % of a period |
//! | α_r | α_z/2 = 12.5 | amplitude filter τ·ṙ = α_r(r_target − r), same time constant |
//!
//! Everything is configurable and checked by [`Formulation::new`]
//! ([`ParamsError`] for N = 0, N > [`MAX_BASIS`], or a gain/width that is not
//! finite and positive).
//!
//! # Reproduction accuracy versus N
//! RMSE over one steady period at dt = 1 ms, relative to the range, of a
//! synthetic C² gait learned from one 200 Hz period (T = 1.4 s; x: step
//! 0.2 m, range 0.239 m; y: sway, range 0.064 m; z: stance on the ground
//! and a 4 cm clearance bump, range 0.040 m), h = 2.5N. "LS" is this
//! module's regularised least squares, "LWR" the kernel-weighted average
//! w_i = Σψ_i f/Σψ_i of locally weighted regression, for comparison
//! (measured 2026-12-13 by `dmp::tests::measure`, run with `--ignored`):
//!
//! | N | window | LS x | LS y | LS z | LWR x | LWR y | LWR z |
//! |---|---|---|---|---|---|---|---|
//! | 10 | 7 | 2.0e-2 | 1.9e-2 | 3.6e-2 | 2.7e-2 | 2.5e-2 | 5.0e-2 |
//! | 15 | 9 | 4.9e-3 | 4.7e-3 | 8.7e-3 | 1.4e-2 | 1.2e-2 | 2.8e-2 |
//! | 20 | 9 | 1.3e-3 | 1.2e-3 | 2.4e-3 | 9.8e-3 | 8.5e-3 | 2.1e-2 |
//! | 30 | 11 | 1.0e-4 | 8.4e-5 | 2.5e-4 | 6.5e-3 | 5.6e-3 | 1.4e-2 |
//! | **50** | 13 | **6.1e-6** | **9.6e-7** | **2.3e-5** | 3.9e-3 | 3.4e-3 | 8.5e-3 |
//! | 80 | 17 | 1.2e-6 | 7.1e-7 | 3.9e-6 | 2.5e-3 | 2.1e-3 | 5.4e-3 |
//! | 120 | 21 | 8.6e-7 | 7.1e-7 | 2.0e-6 | 1.7e-3 | 1.4e-3 | 3.6e-3 |
//!
//! At N = 50 that is 1.5 µm (x), 0.06 µm (y) and 0.9 µm (z). The
//! regularisation (default 1e-9) changes none of these digits; 1e-3 would
//! raise them to ~1.5e-4.
//!
//! # Integration
//! Exact discretisation of the linear transformation system with the
//! forcing interpolated linearly over the step (details in
//! [`RhythmicDmp`]): one basis evaluation per step and leg, exact
//! homogeneous dynamics, stable for any dt (a skipped tick is one longer
//! step). Measured on the table's signal (RMSE/range, x, y, z):
//!
//! | scheme | dt = 1 ms | dt = 5 ms |
//! |---|---|---|
//! | exact, linear forcing (this module) | 6.1e-6, 9.6e-7, 2.3e-5 | 2.2e-5, 1.8e-5, 5.2e-5 |
//! | RK4, basis at start, mid and end phase | 6.1e-6, 6.4e-7, 2.3e-5 | 6.1e-6, 6.8e-7, 2.3e-5 |
//! | semi-implicit Euler | 1.7e-4, 1.5e-4, 3.8e-4 | 8.7e-4, 7.5e-4, 1.9e-3 |
//!
//! At the loop's 1 ms the exact scheme is as accurate as RK4 (the error is the
//! fit's) with a third of the basis evaluations and no step-size limit
//! (RK4 becomes unstable beyond ω·dt ≈ 0.22 with the default gains).
//!
//! The state is (y, ẏ): when ω changes, y and ẏ stay continuous (ÿ jumps).
//! g and r move through their filters, so a step in a target keeps y, ẏ and
//! ÿ continuous; [`RhythmicDmp::set_goal_immediately`] and
//! [`RhythmicDmp::set_amplitude_immediately`] bypass the filters (for
//! initialisation; mid-run they make ÿ jump). A phase reset
//! ([`GaitOscillator::set_phase`]) moves φ; the first step after it
//! interpolates the forcing from the old phase's value to the new one.
//!
//! # Sharing: one oscillator, two legs, six DMPs
//! [`GaitOscillator`] holds φ (left leg) and ω; the right leg's phase is
//! derived as φ + π ([`Leg::Right`]), never integrated, so the offset is
//! exact whatever ω does. [`GaitOscillator::advance`] returns a
//! [`PhaseStep`] carrying the step's coefficients (computed once per tick,
//! and only when ω·dt changes). Per leg the basis is evaluated once into a
//! fixed-size [`BasisActivation`] that the leg's three DMPs share; only the
//! kernels above 1e-16 of the nearest one are evaluated, which changes f̂
//! by at most 2(N − window)·1e-16·max|w_i| ([`VonMisesBasis`]).
//! [`BipedPrimitives`] packages this for the six DMPs.
//!
//! Measured with `cargo bench -p dmpwalk-benches --bench dmp` (criterion
//! medians, N = 50, 2-core Intel Xeon shared with other work, 2026-12-13):
//! one DMP step 15 ns, one basis evaluation 96 ns, the six-DMP biped tick
//! 283 ns (target ≤ 1 µs), 428 ns while ω changes every tick. The bench
//! also checks that a tick allocates nothing.
//!
//! # Learning and model files
//! [`learn`] fits one DMP per channel of a demonstration (any sample rate,
//! one cycle or several; period given, declared or found by [`estimate_period`]; see
//! [`learn`] for the procedure) into a [`LearnedModel`], which reads and writes a versioned,
//! human-readable TOML text ([`LearnedModel::to_toml_string`],
//! [`LearnedModel::from_toml_str`]; the runtime's `files` module reads and
//! writes the files).
//! Bad demonstrations are [`DemoError`]s naming the sample index; bad files
//! are [`ModelFileError`]s naming the line and column.
//!
//! # Example
//! ```
//! use dmpwalk_core::dmp::{
//!     learn, BipedPrimitives, DemoChannel, DmpParams, Formulation, Leg, LearnOptions, PeriodSpec,
//!     Axis,
//! };
//! use dmpwalk_core::leg::PerLeg;
//!
//! // One closed 1.4 s cycle of both feet at 200 Hz (here: a toy signal).
//! let times: Vec<f64> = (0..=280).map(|i| i as f64 / 200.0).collect();
//! let wave = |shift: f64, a: f64| -> Vec<f64> {
//!     times.iter().map(|t| a * (std::f64::consts::TAU * (t / 1.4 + shift)).sin()).collect()
//! };
//! let (lx, ly, lz) = (wave(0.0, 0.1), wave(0.25, 0.03), wave(0.1, 0.02));
//! let (rx, ry, rz) = (wave(0.5, 0.1), wave(0.75, 0.03), wave(0.6, 0.02));
//! let channels = [
//!     DemoChannel::for_leg("left_x", &lx, Leg::Left),
//!     DemoChannel::for_leg("left_y", &ly, Leg::Left),
//!     DemoChannel::for_leg("left_z", &lz, Leg::Left),
//!     DemoChannel::for_leg("right_x", &rx, Leg::Right),
//!     DemoChannel::for_leg("right_y", &ry, Leg::Right),
//!     DemoChannel::for_leg("right_z", &rz, Leg::Right),
//! ];
//! let formulation = Formulation::new(DmpParams::default())?;
//! let model = learn(&formulation, &times, &channels, PeriodSpec::SinglePeriod,
//!                   &LearnOptions::default())?;
//! let text = model.to_toml_string()?; // a file: dmpwalk_runtime::files::SaveFile
//!
//! let names = PerLeg {
//!     left: ["left_x", "left_y", "left_z"],
//!     right: ["right_x", "right_y", "right_z"],
//! };
//! let mut feet = BipedPrimitives::from_model(&model, names)?;
//! feet.settle_on_limit_cycle(0.001)?;      // start on the learned orbit
//! feet.dmp_mut(Leg::Left, Axis::X).set_amplitude(0.12)?; // longer steps
//! feet.oscillator_mut().set_period(1.2)?;   // faster
//! for _ in 0..1000 {
//!     let out = feet.tick(0.001)?;          // every millisecond
//!     let _left_x = out.get(Leg::Left, Axis::X).y;
//! }
//! # assert!(text.contains("format_version = 2"));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod basis;
mod biped;
mod canonical;
mod error;
mod learn;
mod model_file;
mod params;
pub(crate) mod period;
pub(crate) mod spline;
#[cfg(test)]
mod tests;
mod transform;

pub use basis::{BasisActivation, VonMisesBasis, KERNEL_CUTOFF};
pub use biped::{Axis, BipedError, BipedOutput, BipedPrimitives};
pub use canonical::{GaitOscillator, Leg, PhaseStep};
pub use error::{ModulationError, StepError};
pub use learn::{
    learn, learn_detailed, DemoChannel, DemoError, LearnOptions, LearnedSpan, PeriodSource,
    PeriodSpec,
};
pub use model_file::{
    DemonstrationSet, LearnedModel, LearnedPrimitive, ModelDocument, ModelError, ModelFileError,
    Provenance, TextLocation, FORMAT_VERSION, READABLE_VERSIONS,
};
pub use params::{DmpParams, Formulation, ParamsError, MAX_BASIS};
pub use period::{estimate_period, PeriodEstimate, PeriodSearch, RecordKind};
pub use transform::{DmpError, DmpOutput, RhythmicDmp, MAX_SETTLE_STEPS};
