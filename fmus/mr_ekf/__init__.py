"""MR-EKF: multirate extended Kalman wave filter of the paper's Section 3.

``ekf.py`` holds the FMI-free numpy model (:class:`ekf.MrEkf`), ``fmu.py`` the
thin pythonfmu adapter (:class:`fmu.MrEkfFmu`). See docs/fmus/mr_ekf_model.md.
"""
