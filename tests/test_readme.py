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


def readme_commands() -> list[str]:
    """The commands of the README's first code block (its two set-up commands), comments dropped."""
    text = (ROOT / "README.md").read_text()
    block = text.split("```bash\n", 1)[1].split("```", 1)[0]
    return [line.strip() for line in block.splitlines() if line.strip() and not line.lstrip().startswith("#")]


def test_ci_runs_exactly_the_readmes_test_command():
    commands = readme_commands()
    assert len(commands) == 2, commands
    test_command = commands[1]
    assert "pytest" in test_command and "torch==2.13.0" in test_command
    ci = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert test_command in ci, f".ci/run does not run the README's test command {test_command!r}"
    # set -e makes a failing install stop CI; pytest's own exit code (1 failures, 5 no tests) is the script's
    assert "set -euo pipefail" in ci and ci[-1] == test_command


def test_machine_names_say_which_vector_extension_a_cpu_result_ran_with():
    """The 2-core machine was an AVX-512 host, later an AVX2 one: a table row names the one its file records
    (mbptt_mjx.host.cpu_vector_isa), and a file that records none stays "2-core CPU"."""
    from script_loader import load_script

    tables = load_script("readme_tables")
    assert tables.machine("cpu (2 cores, x86_64, avx2)") == "2-core CPU (AVX2)"
    assert tables.machine("cpu (2 cores, x86_64, avx512)") == "2-core CPU (AVX-512)"
    assert tables.machine("cpu (2 cores, x86_64)") == "2-core CPU"
    assert tables.machine({"device": "gpu (NVIDIA H100 80GB HBM3)"}) == "H100"
    # a machine record (compare_brax.py's files) names its extension and cores in fields of their own
    assert tables.machine({"device": "cpu (2 cores, AMD EPYC)", "vector_isa": "avx512"}) == "2-core CPU (AVX-512)"
    assert tables.machine({"device": "cpu (cpu)", "cpu_count": 2}) == "2-core CPU"
    assert tables.machine({"device": "cpu (cpu)", "cpu_count": 2, "vector_isa": "avx2"}) == "2-core CPU (AVX2)"
