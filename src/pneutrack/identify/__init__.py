"""Identify a rig from its logs: a grey-box fit of the rig file's plant (its orifice valves
and friction law; or the paper's linear valve flows) to measured valve commands,
positions, forces (and pressures where logged).

* :mod:`~pneutrack.identify.model`: the model the fit simulates, cut into segments that
  start from the measurements (multiple shooting), one compiled call per evaluation;
* :mod:`~pneutrack.identify.fit`: the joint least-squares fit, standard errors and
  correlations.
"""
