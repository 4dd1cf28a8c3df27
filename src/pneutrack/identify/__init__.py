"""Identify a rig from its logs: a grey-box fit of the paper plant with the rig's friction law
to measured valve commands, positions, forces (and pressures where logged).

* :mod:`~pneutrack.identify.model`: the model the fit simulates, cut into segments that
  start from the measurements (multiple shooting), one compiled call per evaluation;
* :mod:`~pneutrack.identify.fit`: the joint least-squares fit, standard errors and
  correlations.
"""
