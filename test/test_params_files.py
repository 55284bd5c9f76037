"""The parameter files in params/ name only declared parameters, with values their descriptors
accept (what `ros2 run ... --params-file` would load without a refusal)."""
from importlib import import_module
from pathlib import Path

import pytest
import yaml

from antenna_pointing.nodes.common import _plain_value, check_value

PARAMS_DIR = Path(__file__).resolve().parents[1] / "params"
NODES = ("velocity_loop_plant", "position_controller", "trajectory_predict",
         "wind_disturbance", "rf_sensor", "tlc_lookup")


@pytest.mark.parametrize("path", sorted(PARAMS_DIR.glob("*.yaml")), ids=lambda p: p.name)
def test_params_file_is_valid(path):
    doc = yaml.safe_load(path.read_text())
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
