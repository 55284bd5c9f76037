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
