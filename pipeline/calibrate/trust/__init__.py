"""The fit's trust stage: how far the fitted parameters can be trusted.

Modules: ``verdicts`` (the stage itself: each check's verdict per parameter, folded
into ``ci95``, ``ci_method``, ``identified`` and ``reason``), ``uncertainty`` (standard
errors, correlation, identifiability flags), ``boundary_noise`` (the measured
boundary's noise and the open Gauss-Newton step), ``profile_likelihood`` (profile
likelihood intervals), ``subsets`` (refits of run subsets and weight shifts),
``refit`` (the warm-started refits both use).
"""
