//! Criterion bench of the H∞ norm (level set and bisection), of a 2000-point σ sweep, and
//! of the Hamiltonian eigenvalue problem: the symplectic URV + periodic QR solve against
//! faer's unstructured eigenvalues of the same `2n × 2n` matrix.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use faer::Mat;
use smartbeam::freq::sigma_max;
use smartbeam::hinf::{hinf_norm, NormMethod, NormOptions};
use smartbeam::urv::UrvEigenvalues;

/// Seeded lightly damped modal model (ζ from 1e-4 to 0.5) behind a mild similarity, 4×4.
fn modal(n: usize, seed: u64) -> [Mat<f64>; 4] {
    let mut state = seed;
    let mut uniform = move || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut a = Mat::<f64>::zeros(n, n);
    let mut i = 0;
    while i < n {
        let w = 10f64.powf(4.0 * uniform() - 1.0);
        if i + 1 < n {
            let zeta = 1e-4 * 5000f64.powf(uniform());
            let (re, im) = (-zeta * w, w * (1.0 - zeta * zeta).sqrt());
            a[(i, i)] = re;
            a[(i + 1, i + 1)] = re;
            a[(i, i + 1)] = im;
            a[(i + 1, i)] = -im;
            i += 2;
        } else {
            a[(i, i)] = -w;
            i += 1;
        }
    }
    // Similarity by a unit lower bidiagonal T (T⁻¹ by forward substitution).
    let s = 0.3;
    let at = Mat::<f64>::from_fn(n, n, |r, c| a[(r, c)] + if c + 1 < n { s * a[(r, c + 1)] } else { 0.0 });
    let mut ta = at.clone();
    for r in 1..n {
        for c in 0..n {
            ta[(r, c)] -= s * ta[(r - 1, c)];
        }
    }
    let b = Mat::<f64>::from_fn(n, 4, |_, _| uniform() - 0.5);
    let c = Mat::<f64>::from_fn(4, n, |_, _| uniform() - 0.5);
    [ta, b, c, Mat::zeros(4, 4)]
}

fn bench_norm(cr: &mut Criterion) {
    let mut group = cr.benchmark_group("hinf_norm");
    group.sample_size(20);
    for n in [10usize, 36, 72] {
        let [a, b, c, d] = modal(n, 42);
        for (name, method) in [("levelset", NormMethod::LevelSet), ("bisection", NormMethod::Bisection)] {
            let opts = NormOptions { method, ..Default::default() };
            group.bench_with_input(BenchmarkId::new(name, n), &n, |bench, _| {
                bench.iter(|| hinf_norm(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &opts).expect("valid model"))
            });
        }
    }
    group.finish();
}

fn bench_sweep(cr: &mut Criterion) {
    let [a, b, c, d] = modal(72, 7);
    let omega: Vec<f64> = (0..2000).map(|k| 10f64.powf(-2.0 + 6.0 * k as f64 / 1999.0)).collect();
    cr.bench_function("sigma_max/2000 points n=72", |bench| {
        bench.iter(|| sigma_max(a.as_ref(), b.as_ref(), c.as_ref(), d.as_ref(), &omega).expect("valid model"))
    });
}

fn bench_hamiltonian(cr: &mut Criterion) {
    let mut group = cr.benchmark_group("hamiltonian_eigenvalues");
    group.sample_size(20);
    for n in [36usize, 72, 150] {
        // H(γ) of a modal model: [[A, BBᵀ/γ], [−CᵀC/γ, −Aᵀ]] at γ = 1.
        let [a, b, c, _] = modal(n, 11);
        let (g, q) = (&b * b.transpose(), -(c.transpose() * &c));
        let h = Mat::<f64>::from_fn(2 * n, 2 * n, |i, j| match (i < n, j < n) {
            (true, true) => a[(i, j)],
            (true, false) => g[(i, j - n)],
            (false, true) => q[(i - n, j)],
            (false, false) => -a[(j - n, i - n)],
        });
        let mut urv = UrvEigenvalues::new(n);
        group.bench_with_input(BenchmarkId::new("urv_periodic_qr", n), &n, |bench, _| {
            bench.iter(|| urv.compute(a.as_ref(), g.as_ref(), q.as_ref()).expect("converges"))
        });
        group.bench_with_input(BenchmarkId::new("faer_eigenvalues_2n", n), &n, |bench, _| {
            bench.iter(|| h.eigenvalues().expect("converges"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_norm, bench_sweep, bench_hamiltonian);
criterion_main!(benches);
