"""dmpwalk's MuJoCo sim host: the biped's stand-in hardware interface over iceoryx2.

The package is split by layer; a layer imports only from the layers above it in this list
(``tests/test_layers.py`` checks it):

- :mod:`sim_host.wire`: the wire's ctypes mirror, generated from the Rust crate (``make wire``):
  the data contract every layer speaks (the simulation fills its ``SensorSample`` in place).
- :mod:`sim_host.simulation`: the simulated robot and its world: robot.toml and the sim config
  (``robot``, ``robot_limits``, generated, ``config``, ``strict_toml``), the MJCF (``model``),
  terrain, pushes, touchdown detection, the sole load cells and the stepped robot (``plant``);
  ``kinematics`` serves forward kinematics to the Rust tests.
- :mod:`sim_host.host`: the protocol with the controller: the iceoryx2 link (``ipc``) and the
  lockstep/realtime stepping loop (``loop``); ``python -m sim_host`` (``__main__``) runs it.
- :mod:`sim_host.bench`: benchmark modes (``--echo``, ``--sim-alone``) and a stand-in
  controller in Python.
- :mod:`sim_host.figures`: figures and offscreen rendering of recorded runs
  (``python -m sim_host.figures``, ``sim_host.figures.render``, ``sim_host.figures.robustness``).
- :mod:`sim_host.lab`: the trial runner's Ray executor (``python -m sim_host.lab.ray_sweep``).
"""
