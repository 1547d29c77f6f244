//! The controller stack built from a config: the robot model, the gait model and the
//! controller. `dmpwalk hil`, `dmpwalk run` and `dmpwalk check-config` build it the same way.

use dmpwalk_core::control::{gait_model, Controller, ControllerError};
use dmpwalk_core::dmp::ModelDocument;
use dmpwalk_core::gait::model::GaitModel;
use dmpwalk_core::robot::RobotModel;

use crate::config::Config;
use crate::files::LoadFile;

/// The gait model `config` asks for: its `gait.model` file (one demonstration's model or a
/// multi-demonstration one), read here, or the DMPs learned from the reference pattern's
/// demonstration.
pub fn load_gait_model(config: &Config, robot: &RobotModel) -> Result<GaitModel, ControllerError> {
    let learned = match &config.gait.model {
        Some(path) => {
            Some(
                ModelDocument::load(path).map_err(|source| ControllerError::ModelFile {
                    file: config.file.display().to_string(),
                    source,
                })?,
            )
        }
        None => None,
    };
    gait_model(&config.settings(), robot, learned)
}

/// The controller `config` describes, for `robot`.
pub fn build_controller(
    config: &Config,
    robot: &RobotModel,
) -> Result<Controller, ControllerError> {
    let model = load_gait_model(config, robot)?;
    Controller::new(&config.settings(), robot, &model)
}
