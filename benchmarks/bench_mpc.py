"""Centroidal planners: warm DDP iteration (N = 40 / 100), cold DDP solve, preview-control tick.

Problem: two feet (+-0.1 x +-0.04 m at y = +-0.1) and the right elbow on a 45 deg wall,
4 vertices x 4 ridges each = 48 inputs; CoM reference shifted 5 cm toward the wall.
A warm iteration is one full `CentroidalMpc.solve` call (packing, shifted warm start, one DDP
iteration, output) chained tick after tick at the 5 ms control period.
"""

from __future__ import annotations

import numpy as np

from benchmarks.harness import time_call
from mcc_drake.control.centroidal_mpc import CentroidalMpc, CentroidalMpcConfig
from mcc_drake.control.contact import ContactConstraint
from mcc_drake.control.mpc_step import solve
from mcc_drake.control.preview_control import PreviewControlConfig, PreviewPlanner
from mcc_drake.control.so3 import rpy_to_matrix

CONTROL_PERIOD = 0.005


def standing_with_elbow() -> list[ContactConstraint]:
    contacts = []
    for name, y in (("left_foot", 0.1), ("right_foot", -0.1)):
        X = np.eye(4)
        X[:3, 3] = [0.0, y, 0.0]
        contacts.append(ContactConstraint.rectangle(name, X, 0.1, 0.04, 0.5))
    X = np.eye(4)
    X[:3, :3] = rpy_to_matrix([-np.pi / 4, 0.0, 0.0])
    X[:3, 3] = [0.1, -0.65, 1.0]
    contacts.append(ContactConstraint.rectangle("right_elbow", X, 0.05, 0.03, 0.5))
    return contacts


def _reference(n: int) -> np.ndarray:
    x_ref = np.zeros((n + 1, 12))
    x_ref[:, 1], x_ref[:, 2] = -0.05, 0.8
    return x_ref


def _warm_tick(mpc: CentroidalMpc):
    contacts = [standing_with_elbow()] * mpc.N
    x_ref = _reference(mpc.N)
    x0 = x_ref[0].copy()
    x0[1] = 0.0
    state = {"sol": solve(mpc, x0, contacts, x_ref)}
    layout = mpc.pack(contacts)

    def tick():
        sol = state["sol"]
        x = mpc.next_state(sol.xs[0], layout, sol.us[0], CONTROL_PERIOD)
        state["sol"] = solve(mpc, x, contacts, x_ref, sol, time_shift_s=CONTROL_PERIOD,
                             iterations=1)

    return tick


def _cold_solve(mpc: CentroidalMpc):
    contacts = [standing_with_elbow()] * mpc.N
    x_ref = _reference(mpc.N)
    x0 = x_ref[0].copy()
    x0[1] = 0.0
    return lambda: solve(mpc, x0, contacts, x_ref)


def _preview_tick():
    planner = PreviewPlanner(PreviewControlConfig(), dt=0.005, mass=62.4)
    contacts = standing_with_elbow()
    x_ref = _reference(planner.num_knots - 1)
    state = {"s": planner.initial_state(x_ref[0])}

    def tick():
        state["s"], _ = planner.step(state["s"], x_ref, contacts)

    return tick


def run() -> dict[str, dict]:
    mpc40 = CentroidalMpc(CentroidalMpcConfig())
    mpc100 = CentroidalMpc(CentroidalMpcConfig(horizon_steps=100, dt=0.01))
    figures = {
        "ddp_warm_iter_n40_nu48": time_call(_warm_tick(mpc40), runs=500, warmup=20),
        "ddp_warm_iter_n100_nu48": time_call(_warm_tick(mpc100), runs=300, warmup=20),
        "ddp_cold_solve_n40_nu48": time_call(_cold_solve(mpc40), runs=30, warmup=3),
        "preview_control_tick": time_call(_preview_tick(), runs=2000, warmup=50),
    }
    cold = _cold_solve(mpc40)()
    figures["ddp_cold_solve_n40_nu48_iterations"] = {"value": float(cold.iterations)}
    return figures
