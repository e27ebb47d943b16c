"""dpcosim FMU model packages.

Each subpackage (``vessel_plant``, ``mr_ekf``, ``dtvsc``) holds plain numpy
model code plus a thin pythonfmu adapter (``fmu.py``). ``common`` holds code
that all of them share. At build time each FMU bundles ``common`` and its own
subpackage under a unique, content-hashed package name, so FMUs from two
checkouts never clash in one interpreter (see ``master/system/build.py``).

Only relative imports are used inside ``fmus`` so that this renaming works.
"""
