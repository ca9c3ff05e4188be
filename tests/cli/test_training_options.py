"""``dmt22 train`` and ``dmt22 grid`` offer TrainConfig's fields with TrainConfig's defaults."""

from __future__ import annotations

import dataclasses

import pytest
from dmt22.cli import build_parser
from dmt22.cli.options import training_options
from dmt22.learn.config import METHODS, TrainConfig, cli_fields

COMMANDS = [["train", "corpus", "-o", "run"], ["grid", "corpus", "-o", "grid"]]


@pytest.mark.parametrize("argv", COMMANDS)
def test_no_options_give_the_configs_defaults(argv: list[str]) -> None:
    args = build_parser().parse_args(argv)
    got = TrainConfig(**training_options(args, lrcn=False))
    assert got == TrainConfig()
    assert {f.name for f in cli_fields()} == set(training_options(args, lrcn=False))


# a value other than the default for every option, as a user types it
CHANGED = {
    "epochs": ("--epochs", "3", 3),
    "batch_size": ("--batch-size", "5", 5),
    "window_steps": ("--window-steps", "17", 17),
    "windows_per_recording": ("--windows-per-recording", "2", 2),
    "lr": ("--lr", "0.5", 0.5),
    "hidden": ("--hidden", "9", 9),
    "patience": ("--patience", "2", 2),
    "repeats": ("--repeats", "4", 4),
    "mirror": ("--no-mirror", None, False),
    "cnn": ("--cnn", "alexnet", "alexnet"),
    "alexnet_weights": ("--alexnet-weights", "w.pth", "w.pth"),
    "freeze_cnn": ("--freeze-cnn", None, True),
    "roi_frame": ("--roi-frame", "motion", "motion"),
    "shift_px": ("--shift-px", "12.5", 12.5),
    "scale": ("--scale", "1.25", 1.25),
    "rotation": ("--rotation", "0.2", 0.2),
    "pace": ("--pace", "1.3", 1.3),
    "activity": ("--activity", "1.5", 1.5),
    "init": ("--init", "builtin:rn-roi", "builtin:rn-roi"),
    "freeze_lstm": ("--freeze-lstm", None, True),
}


@pytest.mark.parametrize("argv", COMMANDS)
def test_every_option_reaches_its_field(argv: list[str]) -> None:
    assert set(CHANGED) == {f.name for f in cli_fields()}
    typed = [a for flag, value, _ in CHANGED.values() for a in (flag, value) if a is not None]
    args = build_parser().parse_args([*argv, *typed])
    cfg = TrainConfig(**training_options(args, lrcn=True))
    for name, (_, _, want) in CHANGED.items():
        assert getattr(cfg, name) == want, name
        assert getattr(TrainConfig(), name) != want, name


def test_alexnet_none_trains_from_scratch_and_alexnet_alone_is_refused() -> None:
    parse = build_parser().parse_args
    args = parse([*COMMANDS[0], "--cnn", "alexnet", "--alexnet-weights", "none"])
    assert training_options(args, lrcn=True)["alexnet_weights"] is None
    with pytest.raises(ValueError, match="--alexnet-weights"):
        training_options(parse([*COMMANDS[0], "--cnn", "alexnet"]), lrcn=True)


def test_train_offers_the_configs_methods_and_defaults() -> None:
    args = build_parser().parse_args(COMMANDS[0])
    d = TrainConfig()
    assert (args.method, args.protocol, args.filters, args.seed) == (
        d.method,
        d.protocol,
        d.filters,
        d.seed,
    )
    assert build_parser().parse_args([*COMMANDS[1]]).methods == list(METHODS)
    assert {f.name for f in dataclasses.fields(TrainConfig)} >= set(CHANGED)
