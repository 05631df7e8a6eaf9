"""A bad checkpoint given to any pvtpp command is one line and exit 2, never a traceback."""

import pytest

from pvtpp.cli import main


@pytest.fixture
def bad_checkpoint(tmp_path):
    p = tmp_path / "bad.pt"
    p.write_bytes(b"not a checkpoint at all\n")
    return p


@pytest.mark.parametrize(
    "argv",
    [
        [
            "tracker",
            "eval",
            "siamrpn-tiny-v1",
            "--checkpoint",
            "{ckpt}",
            "--sequences",
            "1",
            "--frames",
            "4",
            "--no-progress",
        ],
        ["profile", "siamrpn-tiny-v1", "--checkpoint", "{ckpt}", "--frames", "2", "--out", "{tmp}/p.yaml"],
        ["train", "--out", "{ckpt}", "--resume", "--no-progress"],
    ],
    ids=["tracker-eval", "profile", "train-resume"],
)
def test_bad_checkpoint_is_one_line_and_exit_2(argv, bad_checkpoint, tmp_path, capsys):
    argv = [a.format(ckpt=bad_checkpoint, tmp=tmp_path) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("pvtpp")]
    assert len(lines) == 1 and lines[0].startswith("pvtpp: error: ") and str(bad_checkpoint) in lines[0]
    assert "Traceback" not in err
