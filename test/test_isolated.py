"""scripts/isolated without iproute2 (audit helper-116): as root the private network namespace
no longer depends on `ip` (loopback up by python3's ioctl); where no namespace can be made it
says so on stderr; not root it passes the command through without a word."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ISOLATED = ROOT / 'scripts' / 'isolated'

#: run inside: its network namespace, the interfaces it sees, and a UDP datagram to itself on
#: 127.0.0.1 (which fails with the loopback down: ROS needs it)
INSIDE = '''
import json, os, socket
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.settimeout(2.0)
try:
    s.bind(("127.0.0.1", 0))
    s.sendto(b"ping", s.getsockname())
    lo_ok = s.recv(16) == b"ping"
except OSError:
    lo_ok = False
print(json.dumps({"netns": os.readlink("/proc/self/ns/net"),
                  "ifaces": [n for _, n in socket.if_nameindex()], "lo_ok": lo_ok,
                  "netns_env": os.environ.get("ANTENNA_ISOLATED_NETNS", "")}))
'''


def _bin(tmp_path, tools) -> Path:
    """A PATH of only `tools` (no `ip`), python3 the real interpreter (not a shim)."""
    d = tmp_path / 'bin'
    d.mkdir()
    for t in tools:
        (d / t).symlink_to(shutil.which(t))
    (d / 'python3').symlink_to(os.path.realpath(sys.executable))
    return d


def _run(path: Path):
    # (without the profile variables: a plain pytest run's own private copy was reported as
    # a user's profile, unset: review-D 2)
    env = {k: v for k, v in os.environ.items() if k not in (
        'ANTENNA_ISOLATED_NETNS', 'FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')}
    env['PATH'] = str(path)
    r = subprocess.run([str(ISOLATED), 'python3', '-c', INSIDE], env=env, capture_output=True,
                       text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1]), r.stderr


def _can_unshare() -> bool:
    return os.geteuid() == 0 and subprocess.run(
        ['unshare', '-n', 'true'], capture_output=True).returncode == 0


def test_isolated_without_ip_still_makes_the_namespace_or_says_why(tmp_path):
    ours = os.readlink('/proc/self/ns/net')
    assert shutil.which('ip', path=str(_bin(tmp_path, ('bash', 'env', 'id', 'unshare')))) is None
    got, err = _run(tmp_path / 'bin')
    assert got['lo_ok'], got                     # whatever the case, loopback works
    if _can_unshare():
        # its own namespace, loopback up and nothing else there, no warning
        # (the marker holds the namespace's id: one leaked elsewhere is not taken for it)
        assert got['netns'] != ours and got['netns_env'] in (got['netns'], 'unknown')
        assert got['ifaces'] == ['lo'] and err == ''
    elif os.geteuid() == 0:
        assert got['netns'] == ours and 'localhost discovery only' in err
    else:
        assert got['netns'] == ours and err == ''     # not root: passed through, silent


def test_isolated_keeps_dds_on_this_machine_whatever_the_environment_says(tmp_path):
    """Another discovery range, static peers or a DDS vendor profile (which can name peers
    elsewhere) given to a run are overridden and said on stderr; a namespace marker leaked
    from another shell is not taken for isolation: as root the run gets its own namespace
    (review helper-120)."""
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
           'ROS_STATIC_PEERS': '192.0.2.1', 'CYCLONEDDS_URI': '/tmp/x.xml',
           'FASTRTPS_DEFAULT_PROFILES_FILE': '/tmp/y.xml', 'ANTENNA_ISOLATED_NETNS': '1'}
    probe = ('import json, os; print(json.dumps({k: os.environ.get(k) for k in ('
             '"ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_STATIC_PEERS", "CYCLONEDDS_URI", '
             '"FASTRTPS_DEFAULT_PROFILES_FILE", "LO_UP_PY")} | '
             '{"netns": os.readlink("/proc/self/ns/net")}))')
    r = subprocess.run([str(ISOLATED), sys.executable, '-c', probe], env=env,
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout.strip().splitlines()[-1])
    assert got['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert all(got[k] is None for k in ('ROS_STATIC_PEERS', 'CYCLONEDDS_URI', 'LO_UP_PY')), got
    # the user's profile replaced by the loopback-only one beside the script (review-B F4)
    assert got['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(
        ISOLATED.resolve().parent / 'dds_localhost.xml'), got
    assert 'overridden' in r.stderr and 'ROS_STATIC_PEERS unset' in r.stderr, r.stderr
    assert 'FASTRTPS_DEFAULT_PROFILES_FILE unset' in r.stderr, r.stderr
    if _can_unshare():
        assert got['netns'] != os.readlink('/proc/self/ns/net'), got


def test_isolated_passes_signals_and_exit_codes_as_the_command_gives_them(tmp_path):
    """Without `ip` too (loopback up by Python) the command is exec'd from bash, not from
    Python: SIGPIPE keeps its default (`yes | head` ends 141, not "Broken pipe"), and the
    exit code is the command's (review helper-120)."""
    d = _bin(tmp_path, ('bash', 'env', 'id', 'unshare', 'yes', 'head', 'readlink'))
    # (without the profile variables: a plain pytest run's own private copy was reported as
    # a user's profile, unset: review-D 2)
    env = {k: v for k, v in os.environ.items() if k not in (
        'ANTENNA_ISOLATED_NETNS', 'FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')}
    env['PATH'] = str(d)
    r = subprocess.run([str(ISOLATED), 'bash', '-c', 'yes | head -1 >/dev/null; '
                        'echo ${PIPESTATUS[0]}; exit 42'], capture_output=True, text=True,
                       timeout=30, env=env)
    assert r.returncode == 42 and r.stdout.split() == ['141'], (r.returncode, r.stdout, r.stderr)


def test_isolated_as_root_without_a_namespace_warns_and_runs(tmp_path):
    """No `unshare` either: the command runs (no failure), on localhost discovery, and root is
    told on stderr; not root, nothing is said."""
    d = tmp_path / 'bin'
    d.mkdir()
    for t in ('bash', 'env', 'id'):
        (d / t).symlink_to(shutil.which(t))
    (d / 'python3').symlink_to(os.path.realpath(sys.executable))
    got, err = _run(d)
    assert got['netns'] == os.readlink('/proc/self/ns/net') and got['lo_ok']
    if os.geteuid() == 0:
        assert 'warning' in err and 'DDS stays on localhost discovery only' in err, err
    else:
        assert err == ''
