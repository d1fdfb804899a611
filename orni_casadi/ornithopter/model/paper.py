"""The numbers Dietl & Garcia (2008) print for their limit cycle, as printed.

Kept as the printed strings, so that each value carries its precision: the half unit of its
last printed digit bounds the rounding, and a uniform rounding error has the standard deviation
(one unit of the last digit)/√12. The identifying calibration (:mod:`.design.identify`) weighs and
propagates that precision.

* Eq. (36): the monodromy matrix, states (U, W, Q, Θ) in SI (M[0, 3] = −2.0939 ≈ −g T).
* Eq. (37): its eigenvalues, the Floquet multipliers.
* Sec. IV: the eigenvectors v1 (unstable), v2 (fast real) and v3 (the complex pair; v4 is its
  conjugate), of unit 2-norm, with the first entry real (as printed).
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

__all__ = ["PAPER_PRINTED", "PrintedArray", "monodromy_distance", "printed"]

#: The printed values of Eq. (36), Eq. (37) and Sec. IV (strings: their digits are the data).
PAPER_PRINTED = MappingProxyType({
    "monodromy": (("1.0565", "-0.16208", "-0.29621", "-2.0939"),
                  ("-0.37531", "0.33912", "0.63510", "0.34042"),
                  ("-0.34225", "0.55420", "1.1198", "0.15016"),
                  ("-0.039648", "0.079971", "0.20947", "1.0105")),
    # 1.9782, 0.014836, 0.76642 ± 0.36764i: real and imaginary parts
    "multipliers": (("1.9782", "0"), ("0.014836", "0"), ("0.76642", "0.36764")),
    "v1": (("-0.68", "0"), ("0.42", "0"), ("0.57", "0"), ("0.19", "0")),
    "v2": (("0.060", "0"), ("0.90", "0"), ("-0.43", "0"), ("0.022", "0")),
    "v3": (("0.83", "0"), ("0.067", "0.17"), ("0.43", "0.25"), ("0.052", "-0.19")),
})


def _ulp(text: str) -> float:
    """One unit of the last printed digit of a decimal string ("0" is exact: an imaginary
    part the paper does not print)."""
    if text == "0":
        return 0.0
    digits = text.split(".")[1] if "." in text else ""
    return 10.0 ** (-len(digits))


@dataclass(frozen=True)
class PrintedArray:
    """Values as printed: ``value`` and ``sigma`` = ulp/√12, the standard deviation of a
    uniform rounding error (0 where the paper prints nothing: exact)."""

    value: np.ndarray
    sigma: np.ndarray


def printed(key: str) -> PrintedArray:
    """The printed array ``key`` of :data:`PAPER_PRINTED`: the monodromy (4, 4) as floats;
    the multipliers and eigenvectors as complex arrays.

    Parameters
    ----------
    key : {"monodromy", "multipliers", "v1", "v2", "v3"}
    """
    raw = PAPER_PRINTED[key]
    if key == "monodromy":
        val = np.array([[float(v) for v in row] for row in raw])
        sig = np.array([[_ulp(v) for v in row] for row in raw]) / np.sqrt(12.0)
        return PrintedArray(val, sig)
    val = np.array([complex(float(re), float(im)) for re, im in raw])
    sig = np.array([complex(_ulp(re), _ulp(im)) for re, im in raw]) / np.sqrt(12.0)
    return PrintedArray(val, sig)


def monodromy_distance(monodromy: np.ndarray, reference: np.ndarray | None = None) -> float:
    """‖M − M*‖_F / ‖M*‖_F, M* the paper's Eq. (36) unless ``reference`` is given.

    Parameters
    ----------
    monodromy : ndarray (4, 4)
        M.
    reference : ndarray (4, 4), optional
        M* (default the paper's printed Eq. 36).
    """
    ref = printed("monodromy").value if reference is None else np.asarray(reference)
    return float(np.linalg.norm(np.asarray(monodromy) - ref) / np.linalg.norm(ref))
