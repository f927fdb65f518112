"""The layers keep their import rules, and every class name appears once (DESIGN.md, issue 12).

bodies -> (env) ; tasks -> bodies, env ; learn -> env, policy, checkpoint (no task, no
experiment) ; maze -> no JAX ; nothing outside commands/ and cli.py imports a command ;
gymnasium, stable-baselines3, torch, brax and flax only inside baselines/ (the package's
__init__ imports baselines.registration, and only when gymnasium is installed) ; brax only in
the Brax adapter and the Brax comparison ; baselines.config (the CLI's options) imports none
of them and no JAX.
Imports inside functions count too (the static AST is read, not what happens to load).
"""

import ast
from collections import Counter
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "mbptt_mjx"


def modules() -> dict[str, Path]:
    return {".".join(p.relative_to(PKG.parent).with_suffix("").parts).removesuffix(".__init__"): p
            for p in PKG.rglob("*.py")}


def imports(path: Path, name: str) -> set[str]:
    """Every module `path` imports (absolute names; relative imports resolved)."""
    out, pkg = set(), name if path.name == "__init__.py" else name.rpartition(".")[0]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = pkg.split(".")
                base = ".".join(parts[: len(parts) - node.level + 1] + ([base] if base else []))
            out.add(base)
            out |= {f"{base}.{a.name}" for a in node.names}  # `from pkg import module`
    return out


def inside(mod: str, *layers: str) -> bool:
    return any(mod == f"mbptt_mjx.{x}" or mod.startswith(f"mbptt_mjx.{x}.") for x in layers)


ALL = modules()

RULES = {  # layer -> project modules it may import (besides itself)
    "bodies": ("env",),
    "tasks": ("env", "bodies"),
    "learn": ("env", "policy", "checkpoint"),  # a file format, not a task
    "baselines": ("env", "memory", "maze", "tasks", "bodies", "experiments", "policy", "learn", "checkpoint",
                  "run_folder", "host"),  # adapters of the envs, scored by our evaluations; never a command
}
EXTRAS = ("gymnasium", "stable_baselines3", "torch",  # the optional extra `baselines`
          "brax", "flax")  # the optional extra `brax`


@pytest.mark.parametrize("layer", sorted(RULES))
def test_a_layer_imports_only_the_layers_below_it(layer):
    bad = {}
    for name, path in ALL.items():
        if inside(name, layer):
            wrong = {m for m in imports(path, name) if m.startswith("mbptt_mjx.") and not inside(m, layer, *RULES[layer])
                     and m in ALL}  # skip `from pkg import name` entries that are not modules
            if wrong:
                bad[name] = sorted(wrong)
    assert not bad, bad


def test_nothing_below_the_commands_imports_a_command_and_the_maze_no_jax():
    for name, path in ALL.items():
        imp = imports(path, name)
        if not inside(name, "commands", "cli"):
            assert not {m for m in imp if inside(m, "commands", "cli")}, name
        if inside(name, "maze"):
            assert not {m for m in imp if m == "jax" or m.startswith("jax.")}, name


def test_every_class_name_appears_once():
    classes = Counter(node.name for p in ALL.values() for node in ast.walk(ast.parse(p.read_text()))
                      if isinstance(node, ast.ClassDef))
    assert [c for c, n in classes.items() if n > 1] == []


def test_the_rule_checker_sees_a_violation(tmp_path):
    """The checker itself: a body importing a task inside a function, relatively, is caught."""
    f = tmp_path / "fake.py"
    f.write_text("def g():\n    from ..tasks import organism\n    from ..tasks.bicycle import fbbf\n")
    found = imports(f, "mbptt_mjx.bodies.fake")
    assert {"mbptt_mjx.tasks.organism", "mbptt_mjx.tasks.bicycle"} <= found
    assert {m for m in found if m in ALL and not inside(m, "bodies", *RULES["bodies"])} == {
        "mbptt_mjx.tasks", "mbptt_mjx.tasks.organism", "mbptt_mjx.tasks.bicycle"}


def _extra(mod: str) -> bool:
    return any(mod == x or mod.startswith(x + ".") for x in EXTRAS)


def test_only_the_baselines_import_the_optional_extras():
    for name, path in ALL.items():
        if inside(name, "baselines"):
            continue
        used = {m for m in imports(path, name) if _extra(m)}
        assert not used, (name, sorted(used))
    # the top-level package reaches them only through the registration module, guarded
    assert "mbptt_mjx.baselines.registration" in imports(ALL["mbptt_mjx"], "mbptt_mjx")
    assert {m for m in imports(ALL["mbptt_mjx.baselines.registration"], "mbptt_mjx.baselines.registration")
            if m.startswith("mbptt_mjx.") or m in ("jax", "torch", "stable_baselines3")} == set()


def test_the_baseline_settings_and_the_maze_adapter_load_no_jax_or_torch():
    for name in ("mbptt_mjx.baselines.config", "mbptt_mjx.baselines.maze_gym"):
        imp = imports(ALL[name], name)
        assert not {m for m in imp if m.split(".")[0] in ("jax", "torch", "stable_baselines3")}, name
    assert not {m for m in imports(ALL["mbptt_mjx.baselines.config"], "mbptt_mjx.baselines.config") if _extra(m)}


BRAX_MODULES = ("mbptt_mjx.baselines.brax_env", "mbptt_mjx.baselines.brax_compare")


def test_only_the_brax_adapter_and_comparison_import_brax():
    users = {name for name, path in ALL.items()
             if any(m.split(".")[0] in ("brax", "flax") for m in imports(path, name))}
    assert users == set(BRAX_MODULES), users
    # the shim is plain JAX (its tests run without Brax); the comparison loads Brax only inside functions
    assert not {m for m in imports(ALL["mbptt_mjx.baselines.jax_compat"], "x") if m.split(".")[0] in ("brax", "flax")}
    top = ast.parse(ALL["mbptt_mjx.baselines.brax_compare"].read_text()).body
    top_level = {a.name if isinstance(n, ast.Import) else n.module for n in top
                 if isinstance(n, (ast.Import, ast.ImportFrom)) for a in getattr(n, "names", [])}
    assert not {m for m in top_level if m and m.split(".")[0] in ("brax", "flax", "jax")}, top_level
