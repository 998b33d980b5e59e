"""Analysis of a scenario alone: static optimum x* and upper bounds.

The checks of a plan (Props. 1-3, Pontryagin) are :mod:`uavap.checks`, above the solvers.
"""
