"""mcc_drake.studies: work of many runs (sweeps, reports, variant comparisons, cross-checks).

The floor above the single-run loop (mcc_drake/run.py); nothing below imports from here.
"""
