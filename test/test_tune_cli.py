"""`antenna-pointing tune lqg` (tune_cli.main) with a tiny maxiter."""
import io

import pytest
import yaml

from antenna_pointing import tune_cli


def test_tune_lqg_writes_yaml(tmp_path):
    out = tmp_path / "lqg.yaml"
    buf = io.StringIO()
    rc = tune_cli.main(["lqg", "--axis", "el", "--maxiter", "4", "--out", str(out),
                        "--constrain", "t_s<=20", "--constrain", "f_o>=0.1"], out=buf)
    assert rc == 0
    text = buf.getvalue()
    assert "[  1] index" in text and "best after" in text and "wrote" in text
    doc = yaml.safe_load(out.read_text())
    p = doc["/position_controller"]["ros__parameters"]
    assert p["controller_type"] == "lqg"
    assert p["lqg_q_i"] > 0 and p["lqg_q_p"] > 0 and len(p["lqg_q_f"]) == 1


@pytest.mark.parametrize("argv", [["lqg", "--constrain", "t_s=5"],
                                  ["lqg", "--constrain", "nope>=1"],
                                  ["lqg", "--weight", "x=1"], ["lqg", "--maxiter", "0"]])
def test_bad_input(argv, capsys):
    assert tune_cli.main(argv) == 2
    assert "error:" in capsys.readouterr().err
