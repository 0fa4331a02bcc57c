"""State estimation for the exported loop (thesis chapter 5): lean filter, encoder observer, dead reckoning.

* :mod:`~usmc.synth.estimate.lean`: the complementary filter of thesis eq 118;
* :mod:`~usmc.synth.estimate.encoder`: the linear discrete observer of wheel angle and speed on
  quantised encoder counts (gain from poles or a steady-state Kalman gain);
* :mod:`~usmc.synth.estimate.reckon`: dead reckoning of the eliminated coordinates through the
  model's own rolling constraints (eq 106);
* :mod:`~usmc.synth.estimate.loop`: all of it, the control law and the motor map (eq 110-113) as
  one CasADi Function ``usmc_update``, which :mod:`usmc.synth.export.update` exports.
"""
