"""Shared check of the CLI tests: bad user input gives one clear line on stderr, no traceback."""
from __future__ import annotations


def one_line_error(capsys, *words) -> str:
    """The single ``error: ...`` line the last CLI call wrote to stderr, holding ``words``."""
    err = capsys.readouterr().err
    assert 'Traceback' not in err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith('error: '), err
    for w in words:
        assert w in lines[0], (w, err)
    return lines[0]
