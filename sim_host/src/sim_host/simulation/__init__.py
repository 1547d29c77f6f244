"""The simulated biped and its world (no IPC, no pacing): see :mod:`sim_host` for the layers."""
