"""Real-time hybrid simulation with force-based substructuring.

The physical substructure (the rig's structure behind the spring) is loaded with the
force the numerical rest of a structure would exert on it, computed each outer sample
from the measured ``x_st`` (physics.md section 7):

- :mod:`~forcetune.hybrid.substructure`, :mod:`~forcetune.hybrid.file`: the numerical
  substructure (``forcetune.substructure/1`` files; the bundled three-storey frame);
- :mod:`~forcetune.hybrid.integrator`: the CR algorithm (explicit, unconditionally stable);
- :mod:`~forcetune.hybrid.prediction`: delay compensation, the interface force predicted
  ahead from the models' state;
- :mod:`~forcetune.hybrid.controller`: the real-time step (``x_st`` in, ``f_des`` out);
- :mod:`~forcetune.hybrid.coupled`: the coupled loop's stability from the identified models;
- :mod:`~forcetune.hybrid.record`, :mod:`~forcetune.hybrid.reference`: the ground motion and
  the reference solution;
- :mod:`~forcetune.hybrid.plan`, :mod:`~forcetune.hybrid.command`, :mod:`~forcetune.hybrid.run`:
  a test decided, run on the simulator and evaluated;
- :mod:`~forcetune.hybrid.criteria`: the RTHS benchmark's J1-J9;
- :mod:`~forcetune.hybrid.export`: the step for the real-time controller (JSON, C, .mat).
"""
