"""The co-simulation engine, after libcosim's split.

* :mod:`~master.engine.execution`: the execution, which owns the FMUs and integer-tick
  time, with the Gauss-Seidel and Jacobi algorithms;
* :mod:`~master.engine.api`: the observer and manipulator interfaces;
* :mod:`~master.engine.observers`: CSV recorder, ISE metrics, progress, scenario events;
* :mod:`~master.engine.realtime`: real-time pacing;
* :mod:`~master.engine.libcosim`: the same system files in libcosim, the second engine;
* :mod:`~master.engine.threads`: one BLAS thread per process.

The engine depends only on :mod:`master.system`.
"""
