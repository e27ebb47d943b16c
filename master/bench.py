"""``python -m master.bench``: the system benchmark, run from a checkout.

The benchmark and its support live beside the other benchmarks
(:mod:`benchmarks.bench`, ``python -m benchmarks.bench``); this name runs the same command.
It pins BLAS to one thread before numpy is imported (:mod:`master.engine.threads`).
"""
from __future__ import annotations

if __name__ == "__main__":
    import sys

    from master.engine.threads import limit_blas_threads

    limit_blas_threads()
    try:
        from benchmarks.bench import main
    except ModuleNotFoundError as e:  # an installed package without the checkout's benchmarks/
        print(f"python -m master.bench: needs the source checkout ({e}); run it from the repository's root",
              file=sys.stderr)
        sys.exit(2)
    sys.exit(main())
