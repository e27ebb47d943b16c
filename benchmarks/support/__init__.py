"""What the benchmarks share and the product does not need.

* :mod:`~benchmarks.support.inprocess`: the master's schedule over the models without FMI,
  the baseline (b) of the system benchmark;
* :mod:`~benchmarks.support.timing`: observers that time a run and sample its memory;
* :mod:`~benchmarks.support.measure`: one measured run in a fresh process (wall and CPU
  time, breakdown, memory), or its instructions under callgrind.
"""
