"""Imported last by each test worker's forkserver (ros_harness._forkserver): work every forked
node would otherwise repeat at its start, done once before the forks.

- The 34-m velocity-loop models a plant and a position controller build with their default
  parameters (`core.models.built_once` keeps them per process: a fork inherits them). Built
  cold they were 0.34 s of each position_controller start and 0.13 s of each plant's.
- rclpy's logger looks up its caller's module with `inspect` at the first message of a
  process: 0.15-0.23 s, most of it `os.path.realpath` over every imported module
  (`inspect.getmodule`'s file map, kept per process). Done here once, with the node modules'
  source lines cached as well.
- A node's first full garbage collection (`nodes.common.freeze_startup_objects`, 0.1-0.35 s
  over every object it inherited): the objects made here are collected and frozen here.

Nothing here changes what a node computes: the models are the same pure functions of their
arguments, handed out as copies; a node whose parameters ask for other models builds them.
"""
from __future__ import annotations

import gc
import inspect
import linecache
import sys


def _warm_models() -> None:
    from antenna_pointing.core.model_prep import design_model_builtin
    from antenna_pointing.core.plant import PlantConfig, VelocityLoopPlant
    VelocityLoopPlant(PlantConfig(model='dsn34m'))          # velocity_loop_plant's default
    for axis in ('az', 'el'):                               # position_controller's design models
        design_model_builtin('dsn34m', axis)


def _warm_inspect() -> None:
    for name, mod in list(sys.modules.items()):
        if name.startswith('antenna_pointing.nodes.') and getattr(mod, '__file__', None):
            linecache.getlines(mod.__file__)
    inspect.getframeinfo(sys._getframe())                  # fills inspect's module-file map


try:
    _warm_models()
    _warm_inspect()
    gc.collect()
    gc.freeze()
except Exception as exc:    # only speed is lost; a forkserver that died would start no node
    print(f'forkserver_warm: {exc!r} (nodes build their own models)', file=sys.stderr)
