"""DTVSC dynamic-positioning controller of the paper, Section 4 (FMI-free model
code) plus its thin FMI adapter :mod:`.fmu`.

Modules:

* :mod:`.control_model`: the discrete control model (13)-(15): F, G by ZOH.
* :mod:`.reference`: the bounded reference trajectory eta_d and the bounded
  reference velocity nu* of (18)-(21). Free of DTVSC specifics, reusable.
* :mod:`.allocation`: thrust allocation for azimuth and fixed thrusters of (6),
  with limits, failures and the unmet part. Free of DTVSC specifics, reusable.
* :mod:`.law`: sliding surface (23), design check (24), equivalent control
  (26), discontinuous term (27).
* :mod:`.controller`: the complete controller: reference, law, band (28),
  integral action (29)-(30), allocation, anti-windup.

Only relative imports (the FMU build renames the package).
"""
