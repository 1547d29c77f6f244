//! dmpwalk's runtime: everything between the pure cores (`dmpwalk-core`) and the robot.
//!
//! | module | what |
//! |---|---|
//! | [`config`] | the controller's config file, parsed strictly and validated once |
//! | [`files`] | the robot model, learned models and demonstrations read from and written to files |
//! | [`run`] | the 1 kHz loop: receive the newest sensor sample, tick, send the command |
//! | [`rt`] | clocks, the deadline pacer, loop statistics, the realtime set-up (SCHED_FIFO, mlockall, pinning) |
//! | [`sample_check`] | the validation of every sensor sample before the controller sees it |
//! | [`ipc`] | the iceoryx2 ports of the controller and the operator |
//! | [`telemetry`] | the per-tick record out of the loop through a lock-free ring, into CSV and MCAP |
//! | [`hil`] | `dmpwalk hil`: the sim host and the controller as two processes |
//! | [`daemon`] | `dmpwalk run`: the controller as a service (signals, reloads, systemd) |
//! | [`notify`] | systemd notifications and the status line |
//! | [`signals`] | the termination flag of `hil` |
//! | [`stack`] | the controller stack (robot, gait model, controller) built from a config |
//!
//! ```no_run
//! use dmpwalk_runtime::config::{Config, Pacing};
//! use dmpwalk_runtime::hil::{run_hil, HilOptions};
//! use dmpwalk_runtime::telemetry::TelemetryFormats;
//!
//! let config = Config::load("configs/walk.toml".as_ref())?;
//! let opts = HilOptions {
//!     duration: 20.0,
//!     pacing: Pacing::Lockstep,
//!     service_prefix: None,
//!     out: None,
//!     telemetry: TelemetryFormats::NONE,
//!     sim_args: Vec::new(),
//! };
//! let summary = run_hil(&config, &opts)?;
//! println!("{} m walked, digest {}", summary.walk.distance, summary.trajectory_digest);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod config;
pub mod daemon;
pub mod files;
pub mod hil;
pub mod ipc;
pub mod notify;
pub mod rt;
pub mod run;
pub mod sample_check;
pub mod signals;
pub mod stack;
pub mod telemetry;
