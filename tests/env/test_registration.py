"""``TrackedVehicle-v0`` is registered whether Gymnasium is imported before or after ``tracked_env``, and
``import tracked_env`` alone does not load Gymnasium."""
import subprocess
import sys

import pytest

MAKE = ("e = gym.make('TrackedVehicle-v0', terrain='flat_rigid'); print(e.reset(seed=0)[0].shape); "
        "v = gym.make_vec('TrackedVehicle-v0', num_envs=4, terrain='flat_rigid'); "
        "print(type(v).__name__, v.reset(seed=0)[0].shape)")

ORDERS = {
    "tracked_env first": "import sys, tracked_env; assert 'gymnasium' not in sys.modules; import gymnasium as gym; ",
    "gymnasium first": "import gymnasium as gym; import tracked_env; ",
    "gymnasium submodule first": "import tracked_env; from gymnasium import spaces; import gymnasium as gym; ",
}


def _run(code: str) -> str:
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    return r.stdout


@pytest.mark.parametrize("order", list(ORDERS))
def test_make_and_make_vec_in_either_import_order(order):
    out = _run(ORDERS[order] + MAKE)
    assert "(37,)" in out and "TrackedVectorEnv (4, 37)" in out


def test_make_by_module_path_and_the_finder_leaves_no_trace():
    out = _run("import sys, gymnasium as gym; e = gym.make('tracked_env:TrackedVehicle-v0', terrain='flat_rigid'); "
               "print(e.reset(seed=0)[0].shape); import tracked_env.registration as R; "
               "print(R._FINDER in sys.meta_path, type(sys.modules['gymnasium'].__loader__).__name__)")
    assert "(37,)" in out and "False" in out
    out = _run("import sys, tracked_env, tracked_env.registration as R; a = R._FINDER in sys.meta_path; "
               "import gymnasium; print(a, R._FINDER in sys.meta_path, 'TrackedVehicle-v0' in gymnasium.registry, "
               "gymnasium.__spec__.name)")
    assert out.split() == ["True", "False", "True", "gymnasium"]
