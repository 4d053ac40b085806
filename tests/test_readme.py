"""The README's figures that come from code tables are the code's tables."""
from pathlib import Path

from tracked_env.observation import markdown_table

README = Path(__file__).resolve().parents[1] / "README.md"


def test_readme_observation_table_is_the_layout_table():
    text = README.read_text()
    table = markdown_table()
    assert table in text, "README's observation table differs from tracked_env.observation.markdown_table()"
