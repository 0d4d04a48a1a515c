"""SARSOP against independent solutions: Tiger's known value, value iteration on a fine
belief grid for two-state models, Monte Carlo returns on three models (one with > 100
states), and the terminal-state convention."""

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from rover_mj.pomdp import SolverOptions, load_expertise, simulate, solve
from rover_mj.pomdp.examples import rock_sample, tiger


def grid_solution(model, n_upper=4001, n_lower=1001, tol=1e-9):
    # Small matrix products: a multi-threaded BLAS only contends on the shared cores.
    with threadpool_limits(limits=1, user_api="blas"):
        return _grid_solution(model, n_upper, n_lower, tol)


def _grid_solution(model, n_upper, n_lower, tol):
    """Independent bounds for a two-state model on a grid of beliefs x = P(state 1).

    Upper: value iteration with linear interpolation between grid points, started above
    V*; since V* is convex, every iterate stays above V*. Lower: point-based value
    iteration on the grid from the blind policies; every vector is a plan's value.
    Returns (x, upper values, Q-values (n, A) of the upper scheme, lower-bound vectors).
    """
    T, Z, R, g = model.dense_T(), model.Z, model.R, model.discount
    A, O = model.n_actions, model.n_observations

    def successors(x):
        B = np.stack([1 - x, x], axis=1)
        out = []
        for a in range(A):
            P = B @ T[a]
            for o in range(O):
                X = P * Z[a, :, o]
                p = X.sum(axis=1)
                out.append((a, o, X, p, np.divide(X[:, 1], p, out=np.zeros_like(p),
                                                  where=p > 0)))
        return B, out

    x = np.linspace(0.0, 1.0, n_upper)
    B, succ = successors(x)
    rb = B @ R.T
    V = np.full(len(x), max(R.max(), 0.0) / (1 - g))
    while True:
        Q = rb.copy()
        for a, _, _, p, xn in succ:
            Q[:, a] += g * p * np.interp(xn, x, V)
        new = Q.max(axis=1)
        done = np.max(np.abs(new - V)) < tol
        V = new
        if done:
            break

    xl = np.linspace(0.0, 1.0, n_lower)
    Bl, succ_l = successors(xl)
    G = np.stack([np.linalg.solve(np.eye(2) - g * T[a], R[a]) for a in range(A)])
    values = (Bl @ G.T).max(axis=1)
    while True:
        cand = np.repeat(R[:, None, :], len(xl), axis=1).copy()  # (A, n, 2)
        for a, o, X, _, _ in succ_l:
            best = np.argmax(X @ G.T, axis=1)
            cand[a] += g * (Z[a, :, o][None] * G[best]) @ T[a].T
        pick = np.argmax(np.einsum("ans,ns->an", cand, Bl), axis=0)
        vecs = cand[pick, np.arange(len(xl))]
        G = np.unique(np.round(np.concatenate([G, vecs]), 12), axis=0)
        G = G[np.unique(np.argmax(Bl @ G.T, axis=1))]
        new = (Bl @ G.T).max(axis=1)
        done = np.max(new - values) < tol
        values = new
        if done:
            break
    return x, V, Q, G


def reachable_beliefs(model, steps, cap=20_000):
    """x = P(state 1) of every belief reachable from the start in at most ``steps`` steps
    (any action, any observation of positive probability), rounded to 1e-12, sorted."""
    T, Z = model.dense_T(), model.Z
    seen = {round(float(model.start[1]), 12)}
    frontier = np.array([model.start[1]])
    for _ in range(steps):
        B = np.stack([1 - frontier, frontier], axis=1)
        nxt = []
        for a in range(model.n_actions):
            P = B @ T[a]
            for o in range(model.n_observations):
                X = P * Z[a, :, o]
                p = X.sum(axis=1)
                nxt.append(X[p > 1e-12, 1] / p[p > 1e-12])
        fresh = {round(float(v), 12) for v in np.concatenate(nxt)} - seen
        seen |= fresh
        if not fresh or len(seen) > cap:
            break
        frontier = np.array(sorted(fresh))
    return np.array(sorted(seen))


@pytest.fixture(scope="module")
def expertise():
    return load_expertise()


def test_tiger_brackets_its_known_value():
    policy = solve(tiger(), precision=1e-3)
    # 19.371 is given to three decimals: V* lies in [19.3705, 19.3715], which the bounds
    # must meet (V* itself is 19.3713 to 19.3720, see the grid test).
    assert policy.lower_bound - 5e-4 <= 19.371 <= policy.upper_bound + 5e-4
    assert round(policy.lower_bound, 3) <= 19.371 <= round(policy.upper_bound, 3)
    assert policy.upper_bound - policy.lower_bound < 1e-3
    assert policy.info["converged"]
    assert abs(policy.value(np.array([0.5, 0.5])) - policy.lower_bound) < 1e-12


@pytest.mark.parametrize("which", ["tiger", "expertise", "tiger-sawtooth"])
def test_two_state_models_agree_with_grid_value_iteration(which, expertise):
    model = tiger() if which.startswith("tiger") else expertise[0]
    options = SolverOptions(hull_1d=False) if which.endswith("sawtooth") else None
    policy = solve(model, precision=1e-3, options=options)
    x, upper, Q, G = grid_solution(model)
    b0 = model.start
    grid_hi = float(np.interp(b0[1], x, upper))
    grid_lo = float((G @ b0).max())
    # Both are bounds on the same V*(b0): the intervals must overlap ...
    assert grid_lo <= policy.upper_bound + 1e-9
    assert policy.lower_bound <= grid_hi + 1e-9
    # ... and the grid's own interval is tight, so SARSOP's value is the grid's within
    # SARSOP's gap plus the grid's.
    assert grid_hi - grid_lo < 2e-3
    gap = policy.upper_bound - policy.lower_bound
    assert abs(policy.lower_bound - grid_lo) <= gap + (grid_hi - grid_lo)

    # The same action at every belief a run from the start can reach (by any actions and
    # observations, up to 12 steps), except near a switch: within one grid spacing of a
    # switch of the grid policy, or where the two actions are worth the same within the
    # combined precision. (Between the reachable beliefs a switch can be off: no run
    # comes there, and a policy exact there too needs many more vectors: Tiger's are 5.)
    r = reachable_beliefs(model, steps=12)
    Qr = np.stack([np.interp(r, x, Q[:, a]) for a in range(model.n_actions)], axis=1)
    grid_action = np.argmax(Q, axis=1)
    switch = x[np.flatnonzero(np.diff(grid_action) != 0)]
    near = (np.abs(r[:, None] - switch[None]) <= 2 * (x[1] - x[0])).any(axis=1)
    ours = policy.actions_for(np.stack([1 - r, r], axis=1))
    loss = Qr.max(axis=1) - Qr[np.arange(len(r)), ours]
    tied = loss <= 2 * (gap + grid_hi - grid_lo)
    wrong = (ours != np.argmax(Qr, axis=1)) & ~near & ~tied
    assert not wrong.any(), f"actions differ at beliefs {r[wrong][:10]}, loss {loss[wrong][:10]}"
    assert len(switch) >= 1 and len(r) >= 20  # the comparison covers a decision boundary
    assert len(set(np.argmax(Qr, axis=1))) >= 2


def _check_simulation(model, policy, runs, steps, seed):
    result = simulate(model, policy, runs=runs, steps=steps, rng=np.random.default_rng(seed))
    # Truncating at `steps` changes the return by at most this.
    tail = model.discount ** steps * np.abs(model.R).max() / (1 - model.discount)
    lo, hi = result.mean - result.ci95 - tail, result.mean + result.ci95 + tail
    # The policy's value lies in [lower bound, V*] and V* <= upper bound.
    assert lo <= policy.upper_bound and policy.lower_bound <= hi, (result, policy)
    return result


def test_simulated_return_matches_the_bounds_tiger():
    policy = solve(tiger(), precision=1e-3)
    _check_simulation(tiger(), policy, runs=6000, steps=250, seed=1)


def test_simulated_return_matches_the_bounds_expertise(expertise):
    model, policy = expertise
    result = _check_simulation(model, policy, runs=4000, steps=250, seed=2)
    assert result.ci95 < 0.5  # tight enough to mean something at this value scale


def test_simulated_return_matches_the_bounds_rock_sample_4_4():
    model = rock_sample(4, 4)
    assert model.n_states == 257 and model.terminal.sum() == 1
    policy = solve(model, precision=1e-3, timeout=60)
    assert policy.info["converged"]
    result = _check_simulation(model, policy, runs=3000, steps=120, seed=3)
    assert result.ci95 < 0.3


@pytest.mark.parametrize(("build", "engines", "precision"), [
    (lambda sparse: rock_sample(n=3, rocks=((0, 2), (2, 1)), sparse=sparse), (False, True),
     1e-3),
    (lambda sparse: rock_sample(n=4, rocks=((0, 2), (2, 1), (3, 3)), sparse=sparse),
     (False, True), 1e-3),
    # The published RockSample(4,4) through the compiled engine only: the numpy engine
    # takes 50 CPU s a run on it, and the three-rock grid above crosses the same paths.
    (lambda sparse: rock_sample(4, 4, sparse=sparse), (True,), 1e-2),
    (lambda sparse: tiger(), (False, True), 1e-3),
])
def test_sparse_and_dense_paths_give_the_same_bounds(build, engines, precision):
    # Dense storage through the numpy engine, sparse storage through the compiled one,
    # and the crossings: every run converges, so all the intervals hold V*(b0) and
    # their lower bounds agree within the precision. The timeout only matters on a
    # loaded machine: every run must converge.
    dense, sparse = build(False), build(True)
    np.testing.assert_array_equal(sparse.dense_T(), dense.dense_T())
    models = [m for m in (dense, sparse) for _ in engines]
    runs = [solve(m, precision=precision, timeout=600, options=SolverOptions(sparse=engine))
            for m in (dense, sparse) for engine in engines]
    assert all(p.info["converged"] for p in runs)
    lows = [p.lower_bound for p in runs]
    assert max(lows) - min(lows) <= precision
    assert max(lows) <= min(p.upper_bound for p in runs) + 1e-9
    # The policies' vectors are values of plans: each lower bound is attained at b0.
    for m, p in zip(models, runs, strict=True):
        assert abs(p.value(m.start) - p.lower_bound) < 1e-9


def test_simulation_reads_sparse_storage_like_dense():
    dense = rock_sample(n=3, rocks=((0, 2), (2, 1)))
    sparse = rock_sample(n=3, rocks=((0, 2), (2, 1)), sparse=True)
    assert sparse.is_sparse and not dense.is_sparse
    policy = solve(dense, precision=0.01)
    ra = simulate(dense, policy, runs=500, steps=60, rng=np.random.default_rng(4))
    rb = simulate(sparse, policy, runs=500, steps=60, rng=np.random.default_rng(4))
    np.testing.assert_allclose(ra.returns, rb.returns)


def test_terminal_states_have_value_zero():
    model = rock_sample(n=3, rocks=((1, 1),))
    exit_state = model.states.index("exit")
    assert model.terminal.tolist() == [s == exit_state for s in range(model.n_states)]
    policy = solve(model, precision=0.05, timeout=30)
    e = np.eye(model.n_states)[exit_state]
    assert policy.value(e) == 0.0


def test_solve_rejects_bad_arguments():
    with pytest.raises(ValueError, match="precision"):
        solve(tiger(), precision=0)
    with pytest.raises(ValueError, match="timeout"):
        solve(tiger(), timeout=-1)
    with pytest.raises(ValueError, match="zeta"):
        SolverOptions(zeta=0)


def test_timeout_returns_valid_bounds():
    policy = solve(rock_sample(), precision=1e-6, timeout=0.5)
    assert not policy.info["converged"]
    assert policy.lower_bound <= policy.upper_bound
