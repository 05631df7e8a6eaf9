"""``pvtpp bench run`` as a user meets it: trained predictors, the ground truth it ran on, ids and
datasets checked before the work, defaults in ``--help``."""

import json

import pytest

from pvtpp.cli import main

SMALL = [
    "--dataset",
    "synthetic",
    "--synthetic-sequences",
    "1",
    "--synthetic-frames",
    "30",
    "--latency",
    "45ms",
]


def _raw(folder):
    """The records of each raw file, without the header (which names the run)."""
    return {p.name: p.read_text().split("\n", 1)[1] for p in sorted(folder.glob("*.jsonl"))}


def _checkpoints(tmp_path):
    """The shipped P_M weights under a user's file name, and a copy with every tensor halved."""
    import shutil

    import torch

    from pvtpp.predictors.learned import DEFAULT_MOTION_CHECKPOINT

    same = tmp_path / "pm_small.pt"
    shutil.copyfile(DEFAULT_MOTION_CHECKPOINT, same)
    ckpt = torch.load(same, weights_only=True)
    ckpt["state_dict"] = {k: v * 0.5 if v.is_floating_point() else v for k, v in ckpt["state_dict"].items()}
    other = tmp_path / "pm_half.pt"
    torch.save(ckpt, other)
    return same, other


def test_bench_run_benchmarks_a_trained_predictor_checkpoint(tmp_path, capsys):
    same, other = _checkpoints(tmp_path)
    out = tmp_path / "raw"
    assert main(["bench", "run", *SMALL, "--predictor", "pvtpp-m", "--out", str(out)]) == 0
    assert main(["bench", "run", *SMALL, "--predictor", str(same), "--out", str(out)]) == 0
    run = ["bench", "run", *SMALL, "--predictor", "pvtpp-m", "--out", str(out)]
    assert main([*run, "--predictor-checkpoint", str(other)]) == 0
    shipped = _raw(out / "gt-noise+pvtpp-m@fixed-45ms")
    assert shipped and _raw(out / "gt-noise+pm_small@fixed-45ms") == shipped
    halved = _raw(out / "gt-noise+pvtpp-m-pm_half@fixed-45ms")
    assert halved.keys() == shipped.keys() and halved != shipped  # the weights given are the ones used
    # a file given twice, or a checkpoint without a predictor, is refused
    assert (
        main([*run[:-4], "--predictor", str(same), "--predictor-checkpoint", str(other), "--out", str(out)])
        == 2
    )
    assert main(["bench", "run", *SMALL, "--predictor-checkpoint", str(other), "--out", str(out)]) == 2
    assert "predictor" in capsys.readouterr().err


def test_bench_run_writes_the_ground_truth_it_ran_on_and_bench_eval_scores_it(tmp_path, capsys):
    out = tmp_path / "raw"
    assert main(["bench", "run", *SMALL, "--synthetic-sequences", "2", "--out", str(out)]) == 0
    gt = out / "gt-noise+none@fixed-45ms" / "gt"
    assert sorted(p.name for p in gt.glob("*.txt")) == ["synth000.txt", "synth001.txt"]
    assert f"--gt {gt}" in capsys.readouterr().out  # the output says where, and how to score it
    assert main(["bench", "eval", "--gt", str(gt), "--raw", str(out), "--out", str(tmp_path / "r.json")]) == 0
    rep = json.loads((tmp_path / "r.json").read_text())
    assert list(rep["trackers"]) == ["gt-noise+none@fixed-45ms"]


def test_bench_run_checks_ids_before_generating_the_dataset(tmp_path, monkeypatch, capsys):
    import pvtpp.data.synthetic as synthetic

    def no_work(*a, **k):
        raise AssertionError("dataset generated before the ids were checked")

    monkeypatch.setattr(synthetic, "make_synthetic", no_work)
    assert main(["bench", "run", *SMALL, "--predictor", "./pm_small.pt", "--out", str(tmp_path)]) == 2
    assert "pm_small.pt" in capsys.readouterr().err
    assert main(["bench", "run", *SMALL, "--latency", "nope", "--out", str(tmp_path)]) == 2


def test_bench_run_on_the_plain_folder_layout_names_who_can_run_on_it(tmp_path, capsys):
    (tmp_path / "gt").mkdir()
    (tmp_path / "gt" / "v1.txt").write_text("1,2,10,10\n2,3,10,10\n")
    args = [
        "bench",
        "run",
        "--dataset",
        str(tmp_path / "gt"),
        "--latency",
        "45ms",
        "--out",
        str(tmp_path / "raw"),
    ]
    assert main([*args, "--tracker", "opencv-mil"]) == 2
    err = capsys.readouterr().err
    assert "folder layout holds annotations only" in err and "gt-noise" in err
    assert not (tmp_path / "raw").exists()
    assert main([*args, "--tracker", "gt-noise"]) == 0  # the oracle runs on annotations


@pytest.mark.parametrize(
    "command", [["bench", "run"], ["bench", "demo"], ["bench", "eval"], ["bench", "pair"]]
)
def test_bench_help_shows_the_defaults(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([*command, "--help"])
    assert exc.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    assert "(default: 30.0)" in text or "(default: 8)" in text
    if command == ["bench", "run"]:
        assert "(default: measured)" in text and "(default: gt-noise)" in text
