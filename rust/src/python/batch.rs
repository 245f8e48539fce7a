//! Batch bindings: one kernel over many independent models, across threads, the GIL released.
//!
//! For `N` models stacked along the first axis — `A (N, n, n)`, `B (N, n, m)`, `C (N, p, n)`,
//! `D (N, p, m)` — [`hinf_norm_batch`] returns `‖C_k (sI − A_k)⁻¹ B_k + D_k‖∞`, its peak
//! frequency and the spectral abscissa of `A_k` its stability test computed for every `k`
//! (exactly [`crate::hinf::hinf_norm`] on each), and
//! [`spectral_abscissa_batch`] `α(A_k) = max Re λ(A_k)` (the eigenvalues of the balanced
//! Hessenberg form, as the norm's stability test computes them). The models are split into
//! contiguous runs, one per thread (`std::thread::scope`); a model whose kernel fails gets its
//! error message in the returned list (`None` elsewhere) and NaN values, so one bad sample never
//! costs the others, and nothing panics across the boundary (a worker that panicked reports it
//! for each of its models).

use crate::balance::balance;
use crate::eig::hessenberg_eigenvalues;
use crate::error::{Error, Result};
use crate::freq::HessenbergSystem;
use crate::hinf::{hinf_norm as norm_kernel, NormMethod, NormOptions};
use faer::{Mat, MatRef};
use numpy::ndarray::{ArrayView3, Axis};
use numpy::{IntoPyArray, PyArray1, PyReadonlyArray3};
use pyo3::prelude::*;

/// Per-model results: `N` values, or an error message where the kernel failed.
type Outcomes<const N: usize> = Vec<std::result::Result<[f64; N], String>>;

/// `(values, peak_frequencies, abscissae, errors)`: the H∞ norm of each of `N` stacked
/// models, where σ_max peaks, and `max Re λ(A_k)` ([`crate::hinf::NormResult::abscissa`]).
///
/// `errors[k]` is `None`, or the message of model `k`'s failure (its values are then NaN).
/// `threads` defaults to the available parallelism.
#[pyfunction]
#[pyo3(signature = (a, b, c, d, *, tol=1e-10, warm_frequency=None, threads=None))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
pub fn hinf_norm_batch<'py>(
    py: Python<'py>,
    a: PyReadonlyArray3<'py, f64>,
    b: PyReadonlyArray3<'py, f64>,
    c: PyReadonlyArray3<'py, f64>,
    d: PyReadonlyArray3<'py, f64>,
    tol: f64,
    warm_frequency: Option<f64>,
    threads: Option<usize>,
) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>, Vec<Option<String>>)> {
    let (a, b, c, d) = (a.as_array(), b.as_array(), c.as_array(), d.as_array());
    let count = a.len_of(Axis(0));
    for (name, array) in [("b", &b), ("c", &c), ("d", &d)] {
        if array.len_of(Axis(0)) != count {
            return Err(Error::input(
                name,
                format!("must stack as many models as a ({count}), got {}", array.len_of(Axis(0))),
            )
            .into());
        }
    }
    let opts = NormOptions { tol, method: NormMethod::LevelSet, warm_frequency, ..NormOptions::default() };
    let workers = workers(threads)?;
    let outcomes = py.detach(|| {
        run(count, workers, |k| {
            let (ak, bk, ck, dk) = (copy(&a, k), copy(&b, k), copy(&c, k), copy(&d, k));
            let r = norm_kernel(ak.as_ref(), bk.as_ref(), ck.as_ref(), dk.as_ref(), &opts)?;
            Ok([r.value, r.peak_frequency, r.abscissa])
        })
    });
    let ([values, peaks, abscissae], errors) = split(outcomes);
    Ok((values.into_pyarray(py), peaks.into_pyarray(py), abscissae.into_pyarray(py), errors))
}

/// `(values, errors)`: the spectral abscissa `max Re λ(A_k)` of each of `N` stacked matrices.
#[pyfunction]
#[pyo3(signature = (a, *, threads=None))]
#[allow(clippy::type_complexity)]
pub fn spectral_abscissa_batch<'py>(
    py: Python<'py>,
    a: PyReadonlyArray3<'py, f64>,
    threads: Option<usize>,
) -> PyResult<(Bound<'py, PyArray1<f64>>, Vec<Option<String>>)> {
    let a = a.as_array();
    let workers = workers(threads)?;
    let outcomes = py.detach(|| run(a.len_of(Axis(0)), workers, |k| Ok([abscissa(copy(&a, k).as_ref())?])));
    let ([values], errors) = split(outcomes);
    Ok((values.into_pyarray(py), errors))
}

/// The worker count of `threads` (default: the available parallelism).
pub(super) fn workers(threads: Option<usize>) -> Result<usize> {
    match threads {
        Some(0) => Err(Error::input("threads", "must be at least 1")),
        Some(t) => Ok(t),
        None => Ok(std::thread::available_parallelism().map_or(1, |n| n.get())),
    }
}

/// Model `k` of a stack, as a faer matrix.
pub(super) fn copy(stack: &ArrayView3<'_, f64>, k: usize) -> Mat<f64> {
    let view = stack.index_axis(Axis(0), k);
    Mat::from_fn(view.nrows(), view.ncols(), |i, j| view[[i, j]])
}

/// `max Re λ(A)` (`−∞` for an empty matrix), from the balanced Hessenberg form.
fn abscissa(a: MatRef<'_, f64>) -> Result<f64> {
    let n = a.nrows();
    if a.ncols() != n {
        return Err(Error::input("a", format!("must be square, got ({n}, {})", a.ncols())));
    }
    if n == 0 {
        return Ok(f64::NEG_INFINITY);
    }
    if (0..n).any(|j| (0..n).any(|i| !a[(i, j)].is_finite())) {
        return Err(Error::input("a", "contains NaN or infinite entries"));
    }
    let (none_b, none_c) = (Mat::<f64>::zeros(n, 0), Mat::<f64>::zeros(0, n));
    let bal = balance(a, none_b.as_ref(), none_c.as_ref());
    let sys = HessenbergSystem::from_balanced(bal.a, bal.b, bal.c, Mat::zeros(0, 0));
    let (mut re, mut im) = (vec![0.0; n], vec![0.0; n]);
    hessenberg_eigenvalues(sys.h.as_ref(), &mut re, &mut im)?;
    Ok(re.into_iter().fold(f64::NEG_INFINITY, f64::max))
}

/// `kernel(k)` for `k < count`, in contiguous runs on `workers` threads.
fn run<const N: usize, F>(count: usize, workers: usize, kernel: F) -> Outcomes<N>
where
    F: Fn(usize) -> Result<[f64; N]> + Sync,
{
    let workers = workers.clamp(1, count.max(1));
    let per = count.div_ceil(workers);
    let kernel = &kernel;
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..workers)
            .map(|w| {
                let range = (w * per).min(count)..((w + 1) * per).min(count);
                let len = range.len();
                let handle = scope
                    .spawn(move || -> Outcomes<N> { range.map(|k| kernel(k).map_err(|e| e.to_string())).collect() });
                (handle, len)
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|(handle, len)| {
                handle.join().unwrap_or_else(|_| vec![Err("the worker thread panicked".to_string()); len])
            })
            .collect()
    })
}

/// The outcomes' `N` values as `N` columns (NaN where a kernel failed) and the errors.
fn split<const N: usize>(outcomes: Outcomes<N>) -> ([Vec<f64>; N], Vec<Option<String>>) {
    let mut columns: [Vec<f64>; N] = std::array::from_fn(|_| Vec::with_capacity(outcomes.len()));
    let mut errors = Vec::with_capacity(outcomes.len());
    for outcome in outcomes {
        let (values, error) = match outcome {
            Ok(values) => (values, None),
            Err(message) => ([f64::NAN; N], Some(message)),
        };
        for (column, value) in columns.iter_mut().zip(values) {
            column.push(value);
        }
        errors.push(error);
    }
    (columns, errors)
}
