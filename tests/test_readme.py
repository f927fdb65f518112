"""The README's results tables are exactly what scripts/readme_tables.py writes from assets/."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "scripts" / "readme_tables.py"


def check(readme: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), "--check", "--readme", str(readme)],
                          capture_output=True, text=True)


def test_readme_tables_equal_the_generated_ones():
    r = check(ROOT / "README.md")
    assert r.returncode == 0, r.stderr
    text = (ROOT / "README.md").read_text()
    for name in ("organism", "organism_mjx", "throughput", "time_to_target", "maze", "bicycle", "whipple", "render", "baselines_maze",
                 "baselines_organism", "baselines_brax"):
        assert f"<!-- generated: {name} -->" in text, f"README lost its {name} table"


def test_a_hand_edited_number_is_caught(tmp_path):
    text = (ROOT / "README.md").read_text()
    start = text.index("<!-- generated: maze -->")
    row = text.index("| small corridor |", start)
    edited = text[:row] + text[row:].replace("4.0 ± 0.0", "3.9 ± 0.0", 1)
    (tmp_path / "README.md").write_text(edited)
    r = check(tmp_path / "README.md")
    assert r.returncode == 1 and "maze" in r.stderr
