"""Self-calibration: anchors, offsets and spools from cable lengths alone, poses unknown.

For a log with cable streams but no pose stream (CONTRACT.md, "Self-calibration"):

- :mod:`~.samples` — the cable-state samples as bins: rest poses and motion bins, the noise of
  a bin, the count of distinct poses;
- :mod:`~.problem` — unknowns (a :class:`~cableid.identification.layout.Layout`, what is
  known held), per-pose residuals and Jacobians through the one cable model, pose solving;
- :mod:`~.solver` — Levenberg-Marquardt with the poses profiled out (Schur complement,
  linear in the number of poses), priors, the gauge constraint;
- :mod:`~.gauge` — the directions lengths cannot fix, fixed to the nominal anchors, and the
  covariance of the gauge-fixed solution;
- :mod:`~.fit` — the stages (offsets, several starts on a spread subset, all poses), noise,
  outliers, identifiability, the "too few poses" error;
- :mod:`~.result` — the identification result and the ``[identification]`` table.
"""
