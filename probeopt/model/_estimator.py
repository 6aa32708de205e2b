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

    @property
    def k(self) -> int:
        return self.second_moment.shape[0]

    def _normal(self, seen: Bool[Array, " k"]) -> Float[Array, "k k"]:
        """Σ_OO + σ² diag Σ_OO on the seen block, the identity on the unseen one."""
        m = seen.astype(self.second_moment.dtype)
        diag = jnp.diagonal(self.second_moment)
        sxx = self.second_moment * m[:, None] * m[None, :]
        # A relative floor keeps a cell that no sample lit (Σ_ii = 0) invertible.
        floor = 1e-12 * jnp.maximum(jnp.max(diag), jnp.finfo(diag.dtype).tiny)
        return sxx + jnp.diag(m * (self.noise**2 * diag + floor) + (1.0 - m))

    def inverse(self, seen: Bool[Array, " k"]) -> Float[Array, "k k"]:
        """P, the inverse of the normal matrix of `seen` (symmetric): what `regression`,
        `readings` and `held_out_apply` solve with, computed once for all three."""
        return spd_solve(self._normal(seen), jnp.eye(self.k, dtype=self.second_moment.dtype))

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

    def held_out_apply(
        self,
        seen: Bool[Array, " k"],
        cell: Int[Array, " r"],
        c: Float[Array, "r k"],
        inverse: Float[Array, "k k"] | None = None,
    ) -> Float[Array, "r k"]:
        """`matrix(seen & (cells ≠ cell_r)) @ c_r` for every row r (`_held_out_solve`)."""
        z, m = self._held_out_solve(seen, cell, c, inverse)
        a = z @ self.cross_moment.T  # A_i c = Σ_yc (m_i ⊙ N_i⁻¹ c)
        return a - self.shrinkage * m * (a - m * c)

    def readings(
        self, seen: Bool[Array, " k"], inverse: Float[Array, "k k"] | None = None
    ) -> Float[Array, "k k"]:
        """Row i: the weights (k,) of the linear estimate of c_i from the other seen
        coefficients, the row of Σ_cc's regression with i held out (zero at i and at unseen
        cells): `reading(i, seen)` for every i (`_held_out_solve`)."""
        return self._held_out_solve(seen, jnp.arange(self.k), self.second_moment, inverse)[0]

    def reading(self, cell: int | Array, seen: Bool[Array, " k"]) -> Float[Array, " k"]:
        """The weights (k,) of the linear estimate of c_cell from the other seen coefficients
        (a row of `readings`), by one solve."""
        seen = seen & (jnp.arange(self.k) != cell)
        m = seen.astype(self.second_moment.dtype)
        target = self.second_moment[cell] * m
        return spd_solve(self._normal(seen), target[:, None])[:, 0]

    def describe(self) -> dict:
        return {"noise": self.noise, "shrinkage": float(self.shrinkage), "k": self.k}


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


def _moments(c, y, w):
    w = w / jnp.maximum(jnp.sum(w), jnp.finfo(w.dtype).tiny)
    return (c * w[:, None]).T @ c, (y * w[:, None]).T @ c


def fit_estimator(
    coefficients: Float[Array, "e k"],
    targets: Float[Array, "e k"],
    weights: Float[Array, " e"],
    *,
    metric: Float[Array, "k k"] | None = None,
    noise: float = READING_NOISE,
    folds: int = SHRINKAGE_FOLDS,
) -> LinearEstimator:
    """Fit a `LinearEstimator` on samples: their piecewise-constant `coefficients` (with the
    reading noise σ = `noise` applied in the moments), the `targets` y and the sample
    `weights` (0 drops a sample, e.g. padding). λ minimises the cross-validated error
    Σ_e w_e (ŷ_e − y_e)ᵀ G (ŷ_e − y_e) over `SHRINKAGE_GRID`, G = `metric` (default I),
    with the samples dealt to `folds` folds in turn. Differentiable in the moments (λ is a
    choice: no gradient)."""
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
    return LinearEstimator(sxx, syx, shrinkage, noise)
