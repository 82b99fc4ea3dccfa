"""The controller's own dependencies: coex_ctrl imports and ticks without any extra.

A subprocess blocks every module an extra installs (``sim``, ``campaign``, ``solvers``,
``test``) with a ``sys.meta_path`` finder that raises ImportError and records the
attempt, imports ``coex_ctrl``, builds the shipped exo (``coex_ctrl.models.EXO_XML``)
standing on its soles and runs one balance tick. Any attempt to import a blocked module
fails the test, even one that ``coex_ctrl`` would catch.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
# One module per distribution of the extras in pyproject.toml, plus the simulator itself.
BLOCKED = (
    "sim", "rerun", "tqdm",  # sim
    "dask", "distributed", "pandas", "statsmodels", "matplotlib",  # campaign
    "qpsolvers", "osqp", "proxsuite",  # solvers
    "pinocchio",  # test
)  # fmt: skip

SCRIPT = textwrap.dedent(
    """
    import sys

    BLOCKED = set(sys.argv[1].split(","))
    attempts = []


    class Blocker:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLOCKED:
                attempts.append(name)
                raise ImportError(f"{name} is blocked: not a core dependency")
            return None


    sys.meta_path.insert(0, Blocker())

    import numpy as np

    import coex_ctrl
    from coex_ctrl import hqp, kinematics
    from coex_ctrl.controller import BalanceController
    from coex_ctrl.interface import FootSensor, State
    from coex_ctrl.model import RobotModel
    from coex_ctrl.models import EXO_XML

    model = RobotModel.from_mjcf(EXO_XML)
    # Knees bent 0.1 rad, the feet kept flat (hip F/E + knee + ankle = 0), the soles'
    # midpoint put on the origin.
    q = np.zeros(model.nq)
    q[3] = 1.0
    for side in ("l", "r"):
        q[7 + model.joint_names.index(f"{side}_hip_fe")] = -0.05
        q[7 + model.joint_names.index(f"{side}_knee")] = 0.10
        q[7 + model.joint_names.index(f"{side}_ankle")] = -0.05
    v = np.zeros(model.nv)
    kin = kinematics.compute(model, q, v, frames=["l_sole", "r_sole"])
    q[0:3] -= (kin.pos["l_sole"] + kin.pos["r_sole"]) / 2
    weight = np.array([0.0, 0.0, model.total_mass * 9.81 / 2, 0.0, 0.0, 0.0])
    foot = FootSensor(weight, np.zeros(2), True)
    state = State(0.0, q, v, {"l_sole": foot, "r_sole": foot}, np.zeros(3))

    command = BalanceController(model, q[7:]).step(state)
    assert command.tau.shape == (model.nv - 6,), command.tau.shape
    assert np.all(np.isfinite(command.tau)), command.tau
    assert command.diagnostics["qp_status"] == 0, command.diagnostics["qp_status"]

    # the OSQP and ProxQP cascades name the extra that installs them
    level = hqp.Level(A=np.eye(2), b=np.ones(2), name="x")
    try:
        hqp.solve([level], "cascade:osqp")
    except ImportError as err:
        assert "pip install coex-ctrl[solvers]" in str(err), err
    else:
        raise AssertionError("cascade:osqp ran with qpsolvers blocked")
    attempts.remove("qpsolvers")

    assert not attempts, f"coex_ctrl imported blocked modules: {attempts}"
    print("ok", len(command.tau), coex_ctrl.__name__)
    """
)


def _python(script: str, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    """``script`` run by this Python in a fresh process, the checkout importable."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(REPO), env.get("PYTHONPATH")]))
    return subprocess.run(
        [sys.executable, "-c", script, *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def test_controller_runs_a_balance_tick_without_the_extras(tmp_path: Path) -> None:
    done = _python(SCRIPT, ",".join(BLOCKED), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["ok", "8", "coex_ctrl"], done.stdout


def test_the_command_without_the_sim_extra_says_what_to_install(tmp_path: Path) -> None:
    """coex-sim with the sim extra's modules missing exits 2 with one line naming the
    extra, instead of a traceback."""
    script = textwrap.dedent(
        """
        import sys


        class Blocker:
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] in ("tqdm", "rerun"):
                    raise ModuleNotFoundError(f"No module named {name!r}")
                return None


        sys.meta_path.insert(0, Blocker())
        from sim.cli import main

        sys.exit(main(["check", "none.toml"]))
        """
    )
    done = _python(script, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    (line,) = done.stderr.splitlines()
    assert line.startswith("coex-sim: the simulator's dependencies are not installed (tqdm, rerun)")
    assert "pip install 'coex-ctrl[sim]'" in line
