//! dmpwalk's runtime: everything between the pure cores (`dmpwalk-core`) and the robot.
//!
//! | module | what |
//! |---|---|
//! | [`config`] | the controller's config file, parsed strictly and validated once |
//! | [`files`] | the robot model, learned models and demonstrations read from and written to files |
//! | [`control_loop`] | the 1 kHz loop: receive the newest sensor sample, tick, send the command |
//! | [`frames`] | the loop's ticks: one frame source per pacing mode (lockstep, realtime) |
//! | [`rt`] | the injectable clock, the deadline pacer, loop statistics, the realtime set-up (SCHED_FIFO, mlockall, pinning) |
//! | [`sample_check`] | the validation of every sensor sample before the controller sees it |
//! | [`ipc`] | the iceoryx2 ports of the controller and the operator, and the operator's refusal messages |
//! | [`telemetry`] | the per-tick record out of the loop through a lock-free ring, into CSV and MCAP |
//! | [`hil`] | `dmpwalk hil`: the sim host and the controller as two processes |
//! | [`daemon`] | `dmpwalk run`: the controller as a service (signals, reloads, systemd) |
//! | [`notify`] | systemd notifications and the status line |
//! | [`signals`] | the termination flag of `hil` |
//! | [`stack`] | the controller stack (robot, learned gait, controller) built from a config |
//!
//! The stack of `dmpwalk hil` and `dmpwalk run`, built from the committed walking config and
//! ticked once on a sample of a robot lying flat (`hil::run_hil` runs it against the sim host):
//!
//! ```
//! use dmpwalk_core::robot::RobotModel;
//! use dmpwalk_runtime::config::Config;
//! use dmpwalk_runtime::files::LoadFile;
//! use dmpwalk_runtime::stack::build_controller;
//! use ipc_schema::{CommandSample, SensorSample};
//!
//! let file = concat!(env!("CARGO_MANIFEST_DIR"), "/../../configs/walk.toml");
//! let config = Config::load(file.as_ref())?;
//! let robot = RobotModel::load(&config.robot)?;
//! let mut controller = build_controller(&config, &robot)?;
//! let mut sample = SensorSample::zeroed();
//! sample.pelvis_orientation = [1.0, 0.0, 0.0, 0.0];
//! let mut command = CommandSample::zeroed();
//! controller.tick(&sample, config.period(), &mut command);
//! assert!(command.q_des.iter().all(|q| q.is_finite()));
//! assert_eq!(controller.state().name(), "stand-up");
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod config;
pub mod control_loop;
pub mod daemon;
pub mod files;
pub mod frames;
pub mod hil;
pub mod ipc;
pub mod notify;
pub mod rt;
pub mod sample_check;
pub mod signals;
pub mod stack;
pub mod telemetry;
