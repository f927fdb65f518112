"""Write the mutation-testing report (assets/mutation/) from mutmut's results in mutants/.

    python scripts/mutation_report.py --out assets/mutation PATTERN...
    python scripts/mutation_report.py --unchecked PATTERN...   # the mutants with no result yet

PATTERNs are the mutant-name globs that scripts/mutation.sh ran. Survivors
listed in assets/mutation/equivalent.json ({mutant name: reason}) are counted
as equivalent; those in assets/mutation/killed_later.json ({mutant name: test
id}) were killed by a test written after the run (each checked by applying the
mutant and running that test; the next full run sees them killed); every other
survivor is listed with its diff.
"""

from __future__ import annotations

import argparse
import collections
import fnmatch
import json
import subprocess
import sys
from pathlib import Path

STATUS = {1: "killed", 3: "killed", 0: "survived", 5: "no tests", 33: "no tests", 34: "skipped", 36: "timeout",
          24: "timeout", -24: "timeout", 152: "timeout", 255: "timeout", -11: "segfault", -9: "segfault",
          None: "not checked"}


def module_of(name: str) -> str:
    return name.split(".x_")[0].split(".xǁ")[0]


def function_of(name: str) -> str:
    tail = name[len(module_of(name)) + 1:]
    return tail.split("__mutmut_")[0].lstrip("x").lstrip("_").replace("ǁ", ".").strip(".")


def diff_of(name: str) -> str:
    r = subprocess.run(["mutmut", "show", name], capture_output=True, text=True)
    return "\n".join(line for line in r.stdout.splitlines() if line[:1] in "+-" and line[:3] not in ("+++", "---"))


def latest_results(patterns: list[str]) -> dict[str, str]:
    """{mutant: status} of every mutant matching `patterns` under mutants/.

    mutmut forgets a mutant's result when a test that covers it changes; scripts/mutation.sh
    therefore keeps a copy of the results after each group (mutants/snapshots/N-group/),
    and a mutant's status is its latest checked one: the current results, else the
    newest snapshot that has it."""
    results: dict[str, str] = {}
    sources = sorted(Path("mutants/snapshots").glob("*")) if Path("mutants/snapshots").is_dir() else []
    for src in [*sources, Path("mutants/mbptt_mjx")]:
        for meta in sorted(src.rglob("*.py.meta")):
            for name, code in json.loads(meta.read_text())["exit_code_by_key"].items():
                if any(fnmatch.fnmatchcase(name, p) for p in patterns):
                    if code is not None or name not in results:
                        results[name] = STATUS.get(code, "suspicious")
    return results


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="assets/mutation")
    ap.add_argument("--unchecked", action="store_true",
                    help="only print the names of the matching mutants with no result yet (one per line)")
    ap.add_argument("patterns", nargs="+")
    args = ap.parse_args(argv)
    if args.unchecked:
        for name, status in sorted(latest_results(args.patterns).items()):
            if status == "not checked":
                print(name)
        return 0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    eq_path = out / "equivalent.json"
    equivalent = json.loads(eq_path.read_text()) if eq_path.exists() else {}
    later_path = out / "killed_later.json"
    killed_later = json.loads(later_path.read_text()) if later_path.exists() else {}

    results = latest_results(args.patterns)
    if not results:
        print("no mutmut results for these patterns under mutants/", file=sys.stderr)
        return 1

    per_function: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    module_by_function: dict[str, str] = {}
    survivors = []
    for name, status in sorted(results.items()):
        if status == "survived" and name in equivalent:
            status = "equivalent"
        if status == "survived" and name in killed_later:
            status = "killed later"
        f = f"{module_of(name)}.{function_of(name)}"
        per_function[f][status] += 1
        module_by_function[f] = module_of(name)
        if status in ("survived", "equivalent", "killed later"):
            survivors.append({"mutant": name, "status": status,
                              "reason": equivalent.get(name) or killed_later.get(name), "diff": diff_of(name)})

    # A function this run checked nothing of keeps the counts of the report it replaces (an earlier run of
    # other groups, whose mutants/ folder is gone): one report for every run so far, each function's latest.
    earlier = []
    prev_path = out / "report.json"
    if prev_path.exists():
        prev = json.loads(prev_path.read_text())
        for f, r in prev.get("per_function", {}).items():
            new_checked = sum(v for k, v in per_function.get(f, {}).items() if k not in ("not checked", "no tests"))
            if r.get("checked") and not new_checked:
                per_function[f] = collections.Counter({k: v for k, v in r.items() if k in STATUS.values()
                                                       or k in ("equivalent", "killed later", "suspicious")})
                module_by_function[f] = r.get("module") or max((m for m in prev["per_module"] if f.startswith(m + ".")),
                                                               key=len)
                earlier.append(f)
                survivors += [s for s in prev.get("survivors", []) if f"{module_of(s['mutant'])}.{function_of(s['mutant'])}" == f]
    per_module: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    for f, c in per_function.items():
        per_module[module_by_function[f]].update(c)
    survivors.sort(key=lambda s: s["mutant"])

    def row(c: collections.Counter) -> dict:
        checked = (c["killed"] + c["killed later"] + c["survived"] + c["timeout"] + c["equivalent"] + c["segfault"]
                   + c["suspicious"])
        non_equivalent = checked - c["equivalent"]
        caught = c["killed"] + c["killed later"] + c["timeout"] + c["segfault"]
        return dict(c, total=sum(c.values()), checked=checked,
                    killed_fraction_of_non_equivalent=round(caught / non_equivalent, 4) if non_equivalent else None)

    total = collections.Counter()
    for c in per_module.values():
        total.update(c)
    report = {
        "tool": subprocess.run(["mutmut", "--version"], capture_output=True, text=True).stdout.strip(),
        "command": "bash scripts/mutation.sh",
        "patterns": args.patterns,
        "total": row(total),
        "per_module": {m: row(c) for m, c in sorted(per_module.items())},
        "per_function": {f: dict(row(c), module=module_by_function[f]) for f, c in sorted(per_function.items())},
        "from_earlier_runs": sorted(earlier),
        "survivors": survivors,
    }
    (out / "report.json").write_text(json.dumps(report, indent=1, ensure_ascii=False) + "\n")

    cols = ["killed", "killed later", "timeout", "survived", "equivalent", "no tests", "not checked"]
    lines = ["# Mutation testing report", "",
             f"`{report['command']}` ({report['tool']}); scope and method: docs/testing.md.", "",
             "| module | mutants | " + " | ".join(cols) + " | killed / non-equivalent |",
             "|---|---|" + "---|" * len(cols) + "---|"]
    for m, r in list(report["per_module"].items()) + [("**all**", report["total"])]:
        frac = r["killed_fraction_of_non_equivalent"]
        lines.append(f"| {m} | {r['total']} | " + " | ".join(str(r.get(c, 0)) for c in cols)
                     + f" | {'-' if frac is None else f'{100 * frac:.1f}%'} |")
    lines += ["", "Timeouts count as killed (the mutant made the tests run past their limit). \"killed later\":",
              "survived the run, killed by a test added after it (checked by hand, see docs/testing.md).", ""]
    lines += ["## Per function", "", "| function | mutants | " + " | ".join(cols) + " |",
              "|---|---|" + "---|" * len(cols)]
    for f, r in report["per_function"].items():
        mark = " (earlier run)" if f in earlier else ""
        lines.append(f"| {f}{mark} | {r['total']} | " + " | ".join(str(r.get(c, 0)) for c in cols) + " |")
    lines += ["", "## Survivors", ""]
    for s in survivors:
        why = {"equivalent": f" (equivalent: {s['reason']})", "killed later": f" (killed later by `{s['reason']}`)"
               }.get(s["status"], " (**not killed**)")
        lines += [f"* `{s['mutant']}`{why}", "", "```diff", s["diff"], "```", ""]
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    print(f"{out / 'report.json'}, {out / 'summary.md'}: {dict(total)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
