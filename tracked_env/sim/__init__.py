"""The simulator: numba kernels on flat arrays (batch first) and a thin Python owner of those arrays.

No Gymnasium in here, and this package's ``__init__`` imports nothing, so the light modules (``layout``,
``state``) can be imported without compiling or loading the kernels.  The owner of the arrays is
``tracked_env.sim.simulator.Simulator`` (with ``TerrainBank``); the substep is composed in
``tracked_env.sim.step`` from the phase kernels:

| phase | module |
|---|---|
| running gear and actuators | ``running_gear`` |
| track geometry, tension and span equilibrium | ``track`` |
| soil / pad contact, node forces and multi-pass update | ``contact`` (scalar soil laws in ``soil``, tiles in ``state``) |
| drive (sprockets, driver, engine map) and path following | ``driver`` |
| hull (external loads, Schur-complement solve, integration) | ``hull`` |
| seat point and ISO 2631-1 filters | ``seat`` |
"""
