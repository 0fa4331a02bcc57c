"""Parameter identification from logged data: ``usmc identify`` (docs/identify.md).

:func:`read_csv` reads and checks a log, :func:`identify` fits named parameters of a model to
it by least squares (algebraic rows or simulated time series), :mod:`.report` writes the fit
as a TOML snippet and a plot; :func:`dc_motor_model` is the DC motor of thesis eq 110-113.
"""

from usmc.synth.identify.data import LogData, read_csv
from usmc.synth.identify.fit import Estimate, FitResult, FitSpec, identify
from usmc.synth.identify.motor import MOTOR_MODEL, THESIS_MOTOR, dc_motor_model, step_response

__all__ = [
    "Estimate",
    "FitResult",
    "FitSpec",
    "LogData",
    "MOTOR_MODEL",
    "THESIS_MOTOR",
    "dc_motor_model",
    "identify",
    "read_csv",
    "step_response",
]
