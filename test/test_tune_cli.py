"""`antenna-pointing tune lqg` (tune_cli.main) with a tiny maxiter."""
import io
import json
import subprocess
import sys
import textwrap

import pytest
import yaml

from antenna_pointing import tune_cli


def test_tune_lqg_writes_yaml(tmp_path):
    out = tmp_path / "lqg.yaml"
    buf = io.StringIO()
    rc = tune_cli.main(["lqg", "--axis", "el", "--maxiter", "4", "--out", str(out),
                        "--constrain", "t_s<=20", "--constrain", "f_o>=0.1",
                        "--v-u", "1e6"], out=buf)
    assert rc == 0
    text = buf.getvalue()
    assert "[  1] index" in text and "best after" in text and "wrote" in text
    doc = yaml.safe_load(out.read_text())
    p = doc["/position_controller"]["ros__parameters"]
    assert p["controller_type"] == "lqg"
    # tuned on the EL model: the EL axis' own weights (lqg_el_separate), the AZ ones untouched
    assert p["lqg_el_separate"] is True and "lqg_q_i" not in p
    assert p["lqg_el_q_i"] > 0 and p["lqg_el_q_p"] > 0 and len(p["lqg_el_q_f"]) == 1
    assert p["lqg_v_u"] == pytest.approx(1e6)


@pytest.mark.parametrize("argv", [["lqg", "--constrain", "t_s=5"],
                                  ["lqg", "--constrain", "nope>=1"],
                                  ["lqg", "--weight", "x=1"], ["lqg", "--maxiter", "0"],
                                  ["lqg", "--v-u", "-1"], ["lqg", "--v-u", "nan"]])
def test_bad_input(argv, capsys):
    assert tune_cli.main(argv) == 2
    assert "error:" in capsys.readouterr().err


LOAD_PROBE = textwrap.dedent('''
    import json, sys
    import rclpy
    from antenna_pointing.nodes.common import ParameterBridge
    from antenna_pointing.nodes.position_controller import ALL_PARAMS
    rclpy.init(args=['--ros-args', '--params-file', sys.argv[1]])
    node = rclpy.create_node('position_controller')
    bridge = ParameterBridge(node, ALL_PARAMS)
    print(json.dumps({k: bridge.values[k] for k in ('controller_type', 'lqg_q_i', 'lqg_q_p',
                                                    'lqg_q_f', 'lqg_r', 'lqg_v_u',
                                                    'lqg_el_separate', 'lqg_el_q_p')}))
    node.destroy_node()
    rclpy.shutdown()
''')


def test_written_yaml_loads_into_position_controller(tmp_path):
    """The YAML is a ROS params file the node starts with: every weight a DOUBLE (an integral
    weight written as '3' would be an INTEGER, which the node's double parameter refuses)."""
    from antenna_pointing.core import tuning
    path = tuning.write_lqg_params_yaml(tmp_path / "lqg.yaml",
                                        dict(q_i=3.0, q_p=10.0, q_f=(5.0, 1e-7)), v_u=1e6)
    p = yaml.safe_load(path.read_text())["/position_controller"]["ros__parameters"]
    assert all(isinstance(v, float) for k, v in p.items()
               if k.startswith("lqg_") and not isinstance(v, (bool, list)))
    proc = subprocess.run([sys.executable, "-c", LOAD_PROBE, str(path)], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got == {"controller_type": "lqg", "lqg_q_i": 3.0, "lqg_q_p": 10.0,
                   "lqg_q_f": [5.0, 1e-7], "lqg_r": 1.0, "lqg_v_u": 1e6,
                   "lqg_el_separate": False, "lqg_el_q_p": 10.0}
    # the EL axis' own weights load too
    path = tuning.write_lqg_params_yaml(tmp_path / "lqg_el.yaml",
                                        dict(q_i=1.0, q_p=30.0, q_f=(2.0,)), axis="el")
    proc = subprocess.run([sys.executable, "-c", LOAD_PROBE, str(path)], capture_output=True,
                          text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["lqg_el_separate"] is True and got["lqg_el_q_p"] == 30.0
    assert got["lqg_q_p"] == 10.0                          # AZ: the node's default


@pytest.mark.parametrize("argv", [["--q-i", "nan"], ["--q-p", "inf"], ["--q-i", "-1"],
                                  ["--q-p", "-0.5"], ["--q-f", "1", "nan"], ["--q-f", "-1"],
                                  ["--q-f", "inf"], ["--weight", "e_w=-1"],
                                  ["--weight", "e_w=1e999"], ["--constrain", "t_s<=1e999"],
                                  ["--constrain", "t_s<=1e"]])
def test_bad_weights_are_refused_and_nothing_written(argv, tmp_path, capsys):
    out = tmp_path / "w.yaml"
    assert tune_cli.main(["lqg", "--maxiter", "1", "--out", str(out), *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
    assert argv[0] in err and not out.exists()


def test_q_f_longer_than_the_model_is_refused_with_the_mode_count(tmp_path, capsys):
    from antenna_pointing.core.model_prep import design_model_34m
    n = len(design_model_34m("az").mode_sizes)
    out = tmp_path / "w.yaml"
    argv = ["lqg", "--maxiter", "1", "--out", str(out), "--q-f", *["1"] * (n + 1)]
    assert tune_cli.main(argv) == 2
    err = capsys.readouterr().err
    assert f"--q-f has {n + 1} entries" in err and f"has {n} flexible mode" in err, err
    assert not out.exists()


def test_out_path_checked_before_tuning(tmp_path, capsys, monkeypatch):
    from antenna_pointing.core import tuning

    def no_tune(*a, **k):
        raise AssertionError("tuned before --out was checked")
    monkeypatch.setattr(tuning, "fine_tune", no_tune)
    for out, why in ((tmp_path / "nonexistent_dir" / "out.yaml", "does not exist"),
                     (tmp_path, "is a directory")):
        assert tune_cli.main(["lqg", "--maxiter", "1", "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert "--out" in err and why in err and "Traceback" not in err, err


def test_no_stabilizing_design_writes_no_yaml(tmp_path, capsys, monkeypatch):
    from antenna_pointing.core import tuning
    monkeypatch.setattr(tuning, "fine_tune", lambda *a, **k: {
        "weights": dict(q_i=3.0, q_p=10.0, q_f=(5.0,)), "index": float("inf"), "terms": {},
        "evaluations": 1})
    out = tmp_path / "w.yaml"
    assert tune_cli.main(["lqg", "--maxiter", "1", "--out", str(out)], out=io.StringIO()) == 1
    assert "no stabilizing LQG design" in capsys.readouterr().err
    assert not out.exists()


def test_a_missed_constraint_or_an_empty_q_f_writes_no_yaml(tmp_path, capsys):
    """The best design found is reported, not written, when it misses a constraint (t_s <= 1 s:
    best 2.97 s; it was written with exit 0); an empty --q-f (written as `lqg_q_f: []`, a file
    position_controller cannot load) is refused."""
    out = tmp_path / "t.yaml"
    assert tune_cli.main(["lqg", "--maxiter", "2", "--constrain", "t_s<=1", "--out", str(out)],
                         out=io.StringIO()) == 1
    err = capsys.readouterr().err
    assert "misses: t_s <= 1 (best" in err and "not written" in err, err
    assert not out.exists()
    assert tune_cli.main(["lqg", "--maxiter", "1", "--q-f", "--out", str(out)]) == 2
    assert "--q-f needs at least one value" in capsys.readouterr().err
    assert not out.exists()
