"""ISO 2631-1 weightings and metrics."""
import math

import numpy as np
import pytest

from tracked_env import comfort as C

F = np.array([0.5, 0.63, 0.8, 1, 1.25, 1.6, 2, 2.5, 3.15, 4, 5, 6.3, 8, 10, 12.5, 16, 20, 25, 31.5, 40, 50, 63, 80])
# ISO 2631-1:1997 Table 3, weighting factors x 1000 (one-third-octave band centres)
TABLE = {
    "Wk": [418, 459, 477, 482, 484, 494, 531, 631, 804, 967, 1039, 1054, 1036, 988, 902, 768, 636, 513, 405, 314,
           246, 186, 132],
    "Wd": [853, 944, 992, 1011, 1008, 968, 890, 776, 642, 512, 409, 323, 253, 202, 161, 125, 100, 80.0, 63.2, 49.4,
           38.8, 29.5, 21.1],
}


@pytest.mark.parametrize("name", sorted(TABLE))
def test_analog_weighting_matches_the_standards_table_within_2_percent(name):
    h = np.abs(C.response(name, F))
    np.testing.assert_allclose(h, np.array(TABLE[name]) / 1000, rtol=0.02)


@pytest.mark.parametrize("name", ["Wk", "Wd", "We", "Wc", "Wj"])
def test_digital_filters_follow_the_analog_response_to_80_hz_at_1_khz(name):
    """Per-section pre-warped bilinear transform at 1 kHz: within 1.5 % of the analog magnitude, 0.5-80 Hz."""
    h = np.abs(C.response(name, F))
    d = np.abs(C.digital_response(name, F, 1000.0))
    assert np.max(np.abs(d / h - 1)) < 0.015


def test_wf_digital_follows_analog_in_its_band():
    f = np.array([0.1, 0.2, 0.315, 0.5])
    h, d = np.abs(C.response("Wf", f)), np.abs(C.digital_response("Wf", f, 1000.0))
    assert np.max(np.abs(d / h - 1)) < 0.01


@pytest.mark.parametrize("name, f", [("Wk", 1.0), ("Wk", 6.3), ("Wd", 2.0), ("We", 1.0), ("Wk", 40.0)])
def test_a_w_of_a_unit_sinusoid_is_gain_over_root_two(name, f):
    fs = 1000.0
    t = np.arange(0, 60.0, 1 / fs)
    y = C.weight(np.sin(2 * np.pi * f * t), fs, name)
    steady = y[int(20 * fs):]                 # transients of the 0.4 Hz high-pass gone
    assert C.a_w(steady) == pytest.approx(abs(C.response(name, f)) / math.sqrt(2), rel=0.01)


def test_streaming_equals_offline():
    rng = np.random.default_rng(0)
    x = rng.normal(size=5000)
    for name in ("Wk", "Wd", "We"):
        coef = C.sos(name, 1000.0)
        st = np.zeros((coef.shape[0], 2))
        y = np.empty_like(x)
        C.sos_run(coef, st, x, y)
        np.testing.assert_allclose(y, C.weight(x, 1000.0, name), rtol=1e-10, atol=1e-12)


def test_kernel_filters_equal_offline_weighting_of_the_seat_signal():
    from tracked_env.sim.simulator import Simulator
    from tracked_env.sim import layout as L
    import terrains
    t = terrains.make("rigid_rough", np.random.default_rng(0), length_m=60.0)
    sim = Simulator(t, dt=1e-3)                 # compared with the offline weighting at 1 kHz
    sim.place(x=0.0, speed=3.0)
    sim.command(speed=3.0)
    raw, filt = [], []
    for _ in range(3000):
        sim.step(n_substeps=1)
        raw.append(sim.out[0, L.OT.seat_acc + 2])
        filt.append(sim.out[0, L.OT.iso_aw + 2])
    np.testing.assert_allclose(filt, C.weight(np.array(raw), 1000.0, "Wk"), rtol=1e-9, atol=1e-9)


def test_metrics_of_known_signals():
    fs = 100.0
    x = np.ones(1000)
    assert C.a_w(x) == pytest.approx(1.0)
    assert C.vdv(x, fs) == pytest.approx(10.0 ** 0.25)            # (1^4 * 10 s)^(1/4)
    assert C.crest_factor(x) == pytest.approx(1.0)
    burst = np.zeros(1000)
    burst[500:550] = 2.0
    assert C.mtvv(burst, fs) == pytest.approx(math.sqrt(4 * 50 / 100))
    assert C.vibration_total_value({"z": 0.3, "x": 0.4}) == pytest.approx(0.5)
    assert C.vibration_total_value({"pitch": 1.0}) == pytest.approx(0.40)
    assert C.comfort_category(0.2) == "not uncomfortable"
    assert C.comfort_category(1.2) == "uncomfortable"
    assert C.comfort_category(3.0) == "extremely uncomfortable"


def test_bad_input():
    with pytest.raises(ValueError, match="weighting"):
        C.response("Wz", 1.0)
    with pytest.raises(ValueError, match="fs"):
        C.sos("Wk", 0.0)
    with pytest.raises(ValueError, match="non-finite"):
        C.weight(np.array([1.0, np.nan]), 100.0, "Wk")
