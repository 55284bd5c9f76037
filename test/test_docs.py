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


def test_readme_is_left_as_it_is_when_a_node_module_cannot_be_imported(tmp_path, monkeypatch,
                                                                        capsys):
    """Audit helper-161, M2: without rclpy, `docs --readme` wrote empty parameter tables over
    README's (1486 lines to 1198), exit 0. It now refuses, exit 2, naming the module."""
    import importlib
    from antenna_pointing import docs
    readme = tmp_path / 'README.md'
    readme.write_text(README)
    real = importlib.import_module

    def import_module(name, *a, **k):
        if name == NODE_MODULES['rf_sensor']:
            raise ModuleNotFoundError("No module named 'rclpy'", name='rclpy')
        return real(name, *a, **k)
    monkeypatch.setattr(docs.importlib, 'import_module', import_module)
    monkeypatch.chdir(tmp_path)
    for argv in (['--readme'], []):
        assert docs.main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith('error:'), err
        assert NODE_MODULES['rf_sensor'] in err[0] and 'rclpy' in err[0]
    assert 'README.md left as it is' in (docs.main(['--readme']), capsys.readouterr().err)[1]
    assert readme.read_text() == README
    # an argument it does not know, or --scenarios without --readme: refused, not ignored
    monkeypatch.setattr(docs.importlib, 'import_module', real)
    for argv in (['--scenarios'], ['--readmee']):
        assert docs.main(argv) == 2
        assert capsys.readouterr().err.startswith('error:')
    assert readme.read_text() == README
