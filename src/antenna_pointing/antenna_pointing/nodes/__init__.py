"""The rclpy nodes: thin adapters over :mod:`antenna_pointing.core`.

A node's matrices are small (at most a few dozen states), too small for BLAS threads to help;
OpenBLAS's idle threads spin, though, and take CPU from the servo loop and the other nodes of
the station (on the 2-CPU test machine the core test suite ran 30 % faster with one BLAS thread
per process). So every node process uses one BLAS thread unless the user's environment says
otherwise. This must run before numpy is imported, which is why it sits here.
"""
import os

for _var in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_var, '1')
