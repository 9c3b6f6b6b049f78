"""Wrench distribution QP (eq. 7) per control tick, coefficient update (G(c^d), bounds) included.

n48: two feet + right elbow (3 contacts x 4 vertices x 4 ridges); n64: plus the left knee.
Each timed call is one tick of a slowly moving trajectory (c^d and w^d change every call),
warm-started from the previous tick, as in the controller. The OSQP option is reported too.
"""

from __future__ import annotations

import numpy as np

from benchmarks.harness import time_call
from mcc_drake.control.contact import ContactConstraint
from mcc_drake.control.distribution import WrenchDistributor, WrenchDistributorConfig
from mcc_drake.control.so3 import rpy_to_matrix

MG = 62.4 * 9.81


def _X(p, rpy=(0.0, 0.0, 0.0)) -> np.ndarray:
    X = np.eye(4)
    X[:3, :3] = rpy_to_matrix(np.asarray(rpy, dtype=float))
    X[:3, 3] = p
    return X


def contacts(with_knee: bool) -> list[ContactConstraint]:
    out = [
        ContactConstraint.rectangle("left_foot", _X([0, 0.1, 0]), 0.1, 0.04, 0.5),
        ContactConstraint.rectangle("right_foot", _X([0, -0.1, 0]), 0.1, 0.04, 0.5),
        ContactConstraint.rectangle("right_elbow", _X([0.1, -0.6, 1.0], (np.pi / 4, 0, 0)),
                                    0.05, 0.03, 0.5),
    ]
    if with_knee:
        out.append(ContactConstraint.rectangle("left_knee", _X([0.3, 0.1, 0.35]), 0.03, 0.03, 0.5))
    return out


def _ticker(distributor: WrenchDistributor, contact_set: list[ContactConstraint]):
    state = {"k": 0, "lambda": None}

    def tick() -> None:
        k = state["k"]
        c = np.array([0.05, -0.15, 0.8]) + 0.02 * np.sin(0.05 * k + np.arange(3))
        w = np.concatenate([5 * np.sin(0.03 * k + np.arange(3)),
                            [0, 0, MG] + 20 * np.cos(0.04 * k + np.arange(3))])
        state["lambda"] = distributor.solve(contact_set, w, c, warm_start=state["lambda"]).lambda_
        state["k"] = k + 1

    return tick


def run() -> dict[str, dict]:
    figures = {}
    for name, with_knee in [("distribution_qp_n48", False), ("distribution_qp_n64", True)]:
        figures[name] = time_call(_ticker(WrenchDistributor(), contacts(with_knee)), runs=2000,
                                  warmup=50)
    osqp = WrenchDistributor(WrenchDistributorConfig(solver="osqp", max_variables=48))
    figures["distribution_qp_n48_osqp"] = time_call(_ticker(osqp, contacts(False)), runs=200)
    return figures
