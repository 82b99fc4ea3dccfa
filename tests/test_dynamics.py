"""Reference tests of ``coex_ctrl.dynamics`` against Pinocchio and MuJoCo.

Every comparison runs on both models of ``conftest.case`` (Co-Ex and a random tree) over
the same ``N_STATES`` random states; a failure names the quantity, the model and the
state index. Each test's name states the property it asserts.
"""

from __future__ import annotations

import numpy as np
from reference import Case, Worst, assert_close, integrate, mj_frame_names, random_wrenches

from coex_ctrl import dynamics

FD_EPS = 1e-6  # central finite difference step along the motion
FD_RTOL = 1e-5


def _wrenches(case: Case, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Random wrenches on 2 or 3 random frames (any frame: sites of welded bodies too)."""
    return random_wrenches(sorted(case.ours.frame_names), rng, int(rng.integers(2, 4)))


def _Mdot_fd(case: Case, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """dM/dt along v: (M(q(+eps)) - M(q(-eps))) / (2 eps), q(t) = integratePos(q, T v, t)."""
    Mp = dynamics.mass_matrix(case.ours, integrate(case.mj, q, v, FD_EPS))
    Mm = dynamics.mass_matrix(case.ours, integrate(case.mj, q, v, -FD_EPS))
    return (Mp - Mm) / (2 * FD_EPS)


# ------------------------------------------------------- the references themselves


def test_references_agree_dynamics(case: Case, rng: np.random.Generator) -> None:
    """Pinocchio and MuJoCo agree, through reference.py's conversions, on M (T^T M_mj T),
    C v + G (T^T (qfrc_bias + M_mj Tdot v)) and inverse dynamics with external wrenches
    (Pinocchio's per-joint local fext vs mj_applyFT at the frame origin). Pinocchio's own
    computeCoriolisMatrix also makes our finite-difference Mdot - 2C skew, which validates
    the Mdot used by the skew-symmetry test."""
    names = sorted(mj_frame_names(case.mj))
    M, h, tau = Worst("M", 1e-11), Worst("C v + G", 1e-11), Worst("NE with f_ext", 1e-11)
    skew = Worst("pinocchio Mdot - 2C skew", FD_RTOL)
    for i, (q, v, vdot) in enumerate(case.states[:50]):
        M.add(case.pin.M(q), case.mjref.M(q), case.label(i))
        h.add(case.pin.nle(q, v), case.mjref.bias(q, v), case.label(i))
        w = random_wrenches(names, rng, 3)
        tau.add(
            case.pin.rnea(q, v, vdot, w), case.mjref.inverse_dynamics(q, v, vdot, w), case.label(i)
        )
        if i < 10:
            Mp = case.pin.M(integrate(case.mj, q, v, FD_EPS))
            Mdot = (Mp - case.pin.M(integrate(case.mj, q, v, -FD_EPS))) / (2 * FD_EPS)
            N = Mdot - 2 * case.pin.coriolis_matrix(q, v)
            skew.add(N + N.T, np.zeros_like(N), case.label(i))
    for worst in (M, h, tau, skew):
        worst.check()


# ------------------------------------------------------------------ mass matrix


def test_mass_matrix_matches_pinocchio_crba(case: Case) -> None:
    """M(q) == Pinocchio's crba (armature included), both triangles."""
    worst = Worst("M vs pinocchio")
    for i, (q, _, _) in enumerate(case.states):
        worst.add(case.M(i), case.pin.M(q), case.label(i))
    worst.check()


def test_mass_matrix_matches_mujoco_fullM(case: Case) -> None:
    """M(q) == T^T mj_fullM T (armature included)."""
    worst = Worst("M vs mujoco")
    for i, (q, _, _) in enumerate(case.states):
        worst.add(case.M(i), case.mjref.M(q), case.label(i))
    worst.check()


def test_mass_matrix_is_symmetric_positive_definite(case: Case) -> None:
    """M == M^T to round-off, and its Cholesky factorisation exists."""
    for i in range(len(case.states)):
        M = case.M(i)
        assert_close(M, M.T, 1e-14, f"M symmetry, {case.label(i)}")
        np.linalg.cholesky(M)


# ------------------------------------------------------------------ MNE: C and G


def test_mne_Cv_plus_G_matches_pinocchio_rnea_at_zero_acceleration(case: Case) -> None:
    """C(q, v) v + G(q) == Pinocchio rnea(q, v, 0)."""
    worst = Worst("C v + G vs pinocchio rnea(q, v, 0)")
    for i, (q, v, _) in enumerate(case.states):
        C, G = case.mne(i)
        worst.add(C @ v + G, case.pin.nle(q, v), case.label(i))
    worst.check()


def test_mne_G_matches_pinocchio_generalized_gravity(case: Case) -> None:
    """G(q) == Pinocchio computeGeneralizedGravity (= rnea(q, 0, 0))."""
    worst = Worst("G vs pinocchio")
    for i, (q, _, _) in enumerate(case.states):
        worst.add(case.mne(i)[1], case.pin.gravity(q), case.label(i))
    worst.check()


def test_mne_Cv_alone_matches_pinocchio_rnea_without_gravity(case: Case) -> None:
    """C(q, v) v == rnea(q, v, 0) - rnea(q, 0, 0): the velocity products on their own."""
    worst = Worst("C v vs pinocchio")
    for i, (q, v, _) in enumerate(case.states):
        worst.add(case.mne(i)[0] @ v, case.pin.nle(q, v) - case.pin.gravity(q), case.label(i))
    worst.check()


def test_mne_bias_matches_mujoco_qfrc_bias(case: Case) -> None:
    """C v + G == T^T (qfrc_bias + M_mj Tdot v)."""
    worst = Worst("C v + G vs mujoco")
    for i, (q, v, _) in enumerate(case.states):
        C, G = case.mne(i)
        worst.add(C @ v + G, case.mjref.bias(q, v), case.label(i))
    worst.check()


def test_mne_G_does_not_depend_on_v_and_C_vanishes_at_rest(case: Case) -> None:
    """mne(q, v)[1] == mne(q, 0)[1], and C(q, 0) == 0."""
    zero = np.zeros(case.ours.nv)
    for i in range(20):
        q = case.states[i][0]
        C0, G0 = dynamics.mne(case.ours, q, zero)
        assert_close(case.mne(i)[1], G0, 1e-12, f"G(v) vs G(0), {case.label(i)}")
        assert_close(C0, np.zeros_like(C0), 1e-14, f"C(q, 0), {case.label(i)}")


def test_mne_C_is_linear_in_v(case: Case, rng: np.random.Generator) -> None:
    """C(q, a v1 + b v2) == a C(q, v1) + b C(q, v2): the MNE C is a valid factorisation
    (a matrix linear in v), not just some matrix whose product with this v is right."""
    worst = Worst("C(a v1 + b v2) vs a C(v1) + b C(v2)", 1e-12)
    for i in range(len(case.states)):
        q, v1, _ = case.states[i]
        v2 = rng.normal(size=case.ours.nv)
        a, b = rng.normal(size=2)
        C12, _ = dynamics.mne(case.ours, q, a * v1 + b * v2)
        C2, _ = dynamics.mne(case.ours, q, v2)
        worst.add(C12, a * case.mne(i)[0] + b * C2, case.label(i))
    worst.check()


def test_mne_C_is_not_skew_Mdot_minus_2C_but_Cv_is_exact(case: Case) -> None:
    """The MNE's C is NOT the skew-symmetric (Christoffel-type) factorisation: with Mdot the
    central difference of our M along v, N = Mdot - 2C has N + N^T far from 0 on every
    state, while Pinocchio's computeCoriolisMatrix on the same Mdot gives N + N^T ~ 0
    (so the finite-difference Mdot is right and the defect is C's).

    Why: Table IV writes each link's velocity-product force v_i x* I_i v_i + I_i Jdot_i v
    as M_1,i v with M_1,i = (v_i x*) I_i J_i + I_i Jdot_i. The skew-compatible choice is
    ((v_i x*) I_i - I_i (v_i x)) J_i + I_i Jdot_i; the two differ by I_i (v_i x) J_i,
    whose product with v is I_i (v_i x v_i) = 0. Hence C v is exact (the Pinocchio
    comparisons above) while C itself differs from Pinocchio's C by a matrix D with
    D v = 0, which is asserted here too.
    """
    pin_N = Worst("N + N^T, N = Mdot - 2 C_pinocchio (control)", FD_RTOL)
    Dv = Worst("(C - C_pinocchio) v")
    smallest_defect = np.inf
    for i, (q, v, _) in enumerate(case.states):
        Mdot = _Mdot_fd(case, q, v)
        C = case.mne(i)[0]
        N = Mdot - 2 * C
        defect = np.linalg.norm(N + N.T) / max(np.linalg.norm(Mdot), 1.0)
        smallest_defect = min(smallest_defect, defect)
        C_pin = case.pin.coriolis_matrix(q, v)
        N_pin = Mdot - 2 * C_pin
        pin_N.add(N_pin + N_pin.T, np.zeros_like(N_pin), case.label(i))
        Dv.add((C - C_pin) @ v, np.zeros(case.ours.nv), case.label(i))
    pin_N.check()
    Dv.check()
    assert smallest_defect > 0.1, (
        f"{case.name}: Mdot - 2C came out skew on some state (relative {smallest_defect:.2e}): "
        "the MNE C changed; rename this test to test_mne_C_is_skew... if that is intended"
    )


# ------------------------------------------------------------------ inverse dynamics


def test_inverse_dynamics_matches_pinocchio_rnea_with_external_wrenches(
    case: Case, rng: np.random.Generator
) -> None:
    """inverse_dynamics(q, v, vdot, f_ext) == Pinocchio rnea(q, v, vdot, fext), with
    random vdot and random world-axis wrenches on 2-3 frames (converted per joint)."""
    worst = Worst("NE with f_ext vs pinocchio")
    for i, (q, v, vdot) in enumerate(case.states):
        w = _wrenches(case, rng)
        ours = dynamics.inverse_dynamics(case.ours, q, v, vdot, w)
        worst.add(ours, case.pin.rnea(q, v, vdot, w), case.label(i, f"f_ext on {sorted(w)}"))
    worst.check()


def test_inverse_dynamics_without_wrenches_matches_pinocchio_rnea(case: Case) -> None:
    """inverse_dynamics(q, v, vdot) == Pinocchio rnea(q, v, vdot), and f_ext={} is the same."""
    worst = Worst("NE vs pinocchio")
    for i, (q, v, vdot) in enumerate(case.states):
        ours = dynamics.inverse_dynamics(case.ours, q, v, vdot)
        worst.add(ours, case.pin.rnea(q, v, vdot), case.label(i))
        if i < 5:
            empty = dynamics.inverse_dynamics(case.ours, q, v, vdot, {})
            assert_close(empty, ours, 1e-15, f"f_ext={{}} vs None, {case.label(i)}")
    worst.check()


def test_inverse_dynamics_matches_mujoco_with_external_wrenches(
    case: Case, rng: np.random.Generator
) -> None:
    """inverse_dynamics == T^T (M_mj qacc + qfrc_bias - J_mj^T w) (mj_applyFT at the origin)."""
    worst = Worst("NE with f_ext vs mujoco")
    for i, (q, v, vdot) in enumerate(case.states):
        w = _wrenches(case, rng)
        ours = dynamics.inverse_dynamics(case.ours, q, v, vdot, w)
        ref = case.mjref.inverse_dynamics(q, v, vdot, w)
        worst.add(ours, ref, case.label(i, f"f_ext on {sorted(w)}"))
    worst.check()


def test_inverse_dynamics_equals_M_vdot_plus_Cv_plus_G_minus_sum_JT_w(
    case: Case, rng: np.random.Generator
) -> None:
    """Self-consistency: NE(q, v, vdot, f_ext) == M vdot + C v + G - sum_k J_k^T w_k with
    our own mass_matrix, mne and kinematics Jacobians."""
    worst = Worst("NE vs M vdot + C v + G - J^T w")
    for i, (q, v, vdot) in enumerate(case.states):
        w = _wrenches(case, rng)
        C, G = case.mne(i)
        kin = case.kin(i)
        expected = case.M(i) @ vdot + C @ v + G - sum(kin.J[k].T @ wk for k, wk in w.items())
        ours = dynamics.inverse_dynamics(case.ours, q, v, vdot, w)
        worst.add(ours, expected, case.label(i, f"f_ext on {sorted(w)}"))
    worst.check()


# ------------------------------------------------------------------ centroidal


def test_centroidal_map_matches_pinocchio_Ag(case: Case) -> None:
    """A_G(q) == Pinocchio computeCentroidalMap: [linear; angular] about the CoM, world."""
    worst = Worst("A_G vs pinocchio")
    for i, (q, v, _) in enumerate(case.states):
        A, _ = dynamics.centroidal_map(case.ours, q, v)
        worst.add(A, case.pin.Ag(q), case.label(i))
    worst.check()


def test_centroidal_Adot_v_matches_pinocchio_dAg_v(case: Case) -> None:
    """Adot_v == Pinocchio dAg @ v (computeCentroidalMapTimeVariation)."""
    worst = Worst("Adot_v vs pinocchio")
    for i, (q, v, _) in enumerate(case.states):
        _, Adot_v = dynamics.centroidal_map(case.ours, q, v)
        worst.add(Adot_v, case.pin.dAg_v(q, v), case.label(i))
    worst.check()


def test_centroidal_linear_rows_are_total_mass_times_com_jacobian(case: Case) -> None:
    """A_G[:3] == m J_com and Adot_v[:3] == m Jdot_v_com, with our own kinematics."""
    m = case.ours.total_mass
    A_worst, Ad_worst = Worst("A_G[:3] vs m J_com"), Worst("Adot_v[:3] vs m Jdot_v_com")
    for i, (q, v, _) in enumerate(case.states):
        A, Adot_v = dynamics.centroidal_map(case.ours, q, v)
        kin = case.kin(i)
        A_worst.add(A[:3], m * kin.J_com, case.label(i))
        Ad_worst.add(Adot_v[:3], m * kin.Jdot_v_com, case.label(i))
    A_worst.check()
    Ad_worst.check()


def test_centroidal_Adot_v_is_the_derivative_of_A_G_along_v(case: Case) -> None:
    """Adot_v == (A_G(q(+eps)) - A_G(q(-eps))) v / (2 eps), q(t) = integratePos(q, T v, t)."""
    worst = Worst("Adot_v vs finite difference of A_G", FD_RTOL)
    for i, (q, v, _) in enumerate(case.states):
        Ap, _ = dynamics.centroidal_map(case.ours, integrate(case.mj, q, v, FD_EPS), v)
        Am, _ = dynamics.centroidal_map(case.ours, integrate(case.mj, q, v, -FD_EPS), v)
        _, Adot_v = dynamics.centroidal_map(case.ours, q, v)
        worst.add(Adot_v, (Ap - Am) @ v / (2 * FD_EPS), case.label(i))
    worst.check()


def test_generalized_gravity_equals_mne_G(case: Case) -> None:
    """dynamics.generalized_gravity(q) is the MNE's G (same recursion, no velocity terms)."""
    worst = Worst("generalized_gravity vs mne G", 1e-14)
    for i, (q, v, _) in enumerate(case.states[:50]):
        worst.add(
            dynamics.generalized_gravity(case.ours, q),
            dynamics.mne(case.ours, q, v)[1],
            case.label(i),
        )
    worst.check()


def test_mass_and_mne_equals_the_separate_calls(case: Case) -> None:
    """dynamics.mass_and_mne(q, v) is (mass_matrix(q), *mne(q, v)), from one forward pass."""
    worst = Worst("mass_and_mne vs separate", 1e-14)
    for i, (q, v, _) in enumerate(case.states[:50]):
        M, C, G = dynamics.mass_and_mne(case.ours, q, v)
        C_ref, G_ref = dynamics.mne(case.ours, q, v)
        for ours, ref in ((M, dynamics.mass_matrix(case.ours, q)), (C, C_ref), (G, G_ref)):
            worst.add(ours, ref, case.label(i))
    worst.check()


def test_all_terms_equal_the_separate_calls(case: Case) -> None:
    """dynamics.compute_all_terms shares one forward pass: its M, C, G and centroidal map
    are those of mass_matrix, mne and centroidal_map."""
    worst = Worst("compute_all_terms vs separate", 1e-14)
    for i, (q, v, _) in enumerate(case.states[:50]):
        terms = dynamics.compute_all_terms(case.ours, q, v, centroidal=True)
        C_ref, G_ref = dynamics.mne(case.ours, q, v)
        pairs = [(terms.M, dynamics.mass_matrix(case.ours, q)), (terms.C, C_ref), (terms.G, G_ref)]
        pairs += zip(terms.centroidal, dynamics.centroidal_map(case.ours, q, v), strict=True)
        for ours, ref in pairs:
            worst.add(ours, ref, case.label(i))
    worst.check()
    assert dynamics.compute_all_terms(case.ours, q, v).centroidal is None


def test_floating_base_inverse_dynamics_leaves_the_base_free(
    case: Case, rng: np.random.Generator
) -> None:
    """Table III in full: with the base acceleration it returns, inverse_dynamics gives zero
    base wrench and its joint torques, with random joint accelerations and external wrenches."""
    worst = Worst("floating-base NE", 1e-10)
    for i, (q, v, vdot) in enumerate(case.states[:50]):
        w = _wrenches(case, rng)
        base_vdot, tau = dynamics.floating_base_inverse_dynamics(case.ours, q, v, vdot[6:], w)
        full = dynamics.inverse_dynamics(case.ours, q, v, np.concatenate((base_vdot, vdot[6:])), w)
        worst.add(full, np.concatenate((np.zeros(6), tau)), case.label(i))
    worst.check()
