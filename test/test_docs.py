"""The README documents every node parameter and every topic the nodes use."""
from pathlib import Path

from antenna_pointing.docs import NODE_MODULES, node_params

README = (Path(__file__).resolve().parents[1] / 'README.md').read_text()


def test_readme_lists_every_parameter():
    missing = [f'{node}.{s.name}' for node in NODE_MODULES
               for s in (node_params(node) or []) if f'`{s.name}`' not in README]
    assert not missing, f'README.md lacks parameters {missing}: python -m antenna_pointing.docs --readme'


def test_readme_lists_every_topic():
    for topic in ('/pointing_command', '/encoder', '/velocity_command', '/servo_state',
                  '/joint_states', '/diagnostics'):
        assert f'`{topic}`' in README, topic


def test_readme_starts_with_the_two_commands():
    head = README.splitlines()[:5]
    assert any('make demo' in ln for ln in head) and any('make test' in ln for ln in head)
