"""`antenna-pointing tune lqg` (tune_cli.main) with a tiny maxiter."""
import io
import json
import subprocess
import sys
import textwrap

import pytest
import yaml

from antenna_pointing import tune_cli


def test_tune_lqg_writes_yaml(tmp_path, monkeypatch):
    from antenna_pointing.core import tuning
    results = []
    real = tuning.fine_tune

    def keep(*a, **k):
        results.append(real(*a, **k))
        return results[-1]
    monkeypatch.setattr(tuning, "fine_tune", keep)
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
    # audit helper-76, L9: the written weights are the reported best ones (6 digits)
    best = results[0]["weights"]
    assert p["lqg_el_q_i"] == pytest.approx(best["q_i"], rel=1e-5)
    assert p["lqg_el_q_p"] == pytest.approx(best["q_p"], rel=1e-5)
    assert p["lqg_el_q_f"] == pytest.approx(list(best["q_f"]), rel=1e-5)
    assert f"q_i {best['q_i']:.6g}, q_p {best['q_p']:.6g}" in text
    # audit helper-76, L7: the model it was tuned on is pinned; the shared v_u (1e6) is not
    # written by an EL file (it overrode the AZ file's), but named in its header and output
    assert p["design_model"] == "dsn34m" and p["servo_rate_hz"] == 50.0
    assert "lqg_v_u" not in p and "lqg_r" not in p
    assert "lqg_v_u 1.0e+06" in out.read_text() and "design_model dsn34m" in out.read_text()
    assert "not written to an EL file" in text


@pytest.mark.parametrize("argv", [["lqg", "--constrain", "t_s=5"],
                                  ["lqg", "--constrain", "nope>=1"],
                                  ["lqg", "--weight", "x=1"], ["lqg", "--maxiter", "0"],
                                  ["lqg", "--v-u", "-1"], ["lqg", "--v-u", "nan"],
                                  ["lqg", "--v-u", "1e13"], ["lqg", "--q-p", "2e9"],
                                  ["lqg", "--wind-scale-deg-s", "0"],
                                  ["lqg", "--weight", "e_w=1", "--weight", "e_w=0"],
                                  ["lqg", "--constrain", "t_s<=5", "--constrain", "t_s<=3"],
                                  ["lqg", "--constrain", "t_s<=1", "--constrain", "t_s>=5"]])
def test_bad_input(argv, capsys):
    assert tune_cli.main(argv) == 2
    assert "error:" in capsys.readouterr().err


LOAD_PROBE = textwrap.dedent('''
    import json, sys
    import rclpy
    from antenna_pointing.nodes.common import ParameterBridge
    from antenna_pointing.nodes.position_controller import ALL_PARAMS
    for path in sys.argv[1:]:               # one process for every file: one line each
        rclpy.init(args=['--ros-args', '--params-file', path])
        node = rclpy.create_node('position_controller')
        bridge = ParameterBridge(node, ALL_PARAMS)
        print(json.dumps({k: bridge.values[k] for k in (
            'controller_type', 'lqg_q_i', 'lqg_q_p', 'lqg_q_f', 'lqg_r', 'lqg_v_u',
            'lqg_el_separate', 'lqg_el_q_p', 'lqg_el_q_f', 'lqg_w', 'design_model',
            'servo_rate_hz')}))
        node.destroy_node()
        rclpy.shutdown()
''')


def load_params_files(*paths) -> list[dict]:
    """The parameters position_controller starts with from each params file (LOAD_PROBE)."""
    proc = subprocess.run([sys.executable, "-c", LOAD_PROBE, *map(str, paths)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return [json.loads(line) for line in proc.stdout.strip().splitlines()[-len(paths):]]


def test_written_yaml_loads_into_position_controller(tmp_path):
    """The YAML is a ROS params file the node starts with: every weight a DOUBLE (an integral
    weight written as '3' would be an INTEGER, which the node's double parameter refuses)."""
    from antenna_pointing.core import tuning
    path = tuning.write_lqg_params_yaml(tmp_path / "lqg.yaml",
                                        dict(q_i=3.0, q_p=10.0, q_f=(5.0, 1e-7)), v_u=1e6)
    p = yaml.safe_load(path.read_text())["/position_controller"]["ros__parameters"]
    assert all(isinstance(v, float) for k, v in p.items()
               if k.startswith("lqg_") and not isinstance(v, (bool, list)))
    # audit helper-76, L9 / H1: every value at the node's bounds loads, with the model pinned
    # (a value past them is refused by write_lqg_params_yaml: test_tuning)
    at_max = tuning.write_lqg_params_yaml(tmp_path / "lqg_max.yaml",
                                          dict(q_i=1e9, q_p=0.0, q_f=(1e9, 0.0)), r=1e-9, w=1e9,
                                          v_u=1e12, design_model="dsn34m", servo_rate_hz=50.0)
    # the EL axis' own weights load too
    el = tuning.write_lqg_params_yaml(tmp_path / "lqg_el.yaml",
                                      dict(q_i=1.0, q_p=30.0, q_f=(2.0,)), axis="el")
    got, got_max, got_el = load_params_files(path, at_max, el)
    assert {k: got[k] for k in ("controller_type", "lqg_q_i", "lqg_q_p", "lqg_q_f", "lqg_r",
                                "lqg_v_u", "lqg_el_separate", "lqg_el_q_p")} == {
        "controller_type": "lqg", "lqg_q_i": 3.0, "lqg_q_p": 10.0,
        "lqg_q_f": [5.0, 1e-7], "lqg_r": 1.0, "lqg_v_u": 1e6,
        "lqg_el_separate": False, "lqg_el_q_p": 10.0}
    assert got_max["lqg_q_i"] == 1e9 and got_max["lqg_q_f"] == [1e9, 0.0]
    assert got_max["lqg_v_u"] == 1e12 and got_max["lqg_r"] == 1e-9 and got_max["lqg_w"] == 1e9
    assert got_max["design_model"] == "dsn34m" and got_max["servo_rate_hz"] == 50.0
    assert got_el["lqg_el_separate"] is True and got_el["lqg_el_q_p"] == 30.0
    assert got_el["lqg_q_p"] == 10.0                          # AZ: the node's default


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
    assert "--q-f: lqg_q_f needs at least one value" in capsys.readouterr().err
    assert not out.exists()


# --- audit helper-76 ------------------------------------------------------------------------

def _node_specs():
    pytest.importorskip("rclpy")
    from antenna_pointing.nodes import position_controller as pc
    return {s.name: s for s in pc.ALL_PARAMS}


def test_node_param_ranges_match_position_controller():
    """core.tuning keeps the node's parameter ranges ROS-free (the node module imports rclpy):
    they must be the ParamSpec ranges of position_controller (audit helper-76, H1), and every
    name the YAML writes a parameter of the node."""
    from antenna_pointing.core import tuning
    spec = _node_specs()
    for name, (lo, hi) in tuning.NODE_PARAM_RANGES.items():
        assert (spec[name].min, spec[name].max) == (lo, hi), name
    assert tuple(spec["design_model"].choices) == tuning.NODE_DESIGN_MODELS
    for name in tuning.SHARED_KEYS + ("controller_type", "lqg_el_separate"):
        assert name in spec


def _fake_design(monkeypatch, e_w_of=lambda w: 1.0 / w["q_p"], t_s=2.0):
    """fine_tune on a fake loop (fast): design_lqg returns the weights, performance_terms a
    finite index that falls with ``e_w_of``."""
    from antenna_pointing.core import tuning
    monkeypatch.setattr(tuning, "design_lqg", lambda model, **w: w)
    monkeypatch.setattr(tuning, "performance_terms", lambda g, plant=None, **k: dict(
        e_r=0.1, e_dmax=0.2, e_w=e_w_of(g), e_o=10.0, t_s=t_s, f_o=0.8, m_h=0.5, m_dmax=1.0))


def test_tuning_toward_the_bounds_writes_a_file_the_node_accepts(tmp_path, monkeypatch):
    """Audit helper-76, H1: from q_p = 9e8 the optimizer went to 2.5e9 and --v-u 1e13 was
    written: files position_controller refuses. An index that keeps falling with q_p and q_f
    now drives them to the node's 1e9 and no further; every written value passes the node's
    own check (nodes.common.check_value with its ParamSpecs)."""
    from antenna_pointing.nodes.common import check_value
    spec = _node_specs()
    _fake_design(monkeypatch, e_w_of=lambda w: 1.0 / w["q_p"] + 1.0 / w["q_f"][0])
    out = tmp_path / "max.yaml"
    buf = io.StringIO()
    rc = tune_cli.main(["lqg", "--maxiter", "40", "--q-p", "9e8", "--q-f", "5e8",
                        "--v-u", "1e12", "--weight", "e_w=1", "--out", str(out)], out=buf)
    assert rc == 0, buf.getvalue()
    p = yaml.safe_load(out.read_text())["/position_controller"]["ros__parameters"]
    assert p["lqg_q_p"] == 1e9 and p["lqg_v_u"] == 1e12
    for k, v in p.items():
        assert check_value(spec[k], v) is None, (k, v, check_value(spec[k], v))


def test_both_bounds_of_a_term_are_checked(tmp_path, monkeypatch, capsys):
    """Audit helper-76, M3: --constrain t_s<=5 --constrain t_s>=1 kept only t_s >= 1, and a
    design with t_s = 8 s was written with exit 0."""
    assert tune_cli.parse_constraints(["t_s<=5", "t_s>=1"], ("t_s",)) == {
        "t_s": [("<=", 5.0), (">=", 1.0)]}
    _fake_design(monkeypatch, t_s=8.0)
    out = tmp_path / "t.yaml"
    rc = tune_cli.main(["lqg", "--maxiter", "3", "--constrain", "t_s<=5", "--constrain",
                        "t_s>=1", "--out", str(out)], out=io.StringIO())
    assert rc == 1 and not out.exists()
    err = capsys.readouterr().err
    assert "t_s <= 5 (best 8)" in err and "t_s >= 1" not in err, err


def test_help_says_what_e_w_is_and_that_zero_weights_are_held(capsys):
    """Audit helper-76, L2 / M4: the help did not say e_w is a surrogate of arbitrary scale
    (not the book's mdeg in 24 km/h gusts), nor what a start weight of 0 does."""
    with pytest.raises(SystemExit):
        tune_cli.main(["lqg", "--help"])
    h = " ".join(capsys.readouterr().out.split())
    assert "SURROGATE" in h and "24 km/h" in h and "--wind-scale-deg-s" in h
    assert "0 = held at 0" in h and "[0, 1e9]" in h and "[0, 1e12]" in h


def test_an_out_that_is_no_yaml_is_refused_before_tuning(tmp_path, capsys, monkeypatch):
    """Audit helper-197, 10: `tune lqg --out slew.csv` overwrote a 7-MB inclinometer
    recording with the parameter YAML, exit 0. --out is a .yaml / .yml file."""
    from antenna_pointing.core import tuning
    monkeypatch.setattr(tuning, "fine_tune", lambda *a, **k: (_ for _ in ()).throw(
        AssertionError("tuned before --out was checked")))
    rec = tmp_path / "slew.csv"
    rec.write_text("t_s,az_deg\n0,0\n")
    assert tune_cli.main(["lqg", "--maxiter", "1", "--out", str(rec)]) == 2
    err = capsys.readouterr().err
    assert "the parameter file is written as .yaml or .yml (got '.csv')" in err, err
    assert "Traceback" not in err, err
    assert rec.read_text() == "t_s,az_deg\n0,0\n"
