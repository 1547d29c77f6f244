"""Figures (matplotlib) and offscreen renders (MuJoCo) of recorded runs and experiments.

``python -m sim_host.figures KIND`` draws the plots of :mod:`sim_host.figures.plots`;
:mod:`sim_host.figures.render` and :mod:`sim_host.figures.robustness` have their own entry points.
"""
