//! The walking controller of `configs/walk.toml` after start-up, and a kinematic stand-in for the
//! robot on flat ground that feeds it plausible sensor samples without a simulator.
//!
//! Shared by the tick benchmark (`benches/tick.rs`), the allocation test
//! (`tests/alloc_free.rs`) and the runtime's loop tests (`controller/runtime/tests/gaps.rs`, which
//! drive the whole loop with the stand-in behind a scripted port), each including this file by
//! path, so that all of them see the same ticks.
//!
//! The stand-in is a perfect servo on level ground: each sample's joints are the previous
//! command's setpoints, the pelvis is upright at a fixed height, and a foot is in contact while
//! its sole (forward kinematics of those joints) is within 1 mm of the level it stood on, each
//! new contact counting one touchdown. That is what the walk's impact-triggered ground
//! adaptation needs to see level ground (no adjustment, no safe stop).

use std::path::Path;

use dmpwalk_core::control::Controller;
use dmpwalk_core::ik::LegKinematics;
use dmpwalk_core::leg::{Leg, PerLeg};
use dmpwalk_core::robot::RobotModel;
use dmpwalk_core::state::ControllerState;
use dmpwalk_runtime::config::Config;
use dmpwalk_runtime::files::LoadFile;
use dmpwalk_runtime::stack::build_controller;
use ipc_schema::{
    gait_request_kind, CommandSample, GaitRequest, SensorSample, LEG_JOINTS, SCHEMA_VERSION,
};

/// A sole within this of the ground level is in contact (m).
const CONTACT_BAND: f64 = 1e-3;

/// `rel` in the repository, from whichever of its crates includes this file.
fn repo_file(rel: &str) -> std::path::PathBuf {
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    here.ancestors()
        .map(|d| d.join(rel))
        .find(|f| f.exists())
        .unwrap_or_else(|| panic!("{rel} not found above {}", here.display()))
}

/// The kinematic stand-in robot: a perfect servo on level ground.
pub struct StandIn {
    /// The sample the controller answers next (or answered last).
    pub sample: SensorSample,
    /// The control period (s).
    pub dt: f64,
    kin: LegKinematics,
    /// Sole height of each foot on the ground, in the pelvis frame (m).
    ground: Option<PerLeg<f64>>,
    /// The robot's weight (N).
    weight: f64,
}

/// The walking controller with its stand-in robot.
pub struct Walking {
    /// The controller, in the WALK state after [`Walking::new`].
    pub controller: Controller,
    /// The robot, whose `sample` the controller answers next (or answered last).
    pub robot: StandIn,
    /// The controller's last command.
    pub cmd: CommandSample,
    /// Ticks from the first one to the WALK state.
    pub ticks_to_walk: u64,
}

impl Walking {
    /// Builds the controller of `configs/walk.toml`, stands it up, starts the walk (the config's
    /// script starts at 2 s; a START request is sent as well) and ticks one more second into
    /// the walk. Panics if it is not walking within 60 s of ticks.
    pub fn new() -> Self {
        let file = repo_file("configs/walk.toml");
        Self::with_config(Config::load(&file).expect("configs/walk.toml loads"))
    }

    /// As [`Walking::new`] with `configs/walk_feedback.toml` and every one of its feedback terms
    /// switched on (the same walk; the costliest tick).
    pub fn with_all_feedback() -> Self {
        let file = repo_file("configs/walk_feedback.toml");
        let text = std::fs::read_to_string(&file).expect("configs/walk_feedback.toml reads");
        let at = text
            .find("[feedback.")
            .expect("walk_feedback.toml has [feedback]");
        let terms = text[at..].replace("enabled = false", "enabled = true");
        assert_eq!(
            terms.matches("enabled = true").count(),
            4,
            "the four feedback terms"
        );
        let on = format!("{}{terms}", &text[..at]);
        Self::with_config(Config::from_toml_str(&on, &file).expect("walk_feedback.toml loads"))
    }

    /// As [`Walking::new`] with another controller config.
    pub fn with_config(config: Config) -> Self {
        let robot = RobotModel::load(&config.robot).expect("the robot model loads");
        let controller = build_controller(&config, &robot).expect("the walk controller builds");
        let mut sample = SensorSample::zeroed();
        sample.schema_version = SCHEMA_VERSION;
        sample.pelvis_orientation = [1.0, 0.0, 0.0, 0.0];
        sample.pelvis_position = [0.0, 0.0, config.stance.hip_height];
        sample.applied_cmd_seq = u64::MAX;
        sample.touchdown_seq = [u64::MAX; 2];
        sample.foot_contact = [1, 1];
        let mut w = Self {
            controller,
            robot: StandIn {
                sample,
                dt: config.period(),
                kin: LegKinematics::new(&robot),
                ground: None,
                weight: robot.total_mass() * 9.81,
            },
            cmd: CommandSample::zeroed(),
            ticks_to_walk: 0,
        };
        w.start_walking();
        w
    }

    fn start_walking(&mut self) {
        let mut start = GaitRequest::zeroed();
        start.id = 1;
        start.kind = gait_request_kind::START;
        for k in 0..60_000 {
            self.world();
            self.tick();
            if self.controller.state() == ControllerState::Stand {
                self.controller.handle_request(&start);
            }
            if self.controller.state() == ControllerState::Walk {
                self.ticks_to_walk = k + 1;
                for _ in 0..1000 {
                    self.world();
                    self.tick();
                }
                assert_eq!(
                    self.controller.state(),
                    ControllerState::Walk,
                    "the walk stopped a second after it started"
                );
                return;
            }
        }
        panic!(
            "the walk controller is not walking after 60 s of ticks (state {})",
            self.controller.state().name()
        );
    }

    /// The next sample: the previous command reached, contacts on level ground.
    #[inline]
    pub fn world(&mut self) {
        let walking = self.controller.state().is_walking();
        self.robot.step(&self.cmd, walking);
    }

    /// One controller tick on the current sample.
    #[inline]
    pub fn tick(&mut self) {
        self.controller.tick(
            std::hint::black_box(&self.robot.sample),
            self.robot.dt,
            &mut self.cmd,
        );
    }
}

impl StandIn {
    /// The next sample, one period on: `cmd` reached, contacts on level ground (found where the
    /// feet stand while the controller is not `walking`).
    #[inline]
    pub fn step(&mut self, cmd: &CommandSample, walking: bool) {
        let s = &mut self.sample;
        s.seq += 1;
        s.time += self.dt;
        s.q = cmd.q_des;
        s.qd = cmd.qd_des;
        s.applied_cmd_seq = cmd.seq;
        let sole = PerLeg::from_fn(|leg| {
            let o = leg.joint_offset();
            let q: [f64; LEG_JOINTS] = core::array::from_fn(|j| s.q[o + j]);
            self.kin.fk(leg, &q).sole[2]
        });
        if !walking {
            // Standing (or standing up): both feet are on the ground, which is where they are;
            // where they end up is the level the walk starts on.
            self.ground = Some(sole);
            s.foot_contact = [1, 1];
            return;
        }
        let ground = self.ground.unwrap_or(sole);
        for leg in Leg::BOTH {
            let i = leg.index();
            let contact = sole[leg] <= ground[leg] + CONTACT_BAND;
            if contact && s.foot_contact[i] == 0 {
                s.touchdown_count[i] += 1;
                s.touchdown_seq[i] = s.seq;
            }
            s.foot_contact[i] = u32::from(contact);
        }
        // The body's weight on the feet in contact, each sole loaded evenly at its corners (the
        // centre of pressure at the sole's centre): what the feedback's load shares and centres
        // of pressure read.
        let on = s.foot_contact.iter().filter(|&&c| c == 1).count().max(1) as f64;
        for leg in 0..2 {
            let f = if s.foot_contact[leg] == 1 {
                self.weight / on
            } else {
                0.0
            };
            s.foot_force[leg] = f;
            s.foot_corner_force[4 * leg..4 * leg + 4].fill(0.25 * f);
        }
    }
}
