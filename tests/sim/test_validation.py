"""The simulator against independent references on all five soils (issue 12, item 4; the table of
``python -m tracked_env.validate``): static sinkage against the fine-grid string-on-Bekker solve of
``tracked_env.string_reference`` (flat shoes of the model's pitch, at the model's own static tension and
wheel loads), 10 %; the rut of a tow at 1 m/s against the steadily moving string, 25 %; the compaction part
of the towed resistance against Bekker's compaction resistance of that reference rut, 25 %; thrust against
Wong's formula at slips >= 0.1, 10 %.

The targets are the issue's.  Where the default model (6 points per span, the presets' 5 cm soil grid)
misses one, the case is a strict xfail with the measured figure in its reason, so it fails the day it starts
to pass; the README's validation section gives the measured table and the reasons (the 6-point spans do
not resolve the track's decay length next to the wheels, ``benchmarks/mesh.py``)."""
import functools

import pytest

from tracked_env import validate

SOILS = ("dry_sand", "sandy_loam", "clayey_soil", "lete_sand", "snow")


@functools.lru_cache(maxsize=None)
def _row(soil):
    return validate.run([soil])[0]


def _cases(misses, at_limit=()):
    """Every soil; a miss as a strict xfail with its figure, one measured at the tolerance itself (``at_limit``)
    as a non-strict one (it may pass or miss by a rounding on another machine)."""
    return [pytest.param(s, marks=pytest.mark.xfail(strict=s not in at_limit, reason=misses[s])) if s in misses
            else s for s in SOILS]


# measured on the ride-calibrated vehicle of issue 13 (2.12 m contact, 0.232 m tracks, trimmed preloads, the
# 2500 N m/rad first bar) with Wong's k_u = k_0 + A_u z_u in the model and in the moving string alike, on issue
# 14's soil memory after its review (each node's own ground velocity, the record kept where the soil is under
# the track, the rut's exit write; ``python -m tracked_env.validate``).  Sandy loam's static sinkage sits at
# the tolerance (+10.02 %); LETE sand's (+6.0 %) and sandy loam's compaction (+23.2 %) now pass
STATIC_MISSES = {"sandy_loam": "measured +10.0 %", "clayey_soil": "measured +22.0 %"}
THRUST_MISSES = {}
RUT_MISSES = {"dry_sand": "measured +36.3 %", "sandy_loam": "measured +50.3 %", "clayey_soil": "measured +82.5 %",
              "lete_sand": "measured +34.6 %"}
COMPACTION_MISSES = {"dry_sand": "measured +35.3 %", "lete_sand": "measured +590 %", "snow": "measured +29.8 %"}


@pytest.mark.parametrize("soil", SOILS)
def test_contact_forces_carry_the_weight_at_rest(soil):
    assert abs(_row(soil)["force_balance"]) < 5e-3


@pytest.mark.parametrize("soil", _cases(STATIC_MISSES, at_limit=("sandy_loam",)))
def test_static_mean_sinkage_against_the_string_on_bekker_reference(soil):
    r = _row(soil)
    assert r["sinkage_sim_m"] == pytest.approx(r["sinkage_ref_m"], rel=0.10)


@pytest.mark.parametrize("soil", _cases(THRUST_MISSES))
def test_thrust_against_wong_at_slips_from_0_1(soil):
    r = _row(soil)
    for i, fs, fw in zip(validate.SLIPS, r["thrust_sim_n"], r["thrust_wong_n"]):
        if i >= 0.1:
            assert fs == pytest.approx(fw, rel=0.10), i


@pytest.mark.parametrize("soil", _cases(RUT_MISSES))
def test_rut_of_a_tow_against_the_moving_string(soil):
    r = _row(soil)
    assert r["rut_m"] == pytest.approx(r["rut_ref_m"], rel=0.25)


@pytest.mark.parametrize("soil", _cases(COMPACTION_MISSES))
def test_compaction_resistance_against_bekker_of_the_reference_rut(soil):
    r = _row(soil)
    assert r["compaction_sim_n"] == pytest.approx(r["rc_bekker_ref_rut_n"], rel=0.25)
