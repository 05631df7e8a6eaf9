"""benchmarks/manoeuvre_grid.py: --predictor / --tracker repeated or comma-separated, old spellings warn."""

from pathlib import Path

from benchmarks.manoeuvre_grid import PREDICTORS, compare_argv, parse_args


def test_predictor_and_tracker_repeated_or_comma_separated():
    args = parse_args(
        ["--out", "o", "--predictor", "none,kf", "--predictor", "pvtpp-m", "--tracker", "gt-noise"]
    )
    assert args.predictor == ["none", "kf", "pvtpp-m"]
    assert args.tracker == ["gt-noise"]
    argv = compare_argv(Path("m.yaml"), Path("o"), "gt-noise", args, None)
    assert argv[argv.index("--predictor") + 1] == "none,kf,pvtpp-m"
    assert "--companion-set" not in argv


def test_companion_keys_reach_every_compare():
    args = parse_args(
        ["--out", "o", "--companion-set", "tracking.search_hint=off", "--companion-set", "a.b=1"]
    )
    argv = compare_argv(Path("m.yaml"), Path("o"), "default", args, None)
    sets = [argv[i + 1] for i, a in enumerate(argv) if a == "--companion-set"]
    assert sets == ["tracking.search_hint=off", "a.b=1"]


def test_defaults_and_old_spellings_warn(capsys):
    args = parse_args(["--out", "o"])
    assert args.predictor == list(PREDICTORS) and args.tracker == ["default", "gt-noise"]
    args = parse_args(["--out", "o", "--predictors", "none,pvtpp-m", "--trackers", "gt-noise"])
    assert args.predictor == ["none", "pvtpp-m"] and args.tracker == ["gt-noise"]
    err = capsys.readouterr().err
    assert "--predictors is deprecated, use --predictor" in err
    assert "--trackers is deprecated, use --tracker" in err
