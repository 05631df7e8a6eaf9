import pytest
import yaml

from pvtpp.cli import main
from pvtpp.config import from_dict
from pvtpp.train.config import TrainConfig


def test_print_config_shows_the_resolved_config_with_overrides(tmp_path, capsys):
    assert main(["train", "--print-config", "--set", "optim.epochs=3", "--set", "net.kind=visual"]) == 0
    data = yaml.safe_load(capsys.readouterr().out)
    cfg = from_dict(TrainConfig, data)  # every key, and it loads back
    assert cfg.optim.epochs == 3 and cfg.net.kind == "visual"
    assert data["data"]["synthetic"]["n_sequences"] == TrainConfig().data.synthetic.n_sequences
    assert not list(tmp_path.iterdir())
    assert main(["train", "--print-config", "--set", "optim.epoch=1"]) == 2
    assert "optim.epoch" in capsys.readouterr().err


def test_train_without_out_is_one_line_and_exit_2(capsys):
    assert main(["train", "--no-progress"]) == 2
    assert "--out is required" in capsys.readouterr().err


def test_train_help_shows_the_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    assert "(default: cpu)" in " ".join(capsys.readouterr().out.split())
