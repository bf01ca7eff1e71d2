"""Objective identification of multi-channel operator models (paper Sec. II).

MISO ARX models over a grid of orders, scored with the modified BIC, and Fourier-coefficient
estimates of the operator responses for verification. See ``docs/identification.md``.

Main entry points
-----------------
identify
    Fit, simulate and rank every ARX model of a grid on one measurement window.
Identification
    The result: model table, ``selected(c)``, ``output_response(c)``, ``critical_c``.
ArxGrid, ArxModel
    Grid of orders; one identified model with ``frequency_response``.
fc_estimates
    Two-input Fourier-coefficient estimates of ``H_pe`` and ``H_px``.
mbic
    The modified BIC, Eq. (5).
"""

from hoexp.analysis.arx import ArxModel
from hoexp.analysis.fc import FcEstimates, fc_estimates
from hoexp.analysis.grid import ArxGrid, n_parameters
from hoexp.analysis.identification import Identification, identify
from hoexp.analysis.resample import IDENTIFICATION_RATE_HZ, resample
from hoexp.analysis.selection import lower_envelope, mbic

__all__ = [
    "identify",
    "Identification",
    "ArxGrid",
    "ArxModel",
    "fc_estimates",
    "FcEstimates",
    "mbic",
    "n_parameters",
    "lower_envelope",
    "resample",
    "IDENTIFICATION_RATE_HZ",
]
