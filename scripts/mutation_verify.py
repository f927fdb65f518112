"""Check that each survivor listed as "killed later" is really killed by its test.

    python scripts/mutation_verify.py [--mutants mutants] [--only GLOB] [--list FILE]

For every entry of assets/mutation/killed_later.json ({mutant name: test id}),
runs that test of *this* checkout against mutmut's trampolined copy of the
package (``mutants/``, left by ``scripts/mutation.sh``) twice: with the mutant
active (``MUTANT_UNDER_TEST``; the test must fail) and with none (it must
pass). The mutated package is imported from ``mutants/`` (``python -P``, so
the checkout's own package does not shadow it). Exits 1 if any test passes
against its mutant or fails without it, and prints one line per mutant.
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path


def run_test(test: str, mutants: Path, mutant: str) -> int:
    env = dict(os.environ, PYTHONPATH=str(mutants.resolve()), MUTANT_UNDER_TEST=mutant)
    cmd = [sys.executable, "-P", "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", "--no-header",
           str(Path.cwd() / test)]
    # run from an empty folder: a test's own `python -c` subprocess puts its working directory first
    # on sys.path, and from the checkout it would import the unmutated package
    with tempfile.TemporaryDirectory() as empty:
        return subprocess.run(cmd, env=env, cwd=empty, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL).returncode


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mutants", type=Path, default=Path("mutants"),
                    help="mutmut's folder of the trampolined package (default: mutants)")
    ap.add_argument("--list", type=Path, default=Path("assets/mutation/killed_later.json"),
                    help="{mutant: test id} to check (default: assets/mutation/killed_later.json)")
    ap.add_argument("--only", default="*", help="check only the mutants matching this glob")
    args = ap.parse_args(argv)
    if not (args.mutants / "mbptt_mjx").is_dir():
        ap.error(f"--mutants {str(args.mutants)!r} holds no mutated package: run scripts/mutation.sh first")
    pairs = {m: t for m, t in json.loads(args.list.read_text()).items() if fnmatch.fnmatchcase(m, args.only)}
    if not pairs:
        ap.error(f"no mutant of {args.list} matches --only {args.only!r}")
    clean: dict[str, int] = {}
    bad = 0
    for mutant, test in sorted(pairs.items()):
        if test not in clean:
            clean[test] = run_test(test, args.mutants, "")
        with_mutant = run_test(test, args.mutants, mutant)
        ok = clean[test] == 0 and with_mutant != 0
        bad += not ok
        verdict = "killed" if ok else ("TEST FAILS WITHOUT THE MUTANT" if clean[test] else "NOT KILLED")
        print(f"{verdict:>8}  {mutant}  by {test}", flush=True)
    print(f"{len(pairs) - bad} of {len(pairs)} checked mutants killed by their tests")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
