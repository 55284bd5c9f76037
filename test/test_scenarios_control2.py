"""Book checks of core/scenarios_control2.py (Ch. 10 Fig. 10.2-10.3, Ch. 8.5 Fig. 8.25)."""
import math
import warnings

import numpy as np
import pytest

from antenna_pointing.core import lmt, scenario_index
from antenna_pointing.core.scenarios import REL_TOL

warnings.filterwarnings("ignore")


@pytest.fixture(scope="module")
def fig10():
    return scenario_index.run_scenario("fig10_2_single_loop_rigid")


@pytest.fixture(scope="module")
def fig825():
    return scenario_index.run_scenario("fig8_25_lmt_configurations")


def test_registered():
    assert "scenarios_control2" in scenario_index.MODULES
    assert {"fig10_2_single_loop_rigid", "fig8_25_lmt_configurations"} <= set(
        scenario_index.list_scenarios())


@pytest.mark.parametrize("key", ["settling_time_s_with_velocity_loop",
                                 "settling_time_s_without_velocity_loop",
                                 "bandwidth_hz_with_velocity_loop",
                                 "bandwidth_hz_without_velocity_loop"])
def test_fig10_2_values(fig10, key):
    assert fig10["metrics"][key] == pytest.approx(fig10["book"][key], rel=REL_TOL)


def test_fig10_2_disturbance_rejection_better_without_velocity_loop(fig10):
    m = fig10["metrics"]
    assert m["disturbance_peak_without_velocity_loop"] < m["disturbance_peak_with_velocity_loop"]
    assert m["disturbance_iae_without_velocity_loop"] < m["disturbance_iae_with_velocity_loop"]
    assert m["disturbance_tf_max_without_velocity_loop"] < m["disturbance_tf_max_with_velocity_loop"]
    # Fig. 10.2b: the response with the velocity loop stays below its 0.04 axis limit
    assert 0.02 < m["disturbance_peak_with_velocity_loop"] < 0.04
    assert m["disturbance_rejection_better_without_velocity_loop"] is True


@pytest.mark.parametrize("axis", ["az", "el"])
def test_fig8_25_ordering(fig825, axis):
    m = fig825["metrics"]
    r = [m[f"rms_mdeg_{k}_{axis}"] for k in ("pp", "pl", "lp", "ll")]
    assert r[0] > r[1] > r[2] > r[3] > 0


@pytest.mark.parametrize("key", ["rms_mdeg_pp_az", "rms_mdeg_pp_el"])
def test_fig8_25_pp_calibration(fig825, key):
    """PP is the calibration (the gust torque k_T per axis, core.lmt.LMT_K_T, is chosen so that
    PP gives the book's 0.35 / 1.4 mdeg): this checks the fit, it reproduces nothing."""
    assert fig825["metrics"][key] == pytest.approx(fig825["book"][key], rel=1e-3)


@pytest.mark.parametrize("key", ["rms_mdeg_pl_az", "rms_mdeg_pl_el", "rms_mdeg_lp_az",
                                 "rms_mdeg_lp_el"])
def test_fig8_25_values(fig825, key):
    """Model predictions with that calibration."""
    assert fig825["metrics"][key] == pytest.approx(fig825["book"][key], rel=REL_TOL)


@pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
    "book miss (README, known misses): linear EL bandwidth PP 1.25 Hz (book 1.8), LP 6.5 (20), "
    "LL 11 (40); settling of the book's loop (CPP, anti-windup and limiters, Fig. 8.24) PL "
    "2.2 s (1.2, +84 %), LP 4.2 s (0.6, +600 %), LL 0.67 s (0.5, +33 %)"))
@pytest.mark.parametrize("key", ["bandwidth_hz_pp_el", "bandwidth_hz_lp_el",
                                 "bandwidth_hz_ll_el", "settling_time_s_pl_el_limited",
                                 "settling_time_s_lp_el_limited",
                                 "settling_time_s_ll_el_limited"])
def test_fig8_25_step_values_missing(fig825, key):
    assert fig825["metrics"][key] == pytest.approx(fig825["book"][key], rel=REL_TOL)


def test_fig8_25_pp_settling_of_the_books_loop(fig825):
    """Audit helper-167, F2: Fig. 8.24's settling times are of position loops with the command
    preprocessor and the limiters (Ch. 8.5.3); with them the PP step settles in 2.94 s (book
    3.0 s), while the raw linear step (no CPP, one-tick feedforward pulse) takes 3.9 s."""
    m, b = fig825["metrics"], fig825["book"]
    assert m["settling_time_s_pp_el_limited"] == pytest.approx(
        b["settling_time_s_pp_el_limited"], rel=REL_TOL)
    assert m["settling_time_s_pp_el"] > 1.3 * b["settling_time_s_pp_el_limited"]


def test_fig8_25_book_values_on_the_books_loop_and_kinds(fig825):
    """Audit helper-167, F1 / F2: the book's settling times sit on the *_limited metrics (the
    book's loop), the linear step metrics stay without a book value, and the PP rms rows are
    marked as the calibration of LMT_K_T."""
    b, m = fig825["book"], fig825["metrics"]
    for k in ("pp", "pl", "lp", "ll"):
        assert f"settling_time_s_{k}_el_limited" in b
        assert f"settling_time_s_{k}_el" not in b and f"settling_time_s_{k}_el" in m
    assert fig825["kinds"] == {"rms_mdeg_pp_az": "calibrated", "rms_mdeg_pp_el": "calibrated"}
    assert "CALIBRATED" in fig825["notes"] and "LINEAR loop" in fig825["notes"]


def test_fig8_25_step_values(fig825):
    key = "bandwidth_hz_pl_el"
    assert fig825["metrics"][key] == pytest.approx(fig825["book"][key], rel=REL_TOL)


@pytest.mark.xfail(strict=True, raises=AssertionError, reason=(
    "book miss (README, known misses): LL rms 0.006 mdeg AZ / 0.081 mdeg EL vs book 0.0012 / "
    "0.0057: with the LP velocity loop (the book: 'identical') our LMT-like model leaves the "
    "wind error above the position-loop bandwidth (11-25 Hz here, book 40 Hz); position-LQG "
    "weights q_p beyond 1e5-1e6 give no stabilizing dlqr solution on the 12-state design model"))
@pytest.mark.parametrize("axis", ["az", "el"])
def test_fig8_25_ll_value(fig825, axis):
    key = f"rms_mdeg_ll_{axis}"
    assert fig825["metrics"][key] == pytest.approx(fig825["book"][key], rel=REL_TOL)


def test_fig8_25_limited_steps_settle(fig825):
    """The 10-mdeg EL step through the controller objects with CPP and the 1 deg/s,
    0.5 deg/s^2 limits settles (3 %) for every configuration, LL fastest and within 1 s (book,
    Fig. 8.24: 0.5 s) -- without the LL CPP margin (core.lmt.CPP_LL) it would limit-cycle."""
    m = fig825["metrics"]
    t = {k: m[f"settling_time_s_{k}_el_limited"] for k in ("pp", "pl", "lp", "ll")}
    assert all(0.0 < v < 5.0 for v in t.values()), t
    assert t["ll"] < 1.0 and t["ll"] == min(t.values())
    c = lmt.LMTConfiguration("ll", "el")
    c.position_controller.set_params(cpp_accel_fraction=0.9)
    y = c.simulate(10.0, r_func=lambda _t: 0.01)["y"]
    assert np.max(np.abs(y[-2000:] - 0.01)) > 0.1 * 0.01       # still oscillating at 8-10 s


def test_fig8_25_improvement_factors(fig825):
    m = fig825["metrics"]
    # book: PL improves PP by 2.3 (AZ) / 1.9 (EL); LP by 30 / 10
    assert m["ratio_pp_pl_az"] == pytest.approx(2.3, rel=REL_TOL)
    assert m["ratio_pp_pl_el"] == pytest.approx(1.9, rel=REL_TOL)
    assert m["ratio_pp_lp_az"] == pytest.approx(30.0, rel=REL_TOL)
    assert m["ratio_pp_lp_el"] == pytest.approx(10.0, rel=REL_TOL)   # (was > 5: audit)


def test_lmt_velocity_loops():
    """Ch. 8.5.3: PI velocity loop bandwidth 1.0 Hz; Ch. 8.5.5: LQG velocity loop wider."""
    from antenna_pointing.core.metrics import bandwidth_hz
    for axis in ("az", "el"):
        bp = bandwidth_hz(lmt.p_velocity_loop_d(axis)[1, 0])
        bl = bandwidth_hz(lmt.velocity_loop_d(axis, "l")[1, 0])
        assert bp == pytest.approx(1.0, rel=REL_TOL)
        assert bl > 1.5 * bp


def test_lmt_object_simulation_matches_closed_loop():
    """The batch objects (controller stepped at 1 ms) agree with the linear closed loop."""
    import control as ct
    c = lmt.LMTConfiguration("pl", "el", limits=False, cpp=False)
    tq = c.gust_torque(3000, seed=3)
    sim = c.simulate(3.0, torque=tq)
    lin = ct.forced_response(c.closed_loop()[0, 1], sim["t"], tq).y[0]
    assert np.max(np.abs(sim["y"] - lin)) < 1e-9 + 1e-6 * np.max(np.abs(lin))
    step = lmt.LMTConfiguration("pp", "el").simulate(4.0, r_func=lambda t: 0.01)
    assert abs(step["y"][-1] - 0.01) < 0.0005          # settles with CPP + limits on


def _node_values(node: str, overrides: dict) -> dict:
    from importlib import import_module
    mod = import_module(f"antenna_pointing.nodes.{node}")
    return {s.name: s.default for s in mod.ALL_PARAMS} | overrides


@pytest.mark.parametrize("params_file, kind", [("lmt50m_ll.yaml", "ll"),
                                               ("lmt50m_ll.yaml", "lp"),
                                               ("lmt50m.yaml", "pp"),
                                               ("lmt50m.yaml", "pl")])
def test_lmt_configuration_through_the_node_core_objects(params_file, kind):
    """The LMT systems as the nodes run them (the params/ file's values over the descriptors'
    defaults; VelocityLoopPlant with that velocity loop, ControllerBank with that design
    model, stepped at 1 ms) follow the fig8_25 batch object of the same configuration: a
    10-mdeg EL step with CPP and limits, and the rms error in the same 12 m/s gust torque.
    The plant discretizes the continuous velocity loop (ZOH at 1 kHz); the batch uses the
    book's 1-ms digital loop (the LQG by Tustin), hence the small tolerance."""
    import yaml
    from pathlib import Path
    from antenna_pointing.core.model_prep import design_model_builtin
    from antenna_pointing.core.plant import VelocityLoopPlant
    from antenna_pointing.core.switching import ControllerBank
    from antenna_pointing.nodes import velocity_loop_plant as vlp
    doc = yaml.safe_load((Path(__file__).resolve().parents[1] / "params" / params_file)
                         .read_text())
    pv = _node_values("velocity_loop_plant", doc["/velocity_loop_plant"]["ros__parameters"])
    cv = _node_values("position_controller", doc["/position_controller"]["ros__parameters"])
    cv["controller_type"] = {"ll": "lqg", "lp": "pid", "pp": "pi", "pl": "lqg"}[kind]
    assert pv["velocity_controller"] == {"l": "lqg", "p": "pi"}[kind[0]]
    dt = 1.0 / cv["servo_rate_hz"]
    assert dt == lmt.DT_S
    weights = dict(q_i=cv["lqg_q_i"], q_p=cv["lqg_q_p"], q_f=tuple(cv["lqg_q_f"]))
    batch = lmt.LMTConfiguration(kind, "el", position_weights=weights)
    batch.position_controller.set_params(**{k: cv[k] for k in (
        "cpp_ko", "cpp_kv", "cpp_beta", "cpp_accel_fraction")})
    n = 3000
    torque = batch.gust_torque(n, seed=5)

    def node_run(r_el, tq):
        plant = VelocityLoopPlant(vlp.plant_config(pv), 0.0, 45.0)
        bank = ControllerBank(dt, cv, lambda axis: design_model_builtin(cv["design_model"],
                                                                         axis, dt))
        bank.reset(0.0, 45.0)
        y = np.empty(n)
        el = 45.0
        for k in range(n):
            y[k] = el - 45.0
            _, u_el, _ = bank.step(0.0, 45.0 + r_el, 0.0, 0.0, 0.0, el)
            s = plant.step(0.0, u_el, dt, disturbance={"el_torque_nm": tq[k]})
            el = s.el_deg
        return y

    step_node = node_run(0.01, np.zeros(n))
    step_batch = batch.simulate(n * dt, r_func=lambda t: 0.01)["y"]
    assert np.max(np.abs(step_node - step_batch)) < 0.03 * 0.01
    if kind == "ll":   # settled in 3 s (core.lmt.CPP_LL: no acceleration limit cycle)
        assert np.max(np.abs(step_node[-2000:] - 0.01)) < 0.03 * 0.01
    wind_node = node_run(0.0, torque)
    wind_batch = batch.simulate(n * dt, torque=torque)["y"]
    rms_node, rms_batch = (float(np.sqrt(np.mean(w[500:] ** 2))) for w in (wind_node,
                                                                              wind_batch))
    assert rms_node == pytest.approx(rms_batch, rel=0.03)


def test_audit_helper_164_lmt_wind_speed_and_torque_length_checked():
    """A negative wind speed gave the positive one's rms, NaN failed deep in scipy, and a torque
    array shorter than the run crashed part-way through (audit helper-164)."""
    c = lmt.LMTConfiguration("pp", "el")
    for bad in (-12.0, math.nan, math.inf):
        with pytest.raises(ValueError, match='mean_speed_m_s'):
            c.wind_rms_mdeg(bad)
    assert c.wind_rms_mdeg(0.0) == 0.0
    with pytest.raises(ValueError, match='torque has 5 samples, the run needs 10'):
        c.simulate(0.01, torque=np.zeros(5))
