"""All batch scenarios of the suite, one registry over the per-chapter scenario modules.

Each module defines ``SCENARIOS: dict[str, Scenario]`` (:class:`core.scenarios.Scenario`):
``scenarios`` (Ch. 7 and 11, PI/CPP/anti-windup), ``scenarios_control`` (Ch. 8-10, LQG/H-inf/PID),
``scenarios_wind`` (Ch. 5), and later chapters as they land.
"""
from __future__ import annotations

import importlib

from .scenarios import Scenario, run_in

MODULES = ('scenarios', 'scenarios_control', 'scenarios_wind', 'scenarios_rf', 'scenarios_tlc',
           'scenarios_drive', 'scenarios_targets', 'scenarios_ident', 'scenarios_control2')


def _collect() -> dict[str, Scenario]:
    out: dict[str, Scenario] = {}
    for mod in MODULES:
        try:
            m = importlib.import_module(f'{__package__}.{mod}')
        except ModuleNotFoundError as exc:
            if exc.name == f'{__package__}.{mod}':
                continue          # that chapter has not landed
            raise
        for name, sc in m.SCENARIOS.items():
            if name in out:
                raise RuntimeError(f'scenario {name!r} registered twice ({mod})')
            out[name] = sc
    return out


SCENARIOS: dict[str, Scenario] = _collect()


def list_scenarios() -> list[str]:
    return list(SCENARIOS)


def run_scenario(name: str) -> dict:
    """Run the scenario ``name``; KeyError (listing the valid names) if unknown."""
    return run_in(SCENARIOS, name)
