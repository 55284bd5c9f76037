"""The parameter files in params/ name only declared parameters, with values their descriptors
accept (what `ros2 run ... --params-file` would load without a refusal), each key once, and
the nodes of one file agree with each other (servo rate, limits, the design model against the
plant's model)."""
from importlib import import_module
from pathlib import Path

import pytest
import yaml

from antenna_pointing.nodes.common import _plain_value, check_value

PARAMS_DIR = Path(__file__).resolve().parents[1] / "params"
NODES = ("velocity_loop_plant", "position_controller", "trajectory_predict",
         "wind_disturbance", "rf_sensor", "tlc_lookup")


class _UniqueKeyLoader(yaml.SafeLoader):
    """safe_load, refusing a key given twice in one mapping (safe_load keeps the last one
    without a word: a second `kp:` further down a section replaced the first; review
    helper-196, 1e)."""

    def construct_mapping(self, node, deep=False):
        keys = [self.construct_object(k, deep=deep) for k, _ in node.value]
        twice = sorted({k for k in keys if keys.count(k) > 1})
        if twice:
            raise yaml.constructor.ConstructorError(
                None, None, f"key(s) {twice} given twice", node.start_mark)
        return super().construct_mapping(node, deep=deep)


def _load(path):
    return yaml.load(path.read_text(), Loader=_UniqueKeyLoader)


def _values(doc, node):
    """The parameters `node` runs with from the file `doc`: its defaults and the file's."""
    v = {s.name: s.default for s in import_module(f"antenna_pointing.nodes.{node}").ALL_PARAMS}
    v.update((doc.get(f"/{node}") or {}).get("ros__parameters", {}))
    return v


def test_a_key_given_twice_is_caught():
    with pytest.raises(yaml.constructor.ConstructorError, match=r"\['kp'\] given twice"):
        yaml.load("/position_controller:\n  ros__parameters:\n    kp: 0.6\n    kp: 1.6\n",
                  Loader=_UniqueKeyLoader)


@pytest.mark.parametrize("path", sorted(PARAMS_DIR.glob("*.yaml")), ids=lambda p: p.name)
def test_the_nodes_of_a_params_file_agree(path):
    """Review helper-196, 1c: a file with the plant at 1000 Hz and the controller at 50 Hz, or
    controller limits above the plant's, or a design model of another antenna passed the check
    above and showed only at run time (ERROR, LOOP_MISMATCH). The plant, the controller and
    rf_sensor run at one servo rate; the controller's rate and acceleration limits are the
    plant's; the design model is the plant's model (the LMT's LQG velocity loop: lmt50m_lqg);
    single-loop control goes with a plant without its velocity loop."""
    doc = _load(path)
    plant, ctl, rf = (_values(doc, n) for n in ("velocity_loop_plant", "position_controller",
                                                "rf_sensor"))
    assert plant["servo_rate_hz"] == ctl["servo_rate_hz"] == rf["servo_rate_hz"], path.name
    for k in ("rate_limit_deg_s", "accel_limit_deg_s2"):
        assert ctl[k] == plant[k], f"{path.name}: {k} controller {ctl[k]} plant {plant[k]}"
    design = plant["model"] + ("_lqg" if plant["velocity_controller"] == "lqg" else "")
    assert ctl["design_model"] == design, path.name
    assert ctl["single_loop"] is (not plant["velocity_loop"]), path.name


@pytest.mark.parametrize("path", sorted(PARAMS_DIR.glob("*.yaml")), ids=lambda p: p.name)
def test_params_file_is_valid(path):
    doc = _load(path)
    assert doc, path
    for section, body in doc.items():
        node = section.strip("/")
        assert node in NODES, f"{path.name}: unknown node section {section!r}"
        specs = {s.name: s for s in import_module(f"antenna_pointing.nodes.{node}").ALL_PARAMS}
        for name, value in body["ros__parameters"].items():
            assert name in specs, f"{path.name}: {node} has no parameter {name!r}"
            reason = check_value(specs[name], _plain_value(specs[name], value))
            assert reason is None, f"{path.name}: {node}.{name}: {reason}"
            s = specs[name]
            if s.min is not None and isinstance(value, (int, float)) \
                    and not isinstance(value, bool):
                assert s.min <= value <= s.max, f"{path.name}: {node}.{name} out of range"
