"""Parameter identification from logged data: ``usmc identify`` (docs/identify.md).

:func:`read_csv` reads and checks a log (and the comment keys it states), :func:`identify` fits
named parameters of a model, and the initial states, to one or more logs by least squares
(algebraic rows, or time series by single or multiple shooting with the inputs applied by their
hold: :mod:`.hold`, :mod:`.problem`, :mod:`.solve`), with intervals, a residual test and a
verdict (:mod:`.stats`); :mod:`.report` writes the fitted values into a TOML file and plots the
fit; :func:`dc_motor_model` is the DC motor of thesis eq 110-113.
"""

from usmc.synth.identify.data import LogData, read_csv
from usmc.synth.identify.fit import Estimate, FitResult, FitSpec, Trace, identify
from usmc.synth.identify.motor import MOTOR_MODEL, THESIS_MOTOR, dc_motor_model, step_response

__all__ = [
    "Estimate",
    "FitResult",
    "FitSpec",
    "LogData",
    "MOTOR_MODEL",
    "THESIS_MOTOR",
    "Trace",
    "dc_motor_model",
    "identify",
    "read_csv",
    "step_response",
]
