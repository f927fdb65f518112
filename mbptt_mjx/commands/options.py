"""Command-line options generated from the config dataclasses.

An option's name, type, choices, default and help come from its dataclass
field: ``--batch-size`` from ``TrainConfig.batch_size``, its help from the
field's trailing comment in the source, its choices from the field's
``metadata["choices"]``. A config field and its option are declared once.

Types follow the field: ``int`` -> a positive integer (an integer >= 0 when
the default is 0), ``float`` -> a positive number (>= 0 when the default is
0), ``float | None`` -> a number >= 0 where 0 means None (off), ``bool`` ->
``--name`` / ``--no-name``, ``str`` -> one of the choices.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import math
import re
from functools import lru_cache
from typing import Any, Callable, Sequence


def _number_type(parse: Callable[[str], Any], ok: Callable[[Any], bool], what: str) -> Callable[[str], Any]:
    """An argparse `type` that parses a number and names the bad value and what is allowed."""

    def convert(text: str):
        try:
            v = parse(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
        if not ok(v):
            raise argparse.ArgumentTypeError(f"expected {what}, got {v}")
        return v

    convert.__name__ = what.replace(" ", "_")  # argparse names the type in its messages
    return convert


positive_int = _number_type(int, lambda v: v > 0, "a positive integer")
nonneg_int = _number_type(int, lambda v: v >= 0, "an integer >= 0")
positive_float = _number_type(float, lambda v: v > 0 and math.isfinite(v), "a positive number")
nonneg_float = _number_type(float, lambda v: v >= 0 and math.isfinite(v), "a number >= 0")
finite_float = _number_type(float, math.isfinite, "a finite number")
SEED_LIMIT = 2**63  # jax.random.key takes a signed 64-bit seed; the maze's SeedSequence a non-negative one
seed = _number_type(int, lambda v: 0 <= v < SEED_LIMIT, "a seed between 0 and 2**63 - 1")


def list_type(item: Callable[[str], Any], what: str, *, empty: bool = False) -> Callable[[str], list]:
    """An argparse `type` for a comma-separated list of `item`s (an argparse type such as
    `finite_float`, which names a bad entry), e.g. ``--batches 100,1000``; one or more entries
    unless `empty` (then ``""`` is the empty list). `what` names the entries in the message."""

    def convert(text: str) -> list:
        parts = [p.strip() for p in text.split(",") if p.strip()]
        if not parts and not empty:
            raise argparse.ArgumentTypeError(f"expected one or more comma-separated {what}, got {text!r}")
        try:
            return [item(p) for p in parts]
        except argparse.ArgumentTypeError as e:
            raise argparse.ArgumentTypeError(f"expected comma-separated {what}, got {text!r} ({e})") from None

    convert.__name__ = f"list of {what}".replace(" ", "_")
    return convert


def episodes_type(limit: int, what: str = "episodes") -> Callable[[str], int]:
    """--episodes: a positive integer up to `limit` (all of them are evaluated
    in one batch, held in memory at once)."""
    return _number_type(int, lambda v: 0 < v <= limit,
                        f"a positive number of {what} up to {limit:,} (evaluated in one batch in memory; "
                        "for a larger sample, repeat with other --seed values)")


_OFF_AT_ZERO = ("float|None", "Optional[float]")  # 0 on the command line: None, off
_FIELD_LINE = re.compile(r"^\s+(\w+)\s*:[^#=]*(?:=[^#]*)?#\s*(.+?)\s*$")


@lru_cache(maxsize=None)
def field_help(cls: type) -> dict[str, str]:
    """{field name: its trailing `# comment`} from `cls`'s source."""
    out = {}
    for line in inspect.getsource(cls).splitlines():
        m = _FIELD_LINE.match(line)
        if m:
            out[m.group(1)] = m.group(2)
    return out


def _field(cls: type, name: str) -> dataclasses.Field:
    for f in dataclasses.fields(cls):
        if f.name == name:
            return f
    raise KeyError(f"{cls.__name__} has no field {name!r}")


def _type_name(f: dataclasses.Field) -> str:
    """'int', 'float|None', ...: the annotation as written (a string under
    `from __future__ import annotations`) or as a type."""
    t = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", None) or str(f.type)
    return t.replace(" ", "")


def _kind(f: dataclasses.Field) -> tuple[Callable[[str], Any] | None, str]:
    """(argparse type, what 0 means) of a field, from its annotation and default."""
    t = _type_name(f)
    if t == "int":
        return (nonneg_int if f.default == 0 else positive_int), ""
    if t == "float":
        return (nonneg_float if f.default == 0 else positive_float), ""
    if t in ("float|None", "Optional[float]"):
        return nonneg_float, " (0: off)"
    if t in ("int|None", "Optional[int]"):  # off unless given
        return positive_int, ""
    if t == "str":
        return None, ""
    raise TypeError(f"no command-line type for field {f.name!r} of type {f.type}")


def add_field_options(group: argparse._ActionsContainer, cls: type, names: Sequence[str], *,
                      config_defaults: bool = True, types: dict[str, Callable[[str], Any]] | None = None,
                      extra_help: dict[str, str] | None = None) -> None:
    """Add ``--name`` for each field `names` of the dataclass `cls`.

    `config_defaults`: the option's default is the field's (shown in --help);
    otherwise None, i.e. "the experiment's tuned default". `types` overrides a
    field's argparse type; `extra_help` is appended to a field's help."""
    docs, types, extra_help = field_help(cls), types or {}, extra_help or {}
    for name in names:
        f = _field(cls, name)
        flag = "--" + name.replace("_", "-")
        text = docs.get(name, name.replace("_", " ")) + extra_help.get(name, "")
        default = f.default if config_defaults else None
        if _type_name(f) == "bool":
            group.add_argument(flag, action=argparse.BooleanOptionalAction, default=default, help=text)
            continue
        kind, zero = _kind(f)
        kwargs: dict[str, Any] = {"default": default, "help": text + zero}
        if "choices" in f.metadata:
            kwargs["choices"] = list(f.metadata["choices"])
        elif name in types or kind is not None:
            kwargs["type"] = types.get(name, kind)
        if not config_defaults:
            kwargs["help"] += " (default: the experiment's)"
        group.add_argument(flag, **kwargs)


def field_values(args: argparse.Namespace, cls: type, names: Sequence[str]) -> dict[str, Any]:
    """{name: value} of the options the user set (None: left at the default); for a
    ``float | None`` field, 0 becomes None (off)."""
    out = {}
    for name in names:
        v = getattr(args, name, None)
        if v is None:
            continue
        if _type_name(_field(cls, name)) in _OFF_AT_ZERO and v == 0:
            v = None
        out[name] = v
    return out

