"""The three locomotion feedback laws (ZIF, BAC, CMC) and the stack pieces walking needs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from coex_ctrl.contacts import FlatFootContact
from coex_ctrl.dynamics import centroidal_map
from coex_ctrl.feedback import (
    AdmittanceFeedback,
    FeedbackSignals,
    MomentumFeedback,
    ZmpImpedanceFeedback,
    make_feedback,
)
from coex_ctrl.kinematics import compute
from coex_ctrl.model import RobotModel
from coex_ctrl.tasks import TaskContext
from coex_ctrl.wbc import WholeBodyQP, reduce
from coex_ctrl.wearer import coupled_spec, nominal_wearer
from sim.world import standing_pose

OMEGA = np.sqrt(9.81 / 0.99)


def _signals(**changes) -> FeedbackSignals:
    """A still robot on its plan: CoM over the reference ZMP, nothing unexplained."""
    base = dict(
        t=0.0,
        dt=0.001,
        com=np.array([0.0, 0.0, 0.99]),
        com_velocity=np.zeros(3),
        zmp=np.zeros(2),
        zmp_ref=np.zeros(2),
        com_ref=np.array([0.0, 0.0, 0.99]),
        com_velocity_ref=np.zeros(3),
        com_acceleration_ref=np.zeros(3),
        single_support=True,
        lateral=True,
        omega=OMEGA,
        soles=np.array([[0.0, 0.088], [0.0, -0.088]]),
    )
    return FeedbackSignals(**(base | changes))


@pytest.fixture(scope="module")
def model() -> RobotModel:
    return RobotModel.from_mujoco(coupled_spec(nominal_wearer()).compile())


def test_make_feedback_names_the_choices() -> None:
    assert isinstance(make_feedback("zif", 100.0, 100.0, 20.0), ZmpImpedanceFeedback)
    with pytest.raises(ValueError, match=r"unknown feedback 'lqr'.*\['bac', 'cmc', 'zif'\]"):
        make_feedback("lqr", 100.0, 100.0, 20.0)


def test_zif_stays_on_plan_without_zmp_error() -> None:
    zif = ZmpImpedanceFeedback(mass=120.0)
    for _ in range(2000):
        cmd = zif.update(_signals())
    np.testing.assert_array_equal(zif.delta, 0.0)
    np.testing.assert_array_equal(cmd.com_ref, [0.0, 0.0, 0.99])


def test_zif_settles_at_compliance_times_the_zmp_error() -> None:
    """A steady ZMP error e shifts the CoM reference by G e, in the error's direction."""
    zif = ZmpImpedanceFeedback(mass=120.0, compliance=0.2)
    s = _signals(zmp=np.array([0.01, -0.02]))
    for _ in range(30000):
        zif.update(s)
    np.testing.assert_allclose(zif.delta, [0.002, -0.004], rtol=1e-3)


@pytest.mark.parametrize("damping_ratio", [1.0, 0.5])
def test_zif_shift_is_the_virtual_mass_spring_damper_driven_by_the_zmp_error(damping_ratio):
    """M_v δ̈ + D_v δ̇ + K_v δ = G K_v e (zif.py's docstring), from rest under a step of the
    ZMP error: the shift follows the ODE's solution (scipy's solve_ivp, 1e-10) to the
    tick's discretization, 1e-3 of the steady shift G e."""
    e, G, f = np.array([0.02, -0.01]), 0.2, 0.3
    zif = ZmpImpedanceFeedback(mass=120.0, frequency=f, damping_ratio=damping_ratio, compliance=G)
    w = 2.0 * np.pi * f

    def ode(_t, y):  # per unit mass: δ̈ = ω² (G e - δ) - 2 ζ ω δ̇, both axes
        d, r = y[:2], y[2:]
        return np.concatenate([r, w**2 * (G * e - d) - 2.0 * damping_ratio * w * r])

    times = np.arange(1, 4001) * 0.001
    exact = solve_ivp(ode, (0.0, 4.0), np.zeros(4), t_eval=times, rtol=1e-10, atol=1e-12).y[:2].T
    s = _signals(zmp=e)
    shifts = np.array([zif.update(s).diagnostics["zif_shift"] for _ in times])
    np.testing.assert_allclose(shifts, exact, atol=1e-3 * np.abs(G * e).max())


def test_bac_shift_is_the_leaky_admittance_of_the_zmp_error() -> None:
    """δ̇ = A (p_x - p_d,x) - δ / T_l (bac.py's docstring, after Kajita et al. 2010): a
    steady error E from rest gives δ(t) = A E T_l (1 - exp(-t / T_l)), to the tick's Euler
    step."""
    A, T_l = 2.0, 1.0
    bac = AdmittanceFeedback(mass=120.0, admittance=A, leak_time=T_l)
    E = 0.01
    s = _signals(zmp=np.array([E, -0.005]))  # the robot still on its plan: p_d = p_ref = 0
    times = np.arange(1, 3001) * 0.001
    shifts = np.array([bac.update(s).diagnostics["bac_shift"] for _ in times])
    exact = A * T_l * E * (1.0 - np.exp(-times / T_l))
    np.testing.assert_allclose(shifts, exact, atol=1e-3 * A * T_l * E)


def test_bac_desired_zmp_follows_a_dcm_position_error() -> None:
    """p_d = p_ref + (1 + k_ξ/ω)(ξ - ξ_ref), ξ = c + ċ/ω: a CoM ahead of its reference by
    d and moving at u asks for a ZMP (1 + k_ξ/ω)(d + u/ω) ahead of the plan's."""
    bac = AdmittanceFeedback(mass=120.0, k_dcm=3.0)
    d, u = np.array([0.01, -0.02]), np.array([0.05, 0.02])
    s = _signals(
        com=np.array([*d, 0.99]),
        com_velocity=np.array([*u, 0.0]),
        zmp_ref=np.array([0.3, 0.1]),
    )
    p_d = bac.update(s).diagnostics["bac_zmp_desired"]
    np.testing.assert_allclose(p_d, [0.3, 0.1] + (1.0 + 3.0 / OMEGA) * (d + u / OMEGA), rtol=1e-12)


def test_zif_ignores_a_missing_zmp_and_refuses_a_unit_loop_gain() -> None:
    zif = ZmpImpedanceFeedback(mass=120.0)
    zif.update(_signals(zmp=np.array([np.nan, np.nan])))
    np.testing.assert_array_equal(zif.delta, 0.0)
    with pytest.raises(ValueError, match="compliance"):
        ZmpImpedanceFeedback(mass=120.0, compliance=1.0)


def test_bac_desired_zmp_follows_the_dcm_error() -> None:
    """p_d = p_ref + (1 + k_ξ/ω)(ξ - ξ_ref), ξ = c + ċ/ω."""
    bac = AdmittanceFeedback(mass=120.0, k_dcm=2.0)
    s = _signals(com_velocity=np.array([0.1, 0.0, 0.0]), zmp=np.array([0.0, 0.0]))
    cmd = bac.update(s)
    expected = (1.0 + 2.0 / OMEGA) * 0.1 / OMEGA
    np.testing.assert_allclose(cmd.diagnostics["bac_zmp_desired"], [expected, 0.0])
    # The measured ZMP is behind the desired one: the CoM reference slows (moves back).
    assert cmd.diagnostics["bac_shift"] < 0


def test_bac_double_support_force_share_follows_the_desired_zmp() -> None:
    bac = AdmittanceFeedback(mass=120.0)
    on_left = _signals(single_support=False, zmp_ref=np.array([0.0, 0.088]))
    assert bac.update(on_left).force_share == pytest.approx(1.0)
    middle = _signals(single_support=False, lateral=False)
    assert AdmittanceFeedback(mass=120.0).update(middle).force_share == pytest.approx(0.5)
    assert AdmittanceFeedback(mass=120.0).update(_signals()).force_share is None


def test_com_level_keeps_lateral_row_only_where_the_com_can_move_sideways() -> None:
    """The y row follows ``lateral``, not the number of soles: a double support whose soles'
    spacing the stack leaves free keeps it."""
    for feedback in (ZmpImpedanceFeedback(mass=120.0), AdmittanceFeedback(mass=120.0)):
        for single, lateral in ((True, True), (False, True), (False, False)):
            cmd = feedback.update(_signals(single_support=single, lateral=lateral))
            axes = ("x", "y", "z") if lateral else ("x", "z")
            assert cmd.levels[0].tasks[0].axes == axes
    cmc = MomentumFeedback(mass=120.0)
    for lateral in (True, False):
        axes = cmc.update(_signals(single_support=False, lateral=lateral)).levels[0].tasks[0].axes
        assert axes == (("x", "y", "z") if lateral else ("x", "z"))


def test_cmc_rows_are_the_centroidal_momentum_rates(model: RobotModel) -> None:
    """Linear: A_G v̇ = m (c̈_ref + K_p e + K_d ė) - Ȧ_G v; angular: A_G v̇ = -K_L L - Ȧ_G v."""
    rng = np.random.default_rng(3)
    q = standing_pose(model)
    v = rng.normal(0.0, 0.3, model.nv)
    kin = compute(model, q, v, ["l_sole"])
    A_G, Adot_v = centroidal_map(model, q, v)
    ctx = TaskContext(model, q, v, kin, 0, (A_G, Adot_v))
    cmc = MomentumFeedback(mass=model.total_mass, kp_com=100.0, kd_com=20.0, k_angular=10.0)
    s = _signals(
        com=kin.com,
        com_velocity=kin.J_com @ v,
        com_ref=kin.com + np.array([0.01, -0.02, 0.0]),
        single_support=False,
        lateral=False,
    )
    cmd = cmc.update(s)
    A, b = cmd.levels[0].tasks[0].equations(ctx)
    e, ed = np.array([0.01, -0.02, 0.0]), -kin.J_com @ v
    rate = model.total_mass * (100.0 * e + 20.0 * ed)
    np.testing.assert_allclose(A, A_G[[0, 2]])
    np.testing.assert_allclose(b, rate[[0, 2]] - Adot_v[[0, 2]])
    A, b = cmd.lower_levels[0].tasks[0].equations(ctx)
    np.testing.assert_allclose(A, A_G[3:5])
    np.testing.assert_allclose(b, -10.0 * (A_G[3:5] @ v) - Adot_v[3:5])


def test_released_sole_keeps_its_wrench_but_not_the_stance_rows(model: RobotModel) -> None:
    """Level 0's equalities and the freedom they leave, ``x = x0 + Z z``: 16 rows and 10
    columns in double support, 12 and 14 while a sole is released (its wrench kept), 12
    and 8 in single support."""
    contacts = {f: FlatFootContact(f) for f in ("l_sole", "r_sole")}
    wbc = WholeBodyQP(model, contacts, solver="cascade:daqp")
    q, v = standing_pose(model), np.zeros(model.nv)
    kin = compute(model, q, v, list(wbc.frames))
    M = np.eye(model.nv)

    def physics(active: list[str]) -> tuple[int, int, int]:
        (A, b, *_), Jw = wbc.physics_level(M, np.zeros(model.nv), kin, q, v, active)
        x0, Z = reduce(A, b)
        np.testing.assert_allclose(A @ x0, b, atol=1e-12)
        np.testing.assert_allclose(A @ Z, 0.0, atol=1e-12)
        np.testing.assert_allclose(Z.T @ Z, np.eye(Z.shape[1]), atol=1e-12)
        return A.shape[0], Z.shape[1], Jw.shape[0]

    assert physics(list(contacts)) == (6 + 10, 10, 12)
    contacts["r_sole"].ramp_to(0.0)
    assert contacts["r_sole"].releasing and contacts["r_sole"].weight == 1.0
    assert physics(list(contacts)) == (6 + 6, 14, 12)
    assert physics(["l_sole"]) == (6 + 6, 8, 6)
    contacts["r_sole"].advance(1.0)
    assert contacts["r_sole"].weight == 0.0 and not contacts["r_sole"].releasing


def test_bac_has_no_sideways_admittance() -> None:
    """A sideways ZMP error, in single and in double support (the CoM's y tracked in both),
    leaves the CoM reference's y on the plan (bac.py's docstring: only the force split
    acts sideways); the same error along x moves the x reference."""
    for single in (True, False):
        sideways, forwards = AdmittanceFeedback(mass=120.0), AdmittanceFeedback(mass=120.0)
        for _ in range(100):
            cmd = sideways.update(_signals(zmp=np.array([0.0, 0.02]), single_support=single))
            ahead = forwards.update(_signals(zmp=np.array([0.02, 0.0]), single_support=single))
        assert cmd.levels[0].tasks[0].axes == ("x", "y", "z")
        np.testing.assert_array_equal(cmd.com_ref, [0.0, 0.0, 0.99])
        assert ahead.com_ref[0] > 0.0 and ahead.com_ref[1] == 0.0
