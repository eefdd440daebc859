"""zeppelin_swarm: multi-UAV formation flight on ROS 2 Jazzy (rclpy or bare Cyclone DDS).

Importing the package sets one BLAS/OpenMP thread per process (``OPENBLAS_NUM_THREADS``,
``OMP_NUM_THREADS``, ``MKL_NUM_THREADS``), unless the environment already sets them. A swarm
runs a dozen processes on a few cores and its matrices are small (12 x 12 to a few hundred
rows); OpenBLAS's extra threads spin-wait after each call and take cores from the other
nodes: measured on Scenario 2 as processes (2 cores), a planner cycle of p50 121 ms / p95
201 ms and 10 missed 4 Hz deadlines with the default threads, p50 93 ms / p95 115 ms and none
with one. It only takes effect when the package is imported before numpy, as every node's and
the CLI's entry point does; set the variables yourself to choose otherwise.
"""
import os

for _variable in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_variable, '1')

__version__ = '0.1.0'
