"""Reading the operator's input files (predicts, TLC tables, recordings) without surprises.

A path that is not a regular file (a directory, /dev/zero, a FIFO), a file beyond
`MAX_INPUT_FILE_BYTES` or one that is not UTF-8 text is refused with a ValueError that says why,
before anything is read: a service request with a bad path never hangs or exhausts a node.
"""
from __future__ import annotations

import os

#: Largest input file read (bytes); a 1-s predicts table for a day is about 3 MB, so this is
#: three weeks of it. (256 MiB let one request take about 38 s and 4 GB to parse: an audit.)
MAX_INPUT_FILE_BYTES = 64 * 1024 * 1024


def check_input_file(path, what: str = 'file') -> str:
    """`path` as a string if it names a readable regular file of sane size; else ValueError."""
    path = os.fspath(path)
    if not path:
        raise ValueError(f'no {what} given')
    if not os.path.isfile(path):
        why = 'no such file' if not os.path.exists(path) else 'not a regular file'
        raise ValueError(f'cannot read {what} {path!r}: {why}')
    size = os.path.getsize(path)
    if size > MAX_INPUT_FILE_BYTES:
        raise ValueError(f'cannot read {what} {path!r}: {size} bytes, more than '
                         f'{MAX_INPUT_FILE_BYTES}')
    return path


def _read_unsized_lines(path: str, what: str) -> list[str]:
    """The lines of a file that reports no size (a /proc file, or empty), read in binary with
    the bytes counted, a line at most the rest of the limit: /proc/self/pagemap (0 bytes, no
    newline) was read without end, 300 MB/s until the node would be killed (audit helper-67;
    counted in characters, a multibyte file passed the limit, review helper-68)."""
    lines: list[str] = []
    total = 0
    with open(path, 'rb') as f:
        while True:
            raw = f.readline(MAX_INPUT_FILE_BYTES + 1 - total)
            if not raw:
                break
            total += len(raw)
            if total > MAX_INPUT_FILE_BYTES:
                raise ValueError(f'cannot read {what} {path!r}: more than '
                                 f'{MAX_INPUT_FILE_BYTES} bytes')
            try:
                line = raw.decode('utf-8-sig' if not lines else 'utf-8')
            except UnicodeDecodeError as exc:
                raise ValueError(f'cannot read {what} {path!r}: not UTF-8 text ({exc.reason} '
                                 f'on line {len(lines) + 1})') from None
            lines.append(line.rstrip('\r\n'))
    return lines


def read_text_lines(path, what: str = 'file') -> list[str]:
    """The lines of a UTF-8 text file (newlines stripped); ValueError with the reason."""
    path = check_input_file(path, what)
    lines: list[str] = []
    try:
        if os.path.getsize(path) == 0:
            return _read_unsized_lines(path, what)
        # utf-8-sig: a byte-order mark (a CSV saved by a spreadsheet) is not part of the text
        with open(path, newline='', encoding='utf-8-sig') as f:
            # line by line (the file is read in chunks): one read() and splitlines() of a
            # 54-MB predicts file held the GIL for 0.17 s, a gap in a node's servo stream
            for line in f:
                lines.append(line.rstrip('\r\n'))
    except OSError as exc:
        raise ValueError(f'cannot read {what} {path!r}: {exc.strerror or exc}') from None
    except UnicodeDecodeError as exc:
        # (exc.start counts within the chunk being decoded, not the file: the line is named)
        raise ValueError(f'cannot read {what} {path!r}: not UTF-8 text ({exc.reason} on or '
                         f'after line {len(lines) + 1})') from None
    return lines
