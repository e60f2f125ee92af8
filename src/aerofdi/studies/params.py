"""Typed `studies:` section of params.yaml: read by `aerofdi study` only, so no pipeline stage depends on it."""

from __future__ import annotations

from aerofdi.classifier.params import KalmanParams, RFParams, SVMParams
from aerofdi.schema import Strict


class StudiesParams(Strict):
    """The diagnosis study's reference diagnosers: the SVM, the random forest and the Kalman filter bank."""

    svm: SVMParams = SVMParams()
    rf: RFParams = RFParams()
    kalman: KalmanParams = KalmanParams()
