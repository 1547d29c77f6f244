//! The controller's state: an enum inside the controller, matched exhaustively; it becomes the
//! wire's `u32` (`ipc_schema::controller_state`) only where a sample is filled.

use ipc_schema::{controller_state, safe_stop_reason};

/// Where the controller is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ControllerState {
    /// Waiting for the first sensor sample.
    Waiting,
    /// Moving from the initial pose into the standing pose.
    StandUp,
    /// Standing.
    Stand,
    /// Walking, amplitudes ramping up.
    Start,
    /// Walking.
    Walk,
    /// Walking, amplitudes ramping down to the stance.
    Stop,
    /// No fresh sensor samples: no motion targets until they return.
    LinkLost,
    /// A fault stopped the walk: the stop ramp, then the stance held, until an operator starts
    /// again ([`SafeStopReason`] says why).
    SafeStop,
}

impl ControllerState {
    /// Every state, in the wire's order.
    pub const ALL: [ControllerState; 8] = [
        ControllerState::Waiting,
        ControllerState::StandUp,
        ControllerState::Stand,
        ControllerState::Start,
        ControllerState::Walk,
        ControllerState::Stop,
        ControllerState::LinkLost,
        ControllerState::SafeStop,
    ];

    /// The wire's value (`ipc_schema::controller_state`).
    pub const fn wire(self) -> u32 {
        match self {
            ControllerState::Waiting => controller_state::WAITING,
            ControllerState::StandUp => controller_state::STAND_UP,
            ControllerState::Stand => controller_state::STAND,
            ControllerState::Start => controller_state::START,
            ControllerState::Walk => controller_state::WALK,
            ControllerState::Stop => controller_state::STOP,
            ControllerState::LinkLost => controller_state::LINK_LOST,
            ControllerState::SafeStop => controller_state::SAFE_STOP,
        }
    }

    /// The state of a wire value, if it is one.
    pub fn from_wire(value: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|s| s.wire() == value)
    }

    /// The short lower-case name (`"walk"`, `"safe-stop"`, …), as on the wire.
    pub fn name(self) -> &'static str {
        ipc_schema::controller_state_name(self.wire())
    }

    /// Whether the feet follow the DMPs: starting, walking or stopping.
    pub const fn is_walking(self) -> bool {
        match self {
            ControllerState::Start | ControllerState::Walk | ControllerState::Stop => true,
            ControllerState::Waiting
            | ControllerState::StandUp
            | ControllerState::Stand
            | ControllerState::LinkLost
            | ControllerState::SafeStop => false,
        }
    }
}

/// Why the walk came to a safe stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SafeStopReason {
    /// The sensor stream stopped for longer than the ride-through bound.
    LinkGap,
    /// A swing foot found no ground within the ground adaptation's search depth.
    NoGround,
    /// The DMPs refused a step (a non-finite state).
    DmpFault,
}

impl SafeStopReason {
    /// The wire's value (`ipc_schema::safe_stop_reason`).
    pub const fn wire(self) -> u32 {
        match self {
            SafeStopReason::LinkGap => safe_stop_reason::LINK_GAP,
            SafeStopReason::NoGround => safe_stop_reason::NO_GROUND,
            SafeStopReason::DmpFault => safe_stop_reason::DMP_FAULT,
        }
    }

    /// The wire's value of the last safe stop's reason (`NONE` before the first).
    pub const fn wire_of(reason: Option<SafeStopReason>) -> u32 {
        match reason {
            Some(r) => r.wire(),
            None => safe_stop_reason::NONE,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_state_round_trips_the_wire_with_its_name() {
        for s in ControllerState::ALL {
            assert_eq!(ControllerState::from_wire(s.wire()), Some(s));
            assert_ne!(s.name(), "unknown", "{s:?}");
        }
        assert_eq!(ControllerState::from_wire(99), None);
        let walking: Vec<_> = ControllerState::ALL
            .into_iter()
            .filter(|s| s.is_walking())
            .collect();
        assert_eq!(
            walking,
            [
                ControllerState::Start,
                ControllerState::Walk,
                ControllerState::Stop
            ]
        );
    }
}
