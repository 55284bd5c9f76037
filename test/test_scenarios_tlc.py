"""Ch. 13 scenarios against the book (+-30 %, core.scenarios.REL_TOL); misses are documented."""
import json

import pytest

from antenna_pointing.core.scenarios import REL_TOL
from antenna_pointing.core.scenarios_tlc import SCENARIOS


@pytest.fixture(scope='module')
def tilt():
    return SCENARIOS['sec13_3_axis_tilt'].run()


@pytest.fixture(scope='module')
def table():
    return SCENARIOS['table13_1_tlc_on_off'].run()


def test_registered_in_scenario_index():
    from antenna_pointing.core.scenario_index import SCENARIOS as ALL
    assert 'sec13_3_axis_tilt' in ALL and 'table13_1_tlc_on_off' in ALL


def test_axis_tilt_recovered(tilt):
    m = tilt['metrics']
    assert abs(m['tilt_amplitude_mdeg'] - 4.2) < 0.2
    assert abs(m['tilt_phase_error_deg']) < 3.0
    json.dumps(tilt)


@pytest.mark.parametrize('key', ['pp_mdeg_el_off', 'pp_mdeg_xel_off', 'pp_mdeg_el_on',
                                 'reduction_el', 'reduction_xel'])
def test_table13_1_within_tolerance(table, key):
    m, b = table['metrics'], table['book']
    assert m[key] == pytest.approx(b[key], rel=REL_TOL), (key, m[key], b[key])


def test_table13_1_rows_that_follow_from_the_seed_are_marked(table):
    """Audit helper-167, F1: the track seed was chosen for the off-table rows; the predicted
    rows (the table's prediction on the same track) and the reductions (off / on) follow from
    that choice, and are marked 'seed chosen' with them."""
    k = table['kinds']
    for key in ('pp_mdeg_el_off', 'pp_mdeg_xel_off', 'reduction_el', 'reduction_xel',
                'pp_mdeg_el_predicted', 'pp_mdeg_xel_predicted'):
        assert k[key] == 'seed chosen', key
    assert 'pp_mdeg_el_on' not in k and 'pp_mdeg_xel_on' not in k


#: book misses (README, known misses), kept as strict xfails with the numbers
TABLE13_1_MISSES = {
    'pp_mdeg_xel_predicted': "the track seed is the one whose off-table errors are closest to "
    "Table 13.1 (XEL off 18.2 vs 20.4); in this model XEL off equals the table prediction "
    "below 72 deg, so the predicted XEL is 18.4 mdeg against the book's 12 (+53 %): no seed "
    "of 0-7 meets both",
    'pp_mdeg_xel_on': "XEL with the table on 1.45 mdeg against the book's 2.2 (-34 %): the "
    "book's value is measured RF beam data (0.72 mdeg std, Ch. 13.6), the simulated beam has "
    "no RF measurement noise (audit helper-60: it had been counted within tolerance)",
}


@pytest.mark.parametrize('key', [pytest.param(k, marks=pytest.mark.xfail(
    strict=True, raises=AssertionError, reason='book miss: ' + why))
    for k, why in TABLE13_1_MISSES.items()])
def test_table13_1_misses(table, key):
    m, b = table['metrics'], table['book']
    assert m[key] == pytest.approx(b[key], rel=REL_TOL)


def test_table13_1_xel_on_below_the_book_and_a_fifth_of_off(table):
    """Measured, not the book's value (see the strict xfails above): with the table on the XEL
    error is no worse than the book's and below a fifth of the error without it."""
    m = table['metrics']
    assert m['pp_mdeg_xel_on'] < table['book']['pp_mdeg_xel_on'] * (1 + REL_TOL)
    assert m['pp_mdeg_xel_on'] < m['pp_mdeg_xel_off'] / 5


def test_z_is_removed_by_the_servo(table):
    """Fig. 13.11: Z is seen by the encoder and removed by the az servo, so the XEL error
    without table is the -Y sin(EL) prediction, not Z cos(EL) - Y sin(EL)."""
    m = table['metrics']
    assert m['pp_mdeg_xel_z_part_removed_by_servo'] > 1.0
    assert m['pp_mdeg_xel_off'] == pytest.approx(m['pp_mdeg_xel_predicted'], rel=0.1)
    assert m['pp_mdeg_el_off'] == pytest.approx(m['pp_mdeg_el_predicted'], rel=0.1)
