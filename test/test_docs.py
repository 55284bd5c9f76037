"""The README documents every node parameter and every topic the nodes use."""
from pathlib import Path

from antenna_pointing.docs import NODE_MODULES, node_params, params_section

README = (Path(__file__).resolve().parents[1] / 'README.md').read_text()


def test_readme_lists_every_parameter():
    missing = [f'{node}.{s.name}' for node in NODE_MODULES
               for s in (node_params(node) or []) if f'`{s.name}`' not in README]
    assert not missing, f'README.md lacks parameters {missing}: python -m antenna_pointing.docs --readme'


def test_readme_parameter_tables_are_the_descriptors():
    """The tables are what the descriptors say now (defaults, ranges, descriptions), not only
    names that appear somewhere in the README."""
    begin, end = '<!-- params:begin -->', '<!-- params:end -->'
    block = README[README.index(begin) + len(begin):README.index(end)]
    assert block.strip() == params_section().strip(), \
        'README.md parameter tables are stale: python -m antenna_pointing.docs --readme'


def test_readme_lists_every_topic():
    for topic in ('/pointing_command', '/encoder', '/velocity_command', '/servo_state',
                  '/joint_states', '/diagnostics'):
        assert f'`{topic}`' in README, topic


def test_readme_starts_with_the_two_commands():
    head = README.splitlines()[:5]
    assert any('make demo' in ln for ln in head) and any('make test' in ln for ln in head)
