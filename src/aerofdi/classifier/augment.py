"""Sign-symmetric augmentation of training windows.

A bias, drift, spike or periodic fault is drawn with either sign, and a healthy residual has no sign
of its own, so the negated window is as likely as the window. Short and open circuits are not: they
pin the reading to one end of the measuring range, so their sign is what tells them apart. A stuck
reading draws no sign either: its residual is the engine's own movement since the onset seen against
the frozen reading, so it is left as recorded.
"""

from __future__ import annotations

import numpy as np

from aerofdi.channels import CLASSES, NORMAL

SIGN_SYMMETRIC: tuple[str, ...] = ("bias", "spike", "drift", "periodic", NORMAL)


def sign_symmetric(y: np.ndarray) -> np.ndarray:
    """Per window, whether its class is sign-symmetric."""
    return np.isin(np.asarray(y), [CLASSES.index(name) for name in SIGN_SYMMETRIC])


def augment_signs(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The windows followed by negated copies of the sign-symmetric ones (same labels)."""
    X, y = np.asarray(X), np.asarray(y)
    mirrored = sign_symmetric(y)
    return np.concatenate([X, -X[mirrored]]), np.concatenate([y, y[mirrored]])
