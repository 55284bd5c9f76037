"""pytest fixtures: a ROS loop of node processes per test (see ros_harness.py)."""
from __future__ import annotations

import os

import pytest

# Every process of the suite keeps DDS discovery on this machine: LOCALHOST forced, no peers,
# profiles or discovery server (review helper-175 F4; scripts/isolated does it for make test)
from antenna_pointing.demo import cwd_profile_reason, force_local_discovery  # noqa: E402

# (and a Fast DDS default profile file in the working directory, which every node started
# inherits, refused as scripts/isolated does: review-B F6)
_CWD_PROFILE = cwd_profile_reason()
if _CWD_PROFILE:
    raise pytest.UsageError(f'error: {_CWD_PROFILE}')
force_local_discovery(os.environ)
# One BLAS thread per process (as the nodes take, antenna_pointing/nodes/__init__.py): two
# workers on two CPUs with OpenBLAS's spinning threads ran the core tests 200 s instead of 140 s.
# The Makefile sets it too, since numpy may be imported before this file.
for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')


@pytest.fixture
def ros_loop(tmp_path):
    from ros_harness import RosLoop
    loop = RosLoop(tmp_path / 'logs')
    yield loop
    loop.close()


@pytest.fixture
def closing():
    """`closing(x)` registers an object (an in-process node driver) closed after the test."""
    made = []
    yield made.append
    for x in reversed(made):
        x.close()


#: the slowest integration tests (20-35 s each, most of it real-time waiting), started first:
#: xdist hands the first quarter of the tests out at once, and a long test collected late was
#: the last minute of a run on one worker while the other idled (38 % idle CPU on average)
SLOW_FIRST = (
    'test_tlc_table_reduces_true_beam_error',
    'test_rf_closed_loop_conscan_then_monopulse_and_bad_params',
    'test_white_noise_test_recorded_and_identified',
    'test_soft_limits_stale_wind_and_refusals',
    'test_runtime_kp_change_changes_response',
    'test_switch_pi_lqg_hinf_while_tracking',
    'test_stopping_trajectory_holds_position',
    'test_stopping_controller_brakes_plant',
    'test_lockstep_is_deterministic_and_equals_the_in_process_loop',
    'test_recording_is_standard_ros2_mcap_and_reports',
    'test_loop_tracks_ramp',
    # (22-30 s in this session's runs)
    'test_crossed_stow_speeds_in_two_requests_refused_or_survived',
    'test_a_dead_design_worker_is_replaced',
    'test_dither_at_runtime_lowers_low_rate_tracking_error',
)


def pytest_collection_modifyitems(config, items):
    rank = {name: i for i, name in enumerate(SLOW_FIRST)}
    items.sort(key=lambda item: rank.get(getattr(item, 'originalname', item.name), len(rank)))
