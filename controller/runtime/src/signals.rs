//! Termination signals: SIGTERM and SIGINT set a flag the loop polls each tick (iceoryx2's own
//! signal handling is disabled on every node, so the two never fight).

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// Registers SIGTERM and SIGINT to set a flag, and returns it.
pub fn termination_flag() -> Arc<AtomicBool> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        // Registration fails only for forbidden signals (SIGKILL, SIGSTOP), not these.
        let _ = signal_hook::flag::register(sig, Arc::clone(&flag));
    }
    flag
}
