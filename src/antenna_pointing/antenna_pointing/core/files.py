"""Reading the operator's input files (predicts, TLC tables, recordings) without surprises,
and writing a file the station depends on (a TLC table) without losing the old one.

A path that is not a regular file (a directory, /dev/zero, a FIFO), a file beyond
`MAX_INPUT_FILE_BYTES` or one that is not UTF-8 text is refused with a ValueError that says why,
before anything is read: a service request with a bad path never hangs or exhausts a node.
:func:`replace_atomically` writes a new version of a file next to it and swaps it in whole.
"""
from __future__ import annotations

import errno
import io
import os
import shutil
import stat
from contextlib import contextmanager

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


#: fsync errors that mean "this file cannot be synced" (fsync(2): a file that does not support
#: synchronization), not a failed write: VirtualBox shared folders and some network mounts give
#: EINVAL, others EROFS or ENOTSUP. Taken as write errors they stopped the recording at its first
#: 2-s flush, a recording that had worked before the fsync (review rec2-3); the recorder now
#: goes on without the fsync and says so (``record.Recorder.fsync_note``), and
#: :func:`replace_atomically` writes without it. EIO, ENOSPC, EDQUOT stay write errors.
FSYNC_UNSUPPORTED = frozenset({errno.EINVAL, errno.EROFS, errno.ENOTSUP, errno.EOPNOTSUPP})


def _open_sibling(target: str, existing: bool) -> tuple[int, str]:
    """A new file next to `target` (same directory, so same filesystem: os.replace is a
    rename), created O_EXCL. Its name is short, `.` + at most 32 characters of the target's +
    8 hex + `.tmp`, 46 at most: `target`'s name + 20 characters failed with ENAMETOOLONG for a
    name over 235 characters, which open() takes (review helper-146, F1). Over an `existing`
    file it is made 0o600, the old mode set (fchmod) before anything is written; a new file gets
    0o666 less the umask, as open(path, 'w') gives. (Not tempfile.mkstemp: always 0o600, it
    would need the umask, which cannot be read without setting it, for a new file.)"""
    d, base = os.path.split(target)
    mode = 0o600 if existing else 0o666
    for _ in range(100):
        tmp = os.path.join(d, f'.{base[:32]}.{os.urandom(4).hex()}.tmp')
        try:
            return os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, mode), tmp
        except FileExistsError:
            continue
    raise FileExistsError(errno.EEXIST, 'no free temporary file name', target)


#: os.replace errors after which the finished temporary file is copied into the target in
#: place: EBUSY, the target is a mount point (a file bind-mounted into a container: `docker run
#: -v /host/x.tlc.csv:/ws/x.tlc.csv`); EXDEV, across filesystems (an overlay's lower layer).
REPLACE_IN_PLACE_ERRNOS = frozenset({errno.EBUSY, errno.EXDEV})
#: Errors creating the temporary file that mean "this directory cannot be written"; with the
#: target itself writable it is written in place (a writable table in a read-only directory).
SIBLING_DENIED_ERRNOS = frozenset({errno.EACCES, errno.EPERM, errno.EROFS})


def _fsync(f) -> None:
    f.flush()
    try:
        os.fsync(f.fileno())
    except OSError as exc:
        if exc.errno not in FSYNC_UNSUPPORTED:
            raise


def _copy_in_place(source: str, target: str) -> None:
    """Copy the finished temporary file `source` into `target`, truncated and rewritten in
    place (its inode, owner, mode and hard links kept), fsynced."""
    with open(source, 'rb') as src, open(target, 'wb') as out:
        shutil.copyfileobj(src, out)
        _fsync(out)


@contextmanager
def replace_atomically(path, newline: str = '', notes: list | None = None,
                       binary: bool = False):
    """``with replace_atomically(path) as f: f.write(...)``: the text goes to a temporary file
    in the directory of `path`'s real file, which is flushed, fsynced and then renamed over it
    (``os.replace``, atomic on POSIX); on any error it is removed and `path` is as it was.

    Written in place (truncated, then row by row), a TLC table build that failed midway (a
    full disk: ENOSPC, EFBIG) or was killed left a partial file where the good table had been,
    usually the station's ``table_file``: the next start of tlc_lookup refused it
    (StartupError) and, in lock-step, the whole loop froze at tick 0 (audit helper-133, F1).
    A symlink keeps pointing at its file (the file it names is replaced), and the file keeps
    its permission bits and, best effort, its owner and group (fchown; refused, EPERM, to a
    user who does not own it: the writer's then). A path that exists and is not a regular file
    (/dev/null, a FIFO) is written in place: there is nothing to keep, and os.replace would put
    a file where the device or pipe was. A filesystem that cannot fsync
    (:data:`FSYNC_UNSUPPORTED`) is written without it.

    Written in place instead, once the new content is complete (in the fsynced temporary file,
    or in memory when no temporary file can be made), as the old open(path, 'w') did (review
    helper-146, F1): a target that os.replace cannot replace (:data:`REPLACE_IN_PLACE_ERRNOS`:
    a bind-mounted file), a writable target in a directory that cannot be written
    (:data:`SIBLING_DENIED_ERRNOS`), and a file with hard links (st_nlink > 1: a rename would
    leave the other names on the old table). Only a crash during that copy can then leave a
    partial file. Each such write appends its reason to `notes` (a list, when given: the
    caller logs or prints it; :meth:`core.tlc.TlcTable.to_file` returns it).

    ``binary``: the file is opened for bytes (``newline`` unused): a .npz slew recording
    (``np.savez`` to the file object; audit helper-161, L4)."""
    path = os.fspath(path)

    def opened(target_or_fd):
        return (open(target_or_fd, 'wb') if binary
                else open(target_or_fd, 'w', newline=newline))
    target = os.path.realpath(path)
    try:
        st = os.stat(target)
    except FileNotFoundError:
        st = None
    if st is not None and not stat.S_ISREG(st.st_mode):
        with opened(path) as f:
            yield f
        return

    if st is not None and not os.access(target, os.W_OK):
        # (as open(path, 'w'): a renamed-over 0o444 table was replaced: review helper-146)
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), path)

    def note(why: str) -> None:
        if notes is not None:
            notes.append(f'{path}: written in place, not replaced atomically ({why}); only a '
                         'crash during the copy could leave a partial file')

    in_place = None if st is None or st.st_nlink <= 1 else \
        f'it has {st.st_nlink} hard links, which a rename would leave on the old file'
    copying = False
    try:
        fd, tmp = _open_sibling(target, st is not None)
    except OSError as exc:
        if exc.errno not in SIBLING_DENIED_ERRNOS or st is None or \
                not os.access(target, os.W_OK):
            raise
        # the directory cannot be written, the file can: the finished text, from memory
        buf = io.BytesIO() if binary else io.StringIO(newline='\n')
        yield buf
        with opened(target) as out:
            out.write(buf.getvalue())
            _fsync(out)
        note(f'its directory {os.path.dirname(target)!r} is not writable: {exc.strerror}')
        return
    try:
        if st is not None:
            try:                 # (before the mode: a chown clears the set-id bits)
                os.fchown(fd, st.st_uid, st.st_gid)
            except OSError:      # (EPERM: not the owner; vfat has no owners: the writer's)
                pass
            try:
                os.fchmod(fd, stat.S_IMODE(st.st_mode))
            except OSError:      # (vfat and some network mounts have no modes: keep the default)
                pass
        with (os.fdopen(fd, 'wb') if binary else os.fdopen(fd, 'w', newline=newline)) as f:
            fd = -1              # (closed with f from here on)
            yield f
            _fsync(f)
        if in_place is None:
            try:
                os.replace(tmp, target)
                tmp = None
            except OSError as exc:
                if exc.errno not in REPLACE_IN_PLACE_ERRNOS:
                    raise
                in_place = (f'it cannot be renamed over, {errno.errorcode[exc.errno]}: '
                            f'{exc.strerror}: a mount point, e.g. a bind-mounted file')
        if in_place is not None:
            copying = True
            _copy_in_place(tmp, target)
            note(in_place)
    except BaseException as exc:
        if fd >= 0:
            os.close(fd)
        if copying and isinstance(exc, OSError):
            # (the target is partial now: the complete new content is kept, and named)
            raise OSError(exc.errno, f'{exc.strerror} writing {target!r} in place; the new '
                          f'content is kept, complete, in {tmp!r}') from exc
        if tmp is not None and not copying:
            try:
                os.unlink(tmp)
            except OSError:
                pass
        raise
    if tmp is not None:          # (copied in place: the temporary file is done with)
        os.unlink(tmp)
    else:
        _sync_directory(os.path.dirname(target))


def _sync_directory(directory: str) -> None:
    """fsync a directory, best effort: the rename is durable only once its directory is (on a
    filesystem without a journal covering it a power loss could undo it, see record.py)."""
    try:
        dfd = os.open(directory or '.', os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(dfd)
    except OSError:
        pass
    finally:
        os.close(dfd)
