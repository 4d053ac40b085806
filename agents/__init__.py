"""Controllers and evaluation (passive, skyhook, SB3 agents) share one ``predict`` interface.

This package is filled by the baselines/training issue; the simulator core does not depend on it."""
