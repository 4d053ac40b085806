"""The command-line jobs run end to end in a subprocess."""
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_obstacle_job_writes_plot_and_json(tmp_path):
    r = subprocess.run([sys.executable, "train.py", "obstacle", "--out", str(tmp_path)], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "pitch.png").stat().st_size > 5000
    data = json.loads((tmp_path / "obstacle_course.json").read_text())
    assert len(data["pitch_rad"]) > 100 and not data["diverged"]


def test_validate_prints_the_table(tmp_path):
    out = tmp_path / "v.json"
    r = subprocess.run([sys.executable, "-m", "tracked_env.validate", "--soils", "snow", "--json", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "| snow | static mean sinkage" in r.stdout and "catenary" in r.stdout
    assert json.loads(out.read_text())["rows"][0]["soil"] == "snow"


def test_bad_cli_input_is_a_message_not_a_traceback():
    r = subprocess.run([sys.executable, "train.py", "obstacle", "--speed", "-3"], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "speed_mps" in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run([sys.executable, "-m", "tracked_env.validate", "--soils", "mud"], cwd=ROOT,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "mud" in r.stderr and "Traceback" not in r.stderr
