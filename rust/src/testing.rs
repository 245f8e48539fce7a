//! Seeded test inputs shared by the unit tests of several modules (test builds only).

use faer::linalg::solvers::Solve;
use faer::{c64, Mat};

/// SplitMix64: a tiny seeded generator for test inputs.
pub(crate) struct Rng(pub u64);

impl Rng {
    pub(crate) fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    pub(crate) fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.uniform().max(1e-300), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }

    pub(crate) fn mat(&mut self, r: usize, c: usize) -> Mat<f64> {
        Mat::from_fn(r, c, |_, _| self.normal())
    }

    /// The blocks `[F, G, Q]` of a random Hamiltonian `[F G; Q −Fᵀ]` of order `2n`
    /// (`G`, `Q` symmetric).
    pub(crate) fn hamiltonian_blocks(&mut self, n: usize) -> [Mat<f64>; 3] {
        let f = self.mat(n, n);
        let (g0, q0) = (self.mat(n, n), self.mat(n, n));
        [f, &g0 + g0.transpose(), &q0 + q0.transpose()]
    }
}

/// `T M T⁻¹` for a random `T` whose diagonal is `spread` times its off-diagonal scale
/// (condition number ≈ `spread` and up): `M` hidden in an ill-conditioned basis.
pub(crate) fn in_random_basis(rng: &mut Rng, m: Mat<f64>, spread: f64) -> Mat<f64> {
    let n = m.nrows();
    let t = Mat::from_fn(n, n, |i, j| rng.normal() * if i == j { spread } else { 1.0 });
    t.partial_piv_lu().solve_transpose((&t * m).transpose()).transpose().to_owned()
}

/// A random stable model in modal form (complex pairs with damping down to `zeta_min`),
/// hidden by a random similarity.
pub(crate) fn random_stable(rng: &mut Rng, n: usize, m: usize, p: usize, zeta_min: f64) -> [Mat<f64>; 4] {
    let mut modal = Mat::<f64>::zeros(n, n);
    let mut i = 0;
    while i < n {
        let w = 10f64.powf(3.0 * rng.uniform() - 1.0);
        if i + 1 < n && rng.uniform() < 0.8 {
            let zeta = zeta_min * (0.5f64 / zeta_min).powf(rng.uniform());
            let (re, im) = (-zeta * w, w * (1.0 - zeta * zeta).sqrt());
            modal[(i, i)] = re;
            modal[(i + 1, i + 1)] = re;
            modal[(i, i + 1)] = im;
            modal[(i + 1, i)] = -im;
            i += 2;
        } else {
            modal[(i, i)] = -w;
            i += 1;
        }
    }
    let t = Mat::<f64>::from_fn(n, n, |r, c| if r == c { 1.0 } else { 0.0 })
        + rng.mat(n, n) * faer::Scale(0.3 / (n as f64).sqrt());
    let lu = t.partial_piv_lu();
    let a = lu.solve(&modal * &t);
    [a, rng.mat(n, m), rng.mat(p, n), rng.mat(p, m)]
}

/// `G(jω)` by a dense complex LU solve of `(jωI − A) X = B`.
pub(crate) fn dense_response(a: &Mat<f64>, b: &Mat<f64>, c: &Mat<f64>, d: &Mat<f64>, w: f64) -> Mat<c64> {
    dense_response_at(a, b, c, d, c64::new(0.0, w))
}

/// `C (sI − A)⁻¹ B + D` at a complex point `s` by a dense complex LU.
pub(crate) fn dense_response_at(a: &Mat<f64>, b: &Mat<f64>, c: &Mat<f64>, d: &Mat<f64>, s: c64) -> Mat<c64> {
    let n = a.nrows();
    let z = Mat::<c64>::from_fn(n, n, |i, j| if i == j { s - a[(i, i)] } else { c64::new(-a[(i, j)], 0.0) });
    let bc = Mat::<c64>::from_fn(n, b.ncols(), |i, j| c64::new(b[(i, j)], 0.0));
    let x = z.partial_piv_lu().solve(&bc);
    Mat::<c64>::from_fn(c.nrows(), b.ncols(), |i, j| {
        let mut s = c64::new(d[(i, j)], 0.0);
        for k in 0..n {
            s += x[(k, j)] * c[(i, k)];
        }
        s
    })
}
