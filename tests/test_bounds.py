"""Tests of delta_ctrl.bounds against an independent brute-force grid over the numpy wrappers.

The grid is plain numpy over ``DeltaModel``'s checked per-point wrappers (``ik``,
``mass_matrix``, ``gravity``, ``coriolis_matrix``, ``forward_dynamics``) and, for l_d, over
models built directly for the perturbed robots: it shares none of the batched, fused or
optimised code it checks.
"""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from delta_ctrl import DeltaModel
from delta_ctrl.bounds import BoundsEngine, alpha_bound, compute_bounds
from delta_ctrl.errors import ConfigError, WorkspaceError
from delta_ctrl.mismatch import Mismatch
from delta_ctrl.workspace import BoxRegion, JointBoxRegion, Workspace, sobol

V_M = 8.0
SAMPLES = 2**14


def fibonacci_sphere(n: int) -> np.ndarray:
    k = np.arange(n) + 0.5
    z = 1 - 2 * k / n
    phi = np.pi * (1 + 5**0.5) * k
    s = np.sqrt(1 - z * z)
    return np.column_stack([s * np.cos(phi), s * np.sin(phi), z])


def cylinder_grid(n_r: int, n_th: int, n_z: int) -> np.ndarray:
    pts = [(0.0, 0.0, z) for z in np.linspace(-0.47, -0.33, n_z)]
    for r in np.linspace(0, 0.15, n_r)[1:]:
        for th in np.arange(n_th) * 2 * np.pi / n_th:
            for z in np.linspace(-0.47, -0.33, n_z):
                pts.append((r * np.cos(th), r * np.sin(th), z))
    return np.array(pts)


@pytest.fixture(scope="module")
def model() -> DeltaModel:
    return DeltaModel()


@pytest.fixture(scope="module")
def grid(model: DeltaModel) -> dict[str, float]:
    """Brute force: 6 radii x 36 azimuths x 8 heights, 500 speed directions."""
    X = cylinder_grid(6, 36, 8)
    dirs = fibonacci_sphere(500)
    eye = np.eye(3)
    lo, hi, kg, kc = np.inf, -np.inf, 0.0, 0.0
    for x in X:
        q = model.ik(x)
        ev = np.linalg.eigvalsh(model.mass_matrix(q))
        lo, hi = min(lo, ev[0]), max(hi, ev[-1])
        kg = max(kg, np.linalg.norm(model.gravity(q)))
        Ck = np.stack([model.coriolis_matrix(q, eye[k]) for k in range(3)])  # C is linear in qd
        C = np.einsum("nk,kij->nij", dirs, Ck)
        kc = max(kc, np.linalg.norm(C, ord=2, axis=(1, 2)).max())
    return {"beta1": lo, "beta2": hi, "K_G": kg, "K_c": kc, "mu": kc * V_M}


@pytest.fixture(scope="module")
def engine(model: DeltaModel) -> BoundsEngine:
    return BoundsEngine(model, Workspace(joint_speed_bound=V_M))


@pytest.fixture(scope="module")
def bounds(model: DeltaModel, engine: BoundsEngine):
    return compute_bounds(model, samples=SAMPLES, engine=engine, show_progress=False)


@pytest.mark.parametrize("name", ["beta2", "K_c", "K_G", "mu"])
def test_maxima_against_the_grid(bounds, grid, name: str) -> None:
    est, ref = bounds.get(name).value, grid[name]
    assert est >= ref * (1 - 1e-9)  # at least the grid's maximum (rounding only)
    assert est <= ref * 1.01  # and within 1 % of it


def test_beta1_against_the_grid(bounds, grid) -> None:
    est, ref = bounds.beta1.value, grid["beta1"]
    assert est <= ref * (1 + 1e-9)
    assert est >= ref * 0.99


def test_relations(bounds) -> None:
    assert bounds.beta1.value <= bounds.beta2.value
    assert 0 < bounds.beta1.value
    # mu <= K_c V_m; in exact arithmetic they are equal (C linear in qd): both to 1e-6
    assert bounds.mu.value <= bounds.K_c.value * V_M * (1 + 1e-6)
    assert bounds.mu.value == pytest.approx(bounds.K_c.value * V_M, rel=1e-4)


@pytest.mark.parametrize("name", ["beta1", "beta2", "K_c", "K_G", "mu", "l_d"])
def test_argmax_reproduces_value(bounds, engine, name: str) -> None:
    b = bounds.get(name)
    assert engine.value_at(name, b.argmax) == pytest.approx(b.value, rel=1e-10)
    x = np.array(b.argmax["x"])
    assert np.hypot(x[0], x[1]) <= 0.15 + 1e-12 and -0.47 - 1e-12 <= x[2] <= -0.33 + 1e-12


@pytest.mark.parametrize("name", ["beta1", "beta2", "K_c", "K_G", "mu", "l_d"])
def test_convergence_record(bounds, name: str) -> None:
    conv = bounds.get(name).convergence
    assert [k for k, _ in conv] == ["10000", str(SAMPLES), "refined"]
    vals = np.array([v for _, v in conv]) * (-1 if name == "beta1" else 1)
    assert np.all(np.diff(vals) >= 0)  # running extremes never get worse


def _d_direct(model: DeltaModel, true: DeltaModel, mm: Mismatch, q, qd, tau, c, w) -> np.ndarray:
    """d of eq. (3) from two separately built models: Delta X = X_true - X_nominal."""
    wf = mm.viscous_friction * qd + c + w
    qdd = true.forward_dynamics(q, qd, tau - wf)
    return ((true.mass_matrix(q) - model.mass_matrix(q)) @ qdd
            + (true.coriolis_matrix(q, qd) - model.coriolis_matrix(q, qd)) @ qd
            + true.gravity(q) - model.gravity(q) + wf)


def test_disturbance_matches_separately_built_models(model: DeltaModel, engine: BoundsEngine) -> None:
    rng = np.random.default_rng(1)
    mm = engine.mismatch
    lo, hi = mm.parameter_box(model.params)
    X = Workspace.default().sample(5, seed=3)
    for x in X:
        q = model.ik(x)
        qd, tau, c, w = rng.normal(size=(4, 3))
        theta = lo + (hi - lo) * rng.random(6)
        true = DeltaModel(model.params.replace(**dict(zip(mm.parameter_names, theta))), jit=False)
        st = {"p": x[None], "qd": qd[None], "theta": theta[None], "a": tau[None], "c": c[None], "w": w[None]}
        got = engine.evaluate("l_d", st)[0]
        ref = np.linalg.norm(_d_direct(model, true, mm, q, qd, tau, c, w))
        assert got == pytest.approx(ref, rel=1e-9)


def test_l_d_against_the_grid(model: DeltaModel) -> None:
    """Payload and plate errors, viscous friction, torque-limited accelerations."""
    mm = Mismatch.none().replace(payload_max=0.02, plate_mass_error=0.05, viscous_friction=0.01)
    eng = BoundsEngine(model, Workspace(joint_speed_bound=V_M), mm)
    est = eng.compute(["l_d"], SAMPLES, V_m=V_M, show_progress=False)["l_d"]
    tl = model.params.torque_limit
    taus = np.array(list(itertools.product([-tl, tl], repeat=3)))  # d is affine in tau: vertices
    speeds = np.vstack([np.zeros((1, 3))] + [r * V_M * fibonacci_sphere(60) for r in (0.5, 1.0)])
    trues = [DeltaModel(mm.perturbed(model.params, {"plate_mass": e}, payload=p), jit=False)
             for e in (-0.05, 0.05) for p in (0.0, 0.02)]
    eye = np.eye(3)
    b = mm.viscous_friction
    ref = 0.0
    for x in cylinder_grid(3, 24, 3):
        q = model.ik(x)
        Mn, Gn = model.mass_matrix(q), model.gravity(q)
        Cn = np.einsum("nk,kij->nij", speeds, np.stack([model.coriolis_matrix(q, e) for e in eye]))
        for true in trues:
            Mt, Gt = true.mass_matrix(q), true.gravity(q)
            Ct = np.einsum("nk,kij->nij", speeds, np.stack([true.coriolis_matrix(q, e) for e in eye]))
            wf = b * speeds
            # real plant (1): Mt qdd = tau - Ct qd - Gt - w, for every speed and torque vertex
            rhs = taus[None, :, :] - (np.einsum("nij,nj->ni", Ct, speeds) + Gt + wf)[:, None, :]
            qdd = np.linalg.solve(Mt, rhs.reshape(-1, 3).T).T.reshape(rhs.shape)
            d = (qdd @ (Mt - Mn).T + (np.einsum("nij,nj->ni", Ct - Cn, speeds) + Gt - Gn + wf)[:, None, :])
            ref = max(ref, np.linalg.norm(d, axis=2).max())
    assert est.value >= ref * (1 - 1e-9)
    assert est.value <= ref * 1.01


def test_no_mismatch_no_disturbance(model: DeltaModel) -> None:
    eng = BoundsEngine(model, Workspace(joint_speed_bound=V_M), Mismatch.none())
    assert eng.compute(["l_d"], 2048, V_m=V_M, show_progress=False)["l_d"].value == pytest.approx(0.0, abs=1e-12)


def test_given_acceleration_bound(model: DeltaModel) -> None:
    """With ||qdd|| <= A and only a payload range, d = Delta m_nt (J^T J qdd + J^T Jdot qd + g J_z^T)."""
    mm = Mismatch.none().replace(payload_max=0.02, acceleration_bound=100.0)
    eng = BoundsEngine(model, Workspace(joint_speed_bound=V_M), mm)
    b = eng.compute(["l_d"], 4096, V_m=V_M, show_progress=False)["l_d"]
    assert "qdd" in b.argmax and np.linalg.norm(b.argmax["qdd"]) == pytest.approx(100.0, rel=1e-9)
    assert eng.value_at("l_d", b.argmax) == pytest.approx(b.value, rel=1e-10)


def test_alpha_bound() -> None:
    rng = np.random.default_rng(0)
    qd, qdd = rng.normal(size=(2, 200, 3))
    b = alpha_bound(qd, qdd, 0.5, t=np.arange(200) * 1e-3)
    ref = np.linalg.norm(qdd + 0.5 * qd, axis=1)
    assert b.value == pytest.approx(ref.max(), rel=1e-15)
    assert b.argmax["index"] == int(ref.argmax()) and b.argmax["t"] == pytest.approx(ref.argmax() * 1e-3)
    with pytest.raises(ConfigError, match="qd"):
        alpha_bound(qd[:, :2], qdd, 0.5)


def test_unreachable_workspace_is_an_error(model: DeltaModel) -> None:
    ws = Workspace(BoxRegion(-0.5, 0.5, -0.5, 0.5, -0.47, -0.33))
    with pytest.raises(WorkspaceError):
        compute_bounds(model, ws, samples=1024, show_progress=False)


def test_mu_and_l_d_need_V_m(model: DeltaModel) -> None:
    b = compute_bounds(model, samples=1024, refine=False, show_progress=False)
    assert b.mu is None and b.l_d is None and b.V_m is None


def test_closed_form_eigenvalues_equal_lapack(model) -> None:
    """The closed-form extreme eigenvalues of 3x3 symmetric stacks against numpy's eigvalsh.

    Random matrices, repeated eigenvalues (where the closed form hands over to LAPACK), and
    mass matrices along the robot's axis of symmetry (a double eigenvalue): within 1e-12 of
    the largest |eigenvalue|.
    """
    from delta_ctrl.bounds import _sym3_extreme_eigenvalues

    rng = np.random.default_rng(3)
    A = rng.normal(size=(5000, 3, 3))
    S = A + A.transpose(0, 2, 1)
    S[:3] = np.eye(3)
    S[3:6] = np.diag([1.0, 1.0, 2.0])
    S[6:9] = np.diag([1.0, 2.0, 2.0]) * 1e-3
    S[9] = 0.0
    X = np.column_stack([np.zeros(50), np.zeros(50), np.linspace(-0.47, -0.33, 50)])
    X[25:, 0] = np.linspace(1e-9, 1e-3, 25)
    M = model.batch("mass_matrix", model.batch("ik", X))
    for stack in (S, M):
        lo, hi = _sym3_extreme_eigenvalues(stack)
        ev = np.linalg.eigvalsh(stack)
        scale = np.maximum(np.abs(ev).max(axis=1), 1e-300)
        assert np.max(np.abs(lo - ev[:, 0]) / scale) < 1e-12
        assert np.max(np.abs(hi - ev[:, -1]) / scale) < 1e-12


def _solver_kind(eng: BoundsEngine, name: str) -> str:
    """"External" when the refinement solver of ``name`` runs on a compiled library, "SXFunction" when interpreted."""
    solver = eng._nlp(name)[0]
    kinds = {solver.get_function(f).class_name() for f in solver.get_function()}
    assert len(kinds) == 1, kinds
    return kinds.pop()


def test_compiled_refinement_is_loaded_by_the_oracle_key(model: DeltaModel, monkeypatch: pytest.MonkeyPatch) -> None:
    """A second engine of the same configuration loads the compiled NLP from the cache without generating
    its C (so without the symbolic derivatives); a different configuration (another torque limit: other
    constants in the NLP) gets its own library. The cache key is the oracle's serialisation: equal for
    the same configuration built twice, different for the other."""
    import delta_ctrl.bounds as bounds_module

    BoundsEngine(model, compiled_refinement=True)._nlp("K_G")  # compiled or found in the session's cache
    generated: list[str] = []
    real = bounds_module.ca.CodeGenerator

    def counting(name: str, opts: dict) -> object:
        if name.startswith("refine_"):
            generated.append(name)
        return real(name, opts)

    monkeypatch.setattr(bounds_module.ca, "CodeGenerator", counting)
    again = BoundsEngine(model, compiled_refinement=True)
    assert _solver_kind(again, "K_G") == "External" and generated == []
    heavier = DeltaModel(dataclasses.replace(model.params, payload_mass=0.3))
    other = BoundsEngine(heavier, compiled_refinement=True)
    assert _solver_kind(other, "K_G") == "External" and generated == ["refine_K_G_nlp.c"]
    interpreted = BoundsEngine(model, compiled_refinement=False)
    assert _solver_kind(interpreted, "K_G") == "SXFunction"
    key = again._oracles["K_G"].serialize()
    assert key == interpreted._oracles["K_G"].serialize() != other._oracles["K_G"].serialize()


def test_compiled_refinement_equals_interpreted(model: DeltaModel) -> None:
    """IPOPT on generated C finds the same refined bounds as on CasADi's interpreter.

    The same NLPs from the same starts, so the refined values agree to IPOPT's tolerance
    (stated: 1e-9 relative; observed identical). beta1, beta2 and K_G only, whose NLPs
    compile in about a second each (all six agree the same way: see the note of issue 16).
    """
    names = ["beta1", "beta2", "K_G"]
    eng = BoundsEngine(model, Workspace(joint_speed_bound=V_M), compiled_refinement=True)
    got = eng.compute(names, SAMPLES, show_progress=False)
    interpreted = BoundsEngine(model, Workspace(joint_speed_bound=V_M), compiled_refinement=False).compute(
        names, SAMPLES, show_progress=False)
    assert {_solver_kind(eng, k) for k in names} == {"External"}  # really compiled
    assert {_solver_kind(BoundsEngine(model, compiled_refinement=False), k) for k in names} == {"SXFunction"}
    for k in names:
        ref = interpreted[k]
        assert ref.convergence[-1][0] == got[k].convergence[-1][0] == "refined"
        assert got[k].value == pytest.approx(ref.value, rel=1e-9)
        assert eng.value_at(k, got[k].argmax) == pytest.approx(got[k].value, rel=1e-10)


def test_refinement_on_threads_equals_one_thread(model: DeltaModel) -> None:
    """The bounds' solves spread over two threads give the same bounds and maximisers as on one
    thread, exactly (tolerance 0: the same solves of the same NLPs from the same starts)."""
    names = ["beta1", "beta2", "K_c", "K_G", "mu", "l_d"]
    got = {}
    for threads in (1, 2):
        eng = BoundsEngine(model, Workspace(joint_speed_bound=V_M), refine_threads=threads)
        got[threads] = eng.compute(names, 2**12, V_m=V_M, show_progress=False)
    for k in names:
        assert got[1][k].convergence[-1][0] == "refined"
        assert got[2][k].value == got[1][k].value
        assert got[2][k].argmax == got[1][k].argmax


def test_top_equals_the_tail_of_the_full_sort() -> None:
    """The sampling's pool selection (argpartition) picks the indices of argsort's tail, ties included."""
    from delta_ctrl.bounds import _top

    rng = np.random.default_rng(0)
    for trial in range(300):
        n = int(rng.integers(1, 2000))
        vals = rng.random(n) if trial % 3 else np.round(rng.random(n), 2)  # every third with ties
        np.testing.assert_array_equal(_top(vals, 64), np.argsort(vals)[-64:])


@pytest.mark.parametrize("name", ["beta1", "beta2", "K_c", "K_G", "mu", "l_d"])
def test_each_bound_class_agrees_with_itself_and_the_grid_wrappers(model: DeltaModel, engine: BoundsEngine,
                                                                   name: str) -> None:
    """A bound class's decoding, exact evaluation and refinement objective describe one quantity.

    At sampled states (with the class's own auxiliary start ``u``), the NLP objective it builds
    equals ``objective_scale(evaluate(...))``, and ``evaluate`` equals the per-point numpy
    wrappers (eigvalsh, norm of G, 2-norm of C; l_d is checked separately above). Tolerance
    1e-10 relative: the same quantities through different arithmetic (measured ~1e-15).
    """
    import casadi as ca

    from delta_ctrl.bounds import BOUND_NAMES, SAMPLED_BOUNDS, RefinementNLP, sampled_bound

    assert list(SAMPLED_BOUNDS) == [n for n in BOUND_NAMES if n not in ("V_m", "alpha")]
    bound = sampled_bound(name)
    assert bound.name == name
    U = np.random.default_rng(3).random((5, bound.dims))
    states = bound.decode(engine, U, V_M)
    assert set(states) == {"p", *bound.blocks}
    nlp = RefinementNLP(engine)
    expr = bound.objective(engine, nlp)  # adds the bound's blocks
    obj = ca.Function("obj", [ca.vertcat(*nlp.blocks.values()), nlp.V], [expr])
    values = engine.evaluate(name, states)
    for i in range(len(U)):
        st = {k: v[i:i + 1] for k, v in states.items()}
        Q = engine.workspace.joint_angles(model, st["p"])
        x0 = np.concatenate([bound.aux_start(engine, st, Q) if k == "u" else st[k][0] for k in nlp.blocks])
        assert float(obj(x0, V_M)) == pytest.approx(bound.objective_scale(values[i]), rel=1e-10)
        q = model.ik(st["p"][0])
        if name in ("beta1", "beta2"):
            ev = np.linalg.eigvalsh(model.mass_matrix(q))
            want = ev[0] if name == "beta1" else ev[-1]
        elif name == "K_G":
            want = np.linalg.norm(model.gravity(q))
        elif name == "K_c":
            want = np.linalg.norm(model.coriolis_matrix(q, st["v"][0]), 2)
        elif name == "mu":
            want = np.linalg.norm(model.coriolis_matrix(q, st["qd"][0]), 2)
            assert np.linalg.norm(st["qd"][0]) == pytest.approx(V_M, rel=1e-12)  # on the sphere
        else:
            continue
        assert values[i] == pytest.approx(want, rel=1e-10)


def test_an_unknown_bound_name_is_a_config_error(engine: BoundsEngine) -> None:
    from delta_ctrl.bounds import sampled_bound

    for bad in ("V_m", "alpha", "beta3", None):
        with pytest.raises(ConfigError, match="unknown bound"):
            sampled_bound(bad)
    with pytest.raises(ConfigError, match="unknown bound"):
        engine.compute(["beta3"], 16, show_progress=False)


def test_bounds_that_do_not_depend_on_v_m_are_reused_and_equal_a_fresh_computation(model: DeltaModel) -> None:
    """A second compute() at another V_m (the report's second case) takes beta1, beta2, K_c and
    K_G from the engine's memo: they equal a fresh engine's exactly (tolerance 0, the same
    Sobol points and solves), while mu and l_d are recomputed at the new V_m."""
    names = ["beta1", "beta2", "K_c", "K_G", "mu", "l_d"]
    ws = Workspace(joint_speed_bound=V_M)
    eng = BoundsEngine(model, ws)
    eng.compute(names, 2**11, V_m=V_M, show_progress=False)
    again = eng.compute(names, 2**11, V_m=0.5 * V_M, show_progress=False)
    fresh = BoundsEngine(model, ws).compute(names, 2**11, V_m=0.5 * V_M, show_progress=False)
    assert len(eng._memo) == 4
    for k in names:
        assert again[k].value == fresh[k].value and again[k].argmax == fresh[k].argmax
        assert again[k].convergence == fresh[k].convergence


def test_the_sampling_pass_gives_each_bound_its_own_values(model: DeltaModel) -> None:
    """The one compiled call of a sampling pass (all bounds' terms, shared kinematics) gives the
    values each bound's own evaluation gives at the same states (tolerance 0), with and without l_d's
    torque mode, and in a box workspace."""
    from delta_ctrl.bounds import sampled_bound

    names = ["beta1", "beta2", "K_c", "K_G", "mu", "l_d"]
    q0 = model.home()
    for eng in (BoundsEngine(model),
                BoundsEngine(model, Workspace(region=BoxRegion(-0.1, 0.1, -0.1, 0.1, -0.45, -0.35)),
                             dataclasses.replace(Mismatch.default(), acceleration_bound=30.0)),
                BoundsEngine(model, Workspace(region=JointBoxRegion(q_min=tuple(q0 - 0.1), q_max=tuple(q0 + 0.1))))):
        out = eng.sample(names, 3000, V_m=6.0, show_progress=False)
        for k in names:
            rows = np.array([u for _, u in out[k][1]])
            state = sampled_bound(k).decode(eng, rows, 6.0)
            np.testing.assert_array_equal(eng.evaluate(k, state), [v for v, _ in out[k][1]])
    # and the points are validated as Workspace.joint_angles validates them: the same error
    far = BoundsEngine(model, Workspace(region=BoxRegion(-0.6, 0.6, -0.6, 0.6, -0.47, -0.33)))
    with pytest.raises(WorkspaceError) as by_pass:
        far.sample(names, 2000, V_m=6.0, show_progress=False)
    with pytest.raises(WorkspaceError) as by_workspace:
        far.workspace.joint_angles(model, far.workspace.from_unit(sobol(21, 2000)))  # the same points
    assert str(by_pass.value) == str(by_workspace.value)
