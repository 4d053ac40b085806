"""Named soils.  Bekker and Janosi-Hanamoto values in SI units.

n, k_c, k_phi, c, phi: J. Y. Wong, *Theory of Ground Vehicles*, 4th ed., Table 2.3 (from Bekker and Wong);
converted from kN/m^(n+1), kN/m^(n+2), kPa and degrees.  K (shear deformation modulus) is not in that
table; Wong, Sec. 2.4, gives typical values: about 1 cm for firm sandy terrain, 2.5 cm for loose sand and
for undisturbed fresh snow, 0.6 cm for clay at maximum compaction; for LETE sand Table 2.3's source
(Wong 1989) gives 1.2 cm.  The unload/reload stiffness k_unload follows Wong's repetitive-loading
measurements (Sec. 2.3, k_u = k_0 + A_u z_max, a few 10^7 Pa/m at the sinkages met here), taken constant:
5e7 Pa/m (2e7 for snow).  That is 10-20x the slope n p / z of the virgin curve at road-wheel pressures for
the soft soils but only ~5x for the stiff LETE sand, where the elastic part p / k_u is a third of the rut;
a stiffer line needs a smaller step than 1 ms (at 2e8 Pa/m the wheels chatter and ratchet into the soil).

``rigid`` is pavement: a stiff, damped penalty on the rubber track pads (k_phi = 5e7 Pa/m: 1-2 mm pad
compression under a road wheel), friction coefficient tan(phi) = 0.8 for rubber pads on dry asphalt, and a
pad shear compliance K = 5 mm.
"""
from __future__ import annotations

import math

from tracked_env.params import SoilParams

SOILS: dict[str, SoilParams] = {
    "dry_sand": SoilParams.from_wong("dry_sand", 1.1, 0.99, 1528.43, 1.04, 28.0, 0.025),
    "sandy_loam": SoilParams.from_wong("sandy_loam", 0.7, 5.27, 1515.04, 1.72, 29.0, 0.025),
    "clayey_soil": SoilParams.from_wong("clayey_soil", 0.5, 13.19, 692.15, 4.14, 13.0, 0.01),
    "lete_sand": SoilParams.from_wong("lete_sand", 0.79, 102.0, 5301.0, 1.3, 31.1, 0.012),
    "snow": SoilParams.from_wong("snow", 1.6, 4.37, 196.72, 1.03, 19.7, 0.025, k_unload=2e7),
    "rigid": SoilParams(n=1.0, k_c=0.0, k_phi=5e7, c=0.0, phi=math.atan(0.8), K=0.005, k_unload=5e7,
                        damping=1.5e5, rigid=True, name="rigid"),
}


def get_soil(name_or_params: "str | SoilParams") -> SoilParams:
    """A soil by name (one of ``SOILS``) or the SoilParams given."""
    if isinstance(name_or_params, SoilParams):
        return name_or_params
    if name_or_params not in SOILS:
        raise ValueError(f"soil = {name_or_params!r} is not a known soil; valid names: {sorted(SOILS)}")
    return SOILS[name_or_params]
