"""mbptt_mjx.commands.options: CLI options generated from the config dataclasses."""

import argparse
import dataclasses

import pytest

from mbptt_mjx.commands.options import add_field_options, field_help, field_values, finite_float, list_type, positive_int
from mbptt_mjx.learn.config import SAMPLINGS, TrainConfig


@dataclasses.dataclass(frozen=True)
class Demo:
    count: int = 3  # how many things
    start: int = 0  # first index
    rate: float = 0.5  # a positive rate
    clip: float | None = None  # clip at this value
    mode: str = dataclasses.field(default="a", metadata={"choices": ("a", "b")})  # which mode
    flag: bool = False  # switch it on


def parser(**kw):
    p = argparse.ArgumentParser(exit_on_error=False)
    add_field_options(p, Demo, [f.name for f in dataclasses.fields(Demo)], **kw)
    return p


def test_help_types_choices_and_defaults_come_from_the_fields():
    assert field_help(Demo) == {"count": "how many things", "start": "first index", "rate": "a positive rate",
                                "clip": "clip at this value", "mode": "which mode", "flag": "switch it on"}
    p = parser()
    helps = {a.dest: a.help for a in p._actions}
    assert helps["count"] == "how many things" and helps["clip"] == "clip at this value (0: off)"
    args = p.parse_args([])
    assert (args.count, args.start, args.rate, args.clip, args.mode, args.flag) == (3, 0, 0.5, None, "a", False)
    args = p.parse_args(["--count", "7", "--start", "0", "--clip", "0", "--mode", "b", "--flag"])
    assert field_values(args, Demo, ["count", "clip", "mode", "flag"]) == {"count": 7, "clip": None, "mode": "b",
                                                                          "flag": True}
    assert Demo(**field_values(p.parse_args(["--rate", "2"]), Demo, ["rate"])).rate == 2.0


@pytest.mark.parametrize("argv, message", [
    (["--count", "0"], "expected a positive integer, got 0"),  # a default > 0: positive
    (["--start", "-1"], "expected an integer >= 0, got -1"),   # a default of 0: >= 0
    (["--rate", "nan"], "expected a positive number, got nan"),
    (["--clip", "-2"], "expected a number >= 0, got -2"),
    (["--mode", "c"], "invalid choice: 'c'"),
])
def test_bad_values_name_the_value_and_what_is_allowed(argv, message):
    with pytest.raises(argparse.ArgumentError, match=message):
        parser().parse_args(argv)


def test_train_options_are_the_train_config_fields():
    p = argparse.ArgumentParser()
    add_field_options(p, TrainConfig, ["sampling", "batch_size"], config_defaults=False)
    acts = {a.dest: a for a in p._actions}
    assert acts["sampling"].choices == list(SAMPLINGS) and acts["sampling"].default is None
    assert acts["batch_size"].help.startswith(field_help(TrainConfig)["batch_size"])


def test_a_list_option_parses_every_entry_and_names_the_bad_one():
    p = argparse.ArgumentParser(exit_on_error=False)
    p.add_argument("--batches", type=list_type(positive_int, "batch sizes"), default="100,1000")
    p.add_argument("--leans", type=list_type(finite_float, "numbers", empty=True), default="")
    args = p.parse_args([])
    assert args.batches == [100, 1000] and args.leans == []  # string defaults are parsed too
    assert p.parse_args(["--batches", " 3, 4,", "--leans", "0.5,-1"]).batches == [3, 4]
    assert p.parse_args(["--leans", "0.5,-1"]).leans == [0.5, -1.0]
    for argv, message in ((["--batches", "100,0"], r"expected comma-separated batch sizes, got '100,0' "
                                                    r"\(expected a positive integer, got 0\)"),
                          (["--batches", ","], "expected one or more comma-separated batch sizes, got ','"),
                          (["--leans", "1,x"], "got '1,x' \\(expected a finite number, got 'x'\\)")):
        with pytest.raises(argparse.ArgumentError, match=message):
            p.parse_args(argv)
