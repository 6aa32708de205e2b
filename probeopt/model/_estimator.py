"""The prior-trained linear estimate of a probe's coefficients: a Wiener filter on its readings.

A probe's piecewise-constant coefficients c_i = S_i / (ρ/π C_i) are noisy, biased views of the
coefficients y_i that reproduce the lighting best (for shading: y = argmin E_T |∫ T (L̂ − L)|²,
the transport-weighted projection of L on the cells). Over samples e of a lighting prior, the
linear minimum-mean-square-error estimate of y from the coefficients that were seen, O, is

    ŷ = A_O c_O,   A_O = Σ_yO (Σ_OO + σ² diag Σ_OO)⁻¹,

with the weighted second moments Σ_cc = Σ_e w_e c_e c_eᵀ and Σ_yc = Σ_e w_e y_e c_eᵀ, w_e = 1/D_e²
(D_e the environment's shading scale, so every environment counts by its relative error) and σ
the relative reading noise. The estimate has no intercept: it is *linear*, so it scales with
the lighting. (An affine estimate μ + R(S − Mμ) is dominated by the brightest rooms of a prior
that spans two decades in brightness; on held-out rooms it had 2–3× the error of the
piecewise-constant estimate, against 18 % less for the linear one; docs/model.md.)

Shrinkage toward the piecewise-constant estimate: on the seen cells the estimate is
(1 − λ) ŷ + λ c, with λ ∈ [0, 1] chosen by K-fold cross-validation over the samples, so a prior
that does not help yields λ = 1, the piecewise-constant estimate itself. Unseen cells (hidden,
saturated or rejected patches) take ŷ alone: filled from the seen ones.

Conditioned on the sun (`SunMoments`, a sun-aware reconstruction's estimate): the sky in the
sun's cell depends on where the sun sits in it (the aureole around the sun is brighter than
the neighbouring cells, the more so the nearer the sun is to the cell's edge), which one pooled
moment averages away. A sun-aware estimate therefore also keeps, at `SUN_ANCHORS` directions
spread over the samples' suns, the second moment of the samples whose sun is near each one;
the sky in the sun's cell is regressed on the other cells with the moment at the anchor
nearest the sun.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

#: The relative noise of a reading (σ above): 1 %, what an exposure-bracketed photo of a
#: matte patch reaches (docs/model.md). It regularises the regression.
READING_NOISE = 0.01
#: Folds of the cross-validation that picks the shrinkage λ.
SHRINKAGE_FOLDS = 5
#: The λ the cross-validation chooses from.
SHRINKAGE_GRID = tuple(i / 10 for i in range(11))
#: Anchors of the sun-conditioned moments (`SunMoments`), chosen among the samples' suns by
#: farthest-point selection (9° apart at most on Zürich's 21 June path, 256 samples).
#: Zürich 21 June, 1 % reading noise, the sun's irradiance Ê against the pooled moment: the
#: 95th percentile of |Ê/E − 1| from 1.8 % to 1.5 % with 14d and from 3.8 % to 2.9 % with 6d
#: (experiments/reconstructions.py); 8 and 32 anchors gave 3.2 % and 2.8 % with 6d.
SUN_ANCHORS = 16
#: The sun's cell is read from this many of its nearest seen cells (every other cell up to
#: k = 17): the small solve per row keeps the cost of the sun-conditioned estimate independent
#: of k (110d: 0.48 % / 1.47 % median / 95th percentile, against 0.46 % / 1.49 % pooled).
SUN_PREDICTORS = 16
#: The width of the sun kernel exp((cos θ − 1) / (1 − cos θ_w)): θ_w = this, or the anchors'
#: fill distance where that is wider. In a prototype of the same regression (6d, the 95th
#: percentile of |Ê/E − 1|, 3.96 % pooled), widths of 4–8° gave 3.14–3.19 %, 15° 3.21 % and
#: 30° 3.24 %.
SUN_KERNEL_DEG = 6.0


# The estimate's entry points are compiled functions (`eqx.filter_jit`, `jax.jit`): called
# eagerly (a fit, a table, a test), each of their many small operations, and each of the
# Cholesky's loops, would otherwise compile as a program of its own for every shape. Inside
# a loss they are traced into its program as before.


class LinearEstimator(eqx.Module):
    """A fitted linear estimate of k coefficients from any subset of the k seen ones.

    - `second_moment`: (k, k) Σ_cc of the piecewise-constant coefficients, (W·sr⁻¹·m⁻²)².
    - `cross_moment`: (k, k) Σ_yc of the target coefficients with them.
    - `shrinkage`: λ toward the piecewise-constant estimate on seen cells.
    - `noise`: σ, the relative reading noise it was fitted for.
    """

    second_moment: Float[Array, "k k"]
    cross_moment: Float[Array, "k k"]
    shrinkage: Float[Array, ""]
    noise: float = eqx.field(static=True, default=READING_NOISE)
    #: The second moments conditioned on the sun (a sun-aware estimate), or None.
    sun: "SunMoments | None" = None

    @property
    def k(self) -> int:
        return self.second_moment.shape[0]

    def _normal(self, seen: Bool[Array, " k"]) -> Float[Array, "k k"]:
        """Σ_OO + σ² diag Σ_OO on the seen block, the identity on the unseen one."""
        return _normal_matrix(self.second_moment, seen.astype(self.second_moment.dtype), self.noise)

    @eqx.filter_jit
    def inverse(self, seen: Bool[Array, " k"]) -> Float[Array, "k k"]:
        """P, the inverse of the normal matrix of `seen` (symmetric): what `regression`,
        `readings` and `matrix` solve with, computed once for all three."""
        return spd_solve(self._normal(seen), jnp.eye(self.k, dtype=self.second_moment.dtype))

    @eqx.filter_jit
    def regression(
        self, seen: Bool[Array, " k"], inverse: Float[Array, "k k"] | None = None
    ) -> Float[Array, "k k"]:
        """A_O: (k, k), zero columns on unseen cells (the Wiener filter, before shrinkage);
        `inverse`: `inverse(seen)` when the caller has it."""
        m = seen.astype(self.second_moment.dtype)
        syx = self.cross_moment * m[None, :]
        if inverse is None:
            return spd_solve(self._normal(seen), syx.T).T
        return syx @ inverse

    @eqx.filter_jit
    def matrix(
        self, seen: Bool[Array, " k"], inverse: Float[Array, "k k"] | None = None
    ) -> Float[Array, "k k"]:
        """The estimate's matrix W (ŷ = W c, c zero on unseen cells): (1 − λ) A_O + λ I on the
        rows of seen cells, A_O on the rows of unseen ones."""
        a = self.regression(seen, inverse)
        m = seen.astype(a.dtype)
        return a - self.shrinkage * m[:, None] * (a - jnp.diag(m))

    def _held_out_solve(
        self,
        seen: Bool[Array, " k"],
        cell: Int[Array, " r"],
        b: Float[Array, "r k"],
        inverse: Float[Array, "k k"] | None,
    ) -> tuple[Float[Array, "r k"], Float[Array, "r k"]]:
        """Row r: N_r⁻¹ b_r on the cells seen but cell_r (N_r the normal matrix with cell_r
        held out), and that mask. From one inverse P of the normal matrix of `seen`, by the
        rank-one downdate (N_{−i,−i})⁻¹ = P_{−i,−i} − P_{−i,i} P_{i,−i} / P_ii (the Schur
        complement): O(k²) per row, no matrix per row."""
        k, dtype = self.k, self.second_moment.dtype
        p = self.inverse(seen) if inverse is None else inverse
        m = (seen[None, :] & (jnp.arange(k)[None, :] != cell[:, None])).astype(dtype)  # (r, k)
        b = b * m
        column = p[cell]  # (r, k): P_{i·} = P_{·i}
        z = b @ p - column * (jnp.sum(column * b, axis=1) / p[cell, cell])[:, None]
        return m * z, m

    @eqx.filter_jit
    def readings(
        self, seen: Bool[Array, " k"], inverse: Float[Array, "k k"] | None = None
    ) -> Float[Array, "k k"]:
        """Row i: the weights (k,) of the linear estimate of c_i from the other seen
        coefficients, the row of Σ_cc's regression with i held out (zero at i and at unseen
        cells): `reading(i, seen)` for every i (`_held_out_solve`)."""
        return self._held_out_solve(seen, jnp.arange(self.k), self.second_moment, inverse)[0]

    @eqx.filter_jit
    def sun_readings(
        self,
        seen: Bool[Array, " k"],
        cell: Int[Array, " r"],
        sun_direction: Float[Array, "r 3"],
        directions: Float[Array, "k 3"],
        inverse: Float[Array, "k k"] | None = None,
    ) -> Float[Array, "r k"]:
        """Row r: the weights (k,) of the estimate of c_{cell_r} from other seen coefficients.

        With `sun`: from the `SUN_PREDICTORS` seen cells whose generators (`directions`) are
        nearest cell_r's, by the second moment at the anchor nearest `sun_direction_r` (the
        samples whose sun was near). Without: `readings(seen, inverse)[cell]`, every other
        seen cell by the pooled moment."""
        if self.sun is None:
            return self.readings(seen, inverse)[cell]
        dtype = self.second_moment.dtype
        r, k = cell.shape[0], self.k
        near, valid = nearest_seen_cells(directions, cell, seen, min(SUN_PREDICTORS, k - 1))
        at = self.sun.nearest(sun_direction)[:, None]  # (r, 1)
        moments = self.sun.second_moments
        sub = moments[at[:, :, None], near[:, :, None], near[:, None, :]]  # (r, m, m)
        target = moments[at, near, cell[:, None]]  # (r, m)
        rows = jnp.arange(r)[:, None]
        v = valid.astype(dtype)
        normal = jax.vmap(_normal_matrix, (0, 0, None))(sub, v, self.noise)
        weights = jax.vmap(lambda a, b: spd_solve(a, b[:, None])[:, 0])(normal, target * v)
        return jnp.zeros((r, k), dtype).at[rows, near].add(weights * v)

    def sun_tables(
        self, seen: Bool[Array, " k"], directions: Float[Array, "k 3"]
    ) -> Float[Array, "b k k"]:
        """`sun_readings` of every cell at each anchor of `sun` (b, k, k): row [b, i] reads
        cell i with anchor b's moment."""
        if self.sun is None:
            raise ValueError("this estimate has no sun-conditioned moments (`SunMoments`)")
        b, k = self.sun.anchors.shape[0], self.k
        cells = jnp.tile(jnp.arange(k), b)
        suns = jnp.repeat(self.sun.anchors, k, axis=0)
        return self.sun_readings(seen, cells, suns, directions).reshape(b, k, k)

    @eqx.filter_jit
    def reading(self, cell: int | Array, seen: Bool[Array, " k"]) -> Float[Array, " k"]:
        """The weights (k,) of the linear estimate of c_cell from the other seen coefficients
        (a row of `readings`), by one solve."""
        seen = seen & (jnp.arange(self.k) != cell)
        m = seen.astype(self.second_moment.dtype)
        target = self.second_moment[cell] * m
        return spd_solve(self._normal(seen), target[:, None])[:, 0]

    def describe(self) -> dict:
        out = {"noise": self.noise, "shrinkage": float(self.shrinkage), "k": self.k}
        if self.sun is not None:
            out["sun_anchors"] = int(self.sun.anchors.shape[0])
        return out


class SunMoments(eqx.Module):
    """Second moments of the samples' coefficients conditioned on their sun (`sun_moments`).

    - `anchors`: (b, 3) unit sun directions (ENU, the probe frame) the moments are taken at.
    - `second_moments`: (b, k, k) at each anchor, Σ_cc of the samples weighted by how near
      their sun is to it, (W·sr⁻¹·m⁻²)².
    """

    anchors: Float[Array, "b 3"]
    second_moments: Float[Array, "b k k"]

    def nearest(self, directions: Float[Array, "r 3"]) -> Int[Array, " r"]:
        """The anchor nearest each direction."""
        return jnp.argmax(directions.astype(self.anchors.dtype) @ self.anchors.T, axis=1)


@eqx.filter_jit
def sun_moments(
    coefficients: Float[Array, "e k"],
    weights: Float[Array, " e"],
    suns: Float[Array, "e 3"],
    pooled: Float[Array, "k k"],
    *,
    anchors: int = SUN_ANCHORS,
) -> SunMoments:
    """The second moments at `anchors` sun directions chosen among the samples' `suns` (unit
    vectors; a sample without a sun above the horizon has z ≤ 0, e.g. the zero vector) by
    farthest-point selection. At anchor a_b, the samples count by w_e exp((s_e·a_b − 1)/h),
    h = 1 − cos of `SUN_KERNEL_DEG` or the anchors' fill distance, whichever is wider, and
    the moment is shrunk toward the `pooled` one as if that were k more samples (an anchor
    with few samples near it falls back on the pooled regression; without any lit sample
    every moment is the pooled one). Differentiable in the coefficients."""
    k = coefficients.shape[1]
    dtype = coefficients.dtype
    s = jax.lax.stop_gradient(suns).astype(dtype)
    lit = (s[:, 2] > 0) & (weights > 0)
    # 1 − cos of the angle to the nearest anchor so far (−1 on unlit samples: never picked).
    first = jnp.argmax(lit)

    def gap(j):
        return jnp.where(lit, 1.0 - s @ s[j], -1.0)

    def pick(i, state):
        chosen, distance = state
        j = jnp.argmax(distance)
        return chosen.at[i].set(j), jnp.minimum(distance, gap(j))

    chosen = jnp.zeros(anchors, first.dtype).at[0].set(first)
    chosen, distance = jax.lax.fori_loop(1, anchors, pick, (chosen, gap(first)))
    at = s[chosen]
    width = jnp.maximum(1.0 - jnp.cos(jnp.deg2rad(SUN_KERNEL_DEG)), jnp.max(distance))
    kernel = jnp.where(lit[None, :], jnp.exp((at @ s.T - 1.0) / width), 0.0)  # (b, e)
    mass = jnp.sum(kernel, axis=1)  # samples near each anchor
    wk = kernel * weights[None, :]
    wk = wk / jnp.maximum(jnp.sum(wk, axis=1, keepdims=True), jnp.finfo(dtype).tiny)
    local = jnp.einsum("be,ei->bie", wk, coefficients) @ coefficients  # (b, k, k)
    share = (mass / (mass + k))[:, None, None]
    return SunMoments(at, share * local + (1.0 - share) * pooled[None])


@jax.jit
def spd_solve(a: Float[Array, "k k"], b: Float[Array, "k m"]) -> Float[Array, "k m"]:
    """a⁻¹ b for a symmetric positive-definite a: a Cholesky factorisation written in JAX
    loops, differentiated implicitly (`lax.custom_linear_solve`: the gradient is one more solve
    with the same factor, not the loops' own derivative). O(k³); forward and reverse mode.

    Not `jnp.linalg.solve`: on the CPU its LAPACK kernel hands the work to XLA's thread pool
    and waits, and two such kernels scheduled side by side in one program (the folds' fits, the
    per-cell estimates) can hold every thread of a small pool while each waits on the other,
    which hung the sun-path design about one run in three on 2 cores (jaxlib 0.10.2)."""
    a, b = jnp.asarray(a), jnp.asarray(b)
    a = 0.5 * (a + a.T)
    lower = _cholesky(jax.lax.stop_gradient(a))
    return jax.lax.custom_linear_solve(
        lambda x: a @ x, b, lambda _, rhs: _substitute(lower, rhs), symmetric=True
    )


def _cholesky(a: Float[Array, "k k"]) -> Float[Array, "k k"]:
    """The lower Cholesky factor L (a = L Lᵀ), right-looking, one column per iteration."""
    k = a.shape[0]
    index = jnp.arange(k)

    def column(j, lower):
        pivot = jnp.sqrt(lower[j, j])
        below = jnp.where(index > j, lower[:, j] / pivot, 0.0).at[j].set(pivot)
        trailing = (index[:, None] > j) & (index[None, :] > j)
        lower = lower - jnp.where(trailing, jnp.outer(below, below), 0.0)
        return lower.at[:, j].set(below)

    return jnp.tril(jax.lax.fori_loop(0, k, column, a))


def _substitute(lower: Float[Array, "k k"], b: Float[Array, "k m"]) -> Float[Array, "k m"]:
    """(L Lᵀ)⁻¹ b: forward substitution through L, then back through Lᵀ."""
    k = lower.shape[0]

    def forward(i, x):
        return x.at[i].set((b[i] - lower[i] @ x) / lower[i, i])

    def backward(step, x):
        i = k - 1 - step
        return x.at[i].set((x[i] - lower[:, i] @ x + lower[i, i] * x[i]) / lower[i, i])

    return jax.lax.fori_loop(0, k, backward, jax.lax.fori_loop(0, k, forward, jnp.zeros_like(b)))


def nearest_seen_cells(
    directions: Float[Array, "k 3"], cell: Int[Array, " r"], seen: Bool[Array, " k"], n: int
) -> tuple[Int[Array, "r n"], Bool[Array, "r n"]]:
    """The `n` seen cells other than cell_r whose generators are nearest cell_r's (r, n), and
    which of them are real (False where fewer than n other cells are seen)."""
    k = directions.shape[0]
    dots = directions[cell] @ directions.T  # (r, k)
    usable = seen[None, :] & (jnp.arange(k)[None, :] != cell[:, None])
    # A partial selection, not a sort of every row (k = 110: 256 rows of 110).
    _, order = jax.lax.top_k(jnp.where(usable, dots, -jnp.inf), n)
    return order, jnp.take_along_axis(usable, order, axis=1)


def _normal_matrix(
    moment: Float[Array, "k k"], m: Float[Array, " k"], noise: float
) -> Float[Array, "k k"]:
    """The normal matrix of `LinearEstimator._normal`: Σ + σ² diag Σ on the block where the
    mask `m` is 1, the identity where it is 0."""
    diag = jnp.diagonal(moment)
    sxx = moment * m[:, None] * m[None, :]
    # A relative floor keeps a cell that no sample lit (Σ_ii = 0) invertible.
    floor = 1e-12 * jnp.maximum(jnp.max(diag), jnp.finfo(diag.dtype).tiny)
    return sxx + jnp.diag(m * (noise**2 * diag + floor) + (1.0 - m))


def _moments(c, y, w):
    w = w / jnp.maximum(jnp.sum(w), jnp.finfo(w.dtype).tiny)
    return (c * w[:, None]).T @ c, (y * w[:, None]).T @ c


@eqx.filter_jit
def fit_estimator(
    coefficients: Float[Array, "e k"],
    targets: Float[Array, "e k"],
    weights: Float[Array, " e"],
    *,
    metric: Float[Array, "k k"] | None = None,
    noise: float = READING_NOISE,
    folds: int = SHRINKAGE_FOLDS,
    suns: Float[Array, "e 3"] | None = None,
) -> LinearEstimator:
    """Fit a `LinearEstimator` on samples: their piecewise-constant `coefficients` (with the
    reading noise σ = `noise` applied in the moments), the `targets` y and the sample
    `weights` (0 drops a sample, e.g. padding). λ minimises the cross-validated error
    Σ_e w_e (ŷ_e − y_e)ᵀ G (ŷ_e − y_e) over `SHRINKAGE_GRID`, G = `metric` (default I),
    with the samples dealt to `folds` folds in turn. Differentiable in the moments (λ is a
    choice: no gradient). `suns`: the samples' sun directions (z ≤ 0 for none), for a
    sun-aware estimate's `SunMoments`."""
    e, k = coefficients.shape
    dtype = coefficients.dtype
    g = jnp.eye(k, dtype=dtype) if metric is None else metric
    fold = jnp.arange(e) % folds
    grid = jnp.asarray(SHRINKAGE_GRID, dtype)
    seen = jnp.ones(k, bool)

    def fold_error(f):
        held = (fold == f).astype(dtype) * weights
        sxx, syx = _moments(coefficients, targets, weights - held)
        a = LinearEstimator(sxx, syx, jnp.zeros((), dtype), noise).regression(seen)
        wiener = coefficients @ a.T  # (e, k)
        # ŷ(λ) − y = (wiener − y) + λ (c − wiener): a quadratic in λ per sample.
        r0, r1 = wiener - targets, coefficients - wiener
        q = lambda u, v: jnp.sum(held * jnp.einsum("ei,ij,ej->e", u, g, v))
        return q(r0, r0) + 2 * grid * q(r0, r1) + grid**2 * q(r1, r1)

    errors = sum(fold_error(f) for f in range(folds))
    shrinkage = jax.lax.stop_gradient(grid[jnp.argmin(errors)])
    sxx, syx = _moments(coefficients, targets, weights)
    sun = None if suns is None else sun_moments(coefficients, weights, suns, sxx)
    return LinearEstimator(sxx, syx, shrinkage, noise, sun)
