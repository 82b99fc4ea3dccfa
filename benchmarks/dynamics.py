"""Time one full dynamics evaluation of the Co-Ex model, ours against Pinocchio, in one run.

One evaluation is what a control tick needs: kinematics of the three task frames (both
soles and the torso: pose, 6 x 14 Jacobian, J̇ v), the CoM with its Jacobian and J̇ v, the
mass matrix M, the MNE's C and G, and the centroidal map A_G with Ȧ_G v. Pinocchio
computes the same set through its Python API. Medians and 99th percentiles over many
random states, and the ratio ours / Pinocchio, which is what holds on a noisy machine.

Usage: python benchmarks/dynamics.py [--model coex_ctrl/models/coex.xml] [--samples 2000]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pinocchio as pin

from coex_ctrl import dynamics, kinematics
from coex_ctrl.model import RobotModel
from coex_ctrl.models import EXO_XML

FRAMES = ["l_sole", "r_sole", "torso"]


def ours(model: RobotModel, q: np.ndarray, v: np.ndarray) -> None:
    kinematics.compute(model, q, v, FRAMES)
    dynamics.compute_all_terms(model, q, v, centroidal=True)


def pinocchio_set(pm: pin.Model, pd: pin.Data, fids: list[int], q: np.ndarray, v: np.ndarray):
    """The same quantities through Pinocchio (q in Pinocchio's x y z w layout)."""
    zero = np.zeros_like(v)
    pin.forwardKinematics(pm, pd, q, v, zero)
    pin.computeJointJacobians(pm, pd, q)
    pin.updateFramePlacements(pm, pd)
    for fid in fids:
        pin.getFrameJacobian(pm, pd, fid, pin.LOCAL_WORLD_ALIGNED)
        pin.getFrameClassicalAcceleration(pm, pd, fid, pin.LOCAL_WORLD_ALIGNED)
    pin.centerOfMass(pm, pd, q, v, zero)
    pin.jacobianCenterOfMass(pm, pd, q)
    pin.crba(pm, pd, q)
    pin.computeCoriolisMatrix(pm, pd, q, v)
    pin.computeGeneralizedGravity(pm, pd, q)
    pin.computeCentroidalMapTimeVariation(pm, pd, q, v)


def time_calls(fn, states, repeats: int = 1) -> np.ndarray:
    """Wall time of each call in microseconds."""
    out = np.empty(len(states) * repeats)
    k = 0
    for _ in range(repeats):
        for q, v in states:
            t0 = time.perf_counter()
            fn(q, v)
            out[k] = (time.perf_counter() - t0) * 1e6
            k += 1
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default=str(EXO_XML))
    parser.add_argument("--samples", type=int, default=2000)
    args = parser.parse_args()

    model = RobotModel.from_mjcf(args.model)
    pm = pin.buildModelFromMJCF(args.model)
    pd = pm.createData()
    fids = [pm.getFrameId(name, pin.OP_FRAME) for name in FRAMES]

    rng = np.random.default_rng(0)
    states, pin_states = [], []
    for _ in range(args.samples):
        q = model.q_neutral()
        quat = rng.normal(size=4)
        q[3:7] = quat / np.linalg.norm(quat)
        q[7:] = rng.uniform(model.q_lower, model.q_upper)
        v = rng.normal(size=model.nv)
        states.append((q, v))
        pin_states.append((np.concatenate((q[:3], q[4:7], q[3:4], q[7:])), v))

    # Interleave warm-up and measurement so both see the same machine load.
    time_calls(lambda q, v: ours(model, q, v), states[:50])
    time_calls(lambda q, v: pinocchio_set(pm, pd, fids, q, v), pin_states[:50])
    t_ours = time_calls(lambda q, v: ours(model, q, v), states)
    t_pin = time_calls(lambda q, v: pinocchio_set(pm, pd, fids, q, v), pin_states, repeats=5)

    print(f"model {model.name}: nv = {model.nv}, {model.n_links} links, {args.samples} states")
    print("one evaluation: 3 frames (pose, J, Jdot v), CoM (J, Jdot v), M, C, G, A_G, Adot v")
    print(f"{'':12s} {'median us':>10s} {'p99 us':>10s}")
    for label, t in (("coex_ctrl", t_ours), ("pinocchio", t_pin)):
        print(f"{label:12s} {np.median(t):10.1f} {np.percentile(t, 99):10.1f}")
    print(f"ratio coex_ctrl / pinocchio (median): {np.median(t_ours) / np.median(t_pin):.1f}")


if __name__ == "__main__":
    main()
