"""Closed-loop verification of a compensator on the rig simulator.

The pieces :func:`forcetune.pipeline.verify.verify` puts together:

- :mod:`~forcetune.verify.signals`: the force multisine over the band and the random
  force history;
- :mod:`~forcetune.verify.plan`: the peak force a test may use, from the rig's limits;
- :mod:`~forcetune.verify.check`: one simulated run measured (``f/f_des`` with the
  identification's FRF estimator, limit events) and a compensator's checks;
- :mod:`~forcetune.verify.tracking`: the RTHS benchmark's time-domain indices J1-J3;
- :mod:`~forcetune.verify.perturb`: rigs drawn around the nominal one, and the check
  repeated on them;
- :mod:`~forcetune.verify.band`: the band, designed delay and ``C2 = 1`` law the check is
  judged against, from the coefficient file;
- :mod:`~forcetune.verify.runs`: the runs of one verification and the verdict's notes;
- :mod:`~forcetune.verify.exact`: the simulator's exact linear ``f/f_des``;
- :mod:`~forcetune.verify.history`: a force history played every way;
- :mod:`~forcetune.verify.result`: the result and its ``verify.json``.
"""
