//! # Multi-model fixed-order objective (HIFOO 2.0's form)
//!
//! One controller `K` (the packed vector `x` of [`crate::fixed_order`]) for a family of
//! generalized plants `P_1 … P_m` with the same control and measurement channels:
//!
//! ```text
//!   phase 1:  f(x) = max_j f_j^stab(x) = max_j max(α(A_cl,j), α(A_K)),
//!   phase 2:  f(x) = max_j f_j^hinf(x) = max_j max(‖F_l(P_j, K)‖∞, ε‖K‖∞)   (+∞ if any loop is unstable),
//! ```
//!
//! with `f_j` the single-plant objectives of [`crate::fixed_order::evaluate`]. The maximum of
//! locally Lipschitz functions is locally Lipschitz; where one plant `j*` is the only active
//! one, `∇f = ∇f_{j*}`, and at ties (the lowest index is taken) the gradient returned is one
//! element of the Clarke subdifferential, which is all BFGS and gradient sampling need.
//!
//! The `m` evaluations (or `m × p` for a batch of `p` points) are independent: they run on
//! scoped threads that take the next index from a shared counter, and every result is stored
//! at its index, so the answer does not depend on the number of threads.

use crate::error::{Error, Result};
use crate::fixed_order::{
    evaluate, hinf_peaks, ControllerMatrices, Evaluation, FixedOrderPlant, HinfOptions, Peak, Phase,
};
use faer::MatRef;
use std::cmp::Ordering;
use std::sync::atomic::{AtomicUsize, Ordering as AtomicOrdering};

/// Plants sharing one controller: the same number of control inputs and measurements.
#[derive(Debug, Clone)]
pub struct PlantFamily {
    plants: Vec<FixedOrderPlant>,
}

impl PlantFamily {
    /// Checks that the family is not empty and that every plant has the first one's `nu`, `ny`.
    pub fn new(plants: Vec<FixedOrderPlant>) -> Result<Self> {
        let first = plants.first().ok_or_else(|| Error::input("plants", "the family is empty"))?;
        let (nu, ny) = (first.nu(), first.ny());
        if let Some((j, p)) = plants.iter().enumerate().find(|(_, p)| (p.nu(), p.ny()) != (nu, ny)) {
            return Err(Error::input(
                "plants",
                format!(
                    "plants[{j}] has {} inputs and {} measurements, plants[0] has {nu} and {ny}; \
                     one controller needs the same channels on every plant",
                    p.nu(),
                    p.ny()
                ),
            ));
        }
        Ok(Self { plants })
    }

    /// The plants, in order.
    pub fn plants(&self) -> &[FixedOrderPlant] {
        &self.plants
    }
    /// Number of plants `m`.
    pub fn len(&self) -> usize {
        self.plants.len()
    }
    /// Always false (a family has at least one plant).
    pub fn is_empty(&self) -> bool {
        self.plants.is_empty()
    }
    /// Number of control inputs.
    pub fn nu(&self) -> usize {
        self.plants[0].nu()
    }
    /// Number of measurements.
    pub fn ny(&self) -> usize {
        self.plants[0].ny()
    }
    /// Number of optimisation variables of an order-`order` controller.
    pub fn n_variables(&self, order: usize) -> usize {
        self.plants[0].n_variables(order)
    }
}

/// The family objective at one point.
#[derive(Debug, Clone)]
pub struct FamilyEvaluation {
    /// `max_j f_j(x)`.
    pub value: f64,
    /// `∇f_{j*}(x)` of the active plant `j*`.
    pub gradient: Vec<f64>,
    /// The active plant `j*` (the lowest index among ties).
    pub active: usize,
    /// `f_j(x)` of every plant.
    pub values: Vec<f64>,
    /// Peak frequency of every plant's H∞ norm (`NAN` in phase 1 or where unstable).
    pub peak_frequencies: Vec<f64>,
}

impl FamilyEvaluation {
    fn reduce(evaluations: Vec<Evaluation>) -> Result<Self> {
        let mut active = 0;
        for (j, e) in evaluations.iter().enumerate() {
            if e.value.total_cmp(&evaluations[active].value) == Ordering::Greater {
                active = j;
            }
        }
        let values: Vec<f64> = evaluations.iter().map(|e| e.value).collect();
        let peak_frequencies = evaluations.iter().map(|e| e.peak_frequency).collect();
        let mut evaluations = evaluations;
        let best = evaluations.swap_remove(active);
        if best.value.is_nan() {
            return Err(Error::Numerical(format!("multi-model objective: plant {active} gave NaN")));
        }
        Ok(Self { value: best.value, gradient: best.gradient, active, values, peak_frequencies })
    }
}

/// `f(0), …, f(count − 1)` on up to `threads` scoped threads (0: all available cores), in order.
///
/// The first error by index is returned; a panicking worker becomes a numerical error.
pub fn parallel_map<T: Send>(count: usize, threads: usize, f: impl Fn(usize) -> Result<T> + Sync) -> Result<Vec<T>> {
    let available = std::thread::available_parallelism().map_or(1, |n| n.get());
    let workers = if threads == 0 { available } else { threads }.clamp(1, count.max(1));
    if workers == 1 {
        return (0..count).map(f).collect();
    }
    let next = AtomicUsize::new(0);
    let chunks: Vec<Vec<(usize, Result<T>)>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..workers)
            .map(|_| {
                scope.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let i = next.fetch_add(1, AtomicOrdering::Relaxed);
                        if i >= count {
                            break done;
                        }
                        done.push((i, f(i)));
                    }
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().map_err(|_| Error::Numerical("multi-model objective: a worker thread panicked".into())))
            .collect::<Result<Vec<_>>>()
    })?;
    let mut slots: Vec<Option<Result<T>>> = (0..count).map(|_| None).collect();
    for (i, r) in chunks.into_iter().flatten() {
        slots[i] = Some(r);
    }
    slots
        .into_iter()
        .map(|s| s.unwrap_or_else(|| Err(Error::Numerical("multi-model objective: a result is missing".into()))))
        .collect()
}

fn plant_options(opts: &HinfOptions, warm: &[f64], j: usize) -> HinfOptions {
    let warm_frequency = warm.get(j).copied().filter(|w| w.is_finite() && *w >= 0.0);
    HinfOptions { warm_frequency, ..opts.clone() }
}

fn check_warm(family: &PlantFamily, warm: &[f64]) -> Result<()> {
    if warm.is_empty() || warm.len() == family.len() {
        Ok(())
    } else {
        Err(Error::input("warm_frequencies", format!("expected one per plant ({}), got {}", family.len(), warm.len())))
    }
}

/// The family objective of `phase` at `x`; `warm[j]` is plant `j`'s last peak frequency (empty,
/// `NAN` or `INFINITY`: none). `opts.warm_frequency` is ignored.
pub fn evaluate_family(
    family: &PlantFamily,
    order: usize,
    x: &[f64],
    phase: Phase,
    opts: &HinfOptions,
    warm: &[f64],
    threads: usize,
) -> Result<FamilyEvaluation> {
    check_warm(family, warm)?;
    let plants = family.plants();
    let evaluations =
        parallel_map(plants.len(), threads, |j| evaluate(&plants[j], order, x, phase, &plant_options(opts, warm, j)))?;
    FamilyEvaluation::reduce(evaluations)
}

/// [`evaluate_family`] at every row of `xs`, the `rows × m` evaluations spread over the threads.
pub fn evaluate_family_batch(
    family: &PlantFamily,
    order: usize,
    xs: MatRef<'_, f64>,
    phase: Phase,
    opts: &HinfOptions,
    warm: &[f64],
    threads: usize,
) -> Result<Vec<FamilyEvaluation>> {
    check_warm(family, warm)?;
    let plants = family.plants();
    let m = plants.len();
    let points: Vec<Vec<f64>> = (0..xs.nrows()).map(|i| (0..xs.ncols()).map(|j| xs[(i, j)]).collect()).collect();
    let mut evaluations = parallel_map(points.len() * m, threads, |k| {
        let (i, j) = (k / m, k % m);
        evaluate(&plants[j], order, &points[i], phase, &plant_options(opts, warm, j))
    })?
    .into_iter();
    (0..points.len()).map(|_| FamilyEvaluation::reduce(evaluations.by_ref().take(m).collect())).collect()
}

/// The phase-2 pieces ([`hinf_peaks`]) of the plants `plants[i]` from the start frequencies
/// `starts[i]` at `x`: the pieces of one plant are polished together, the plants on parallel
/// threads; the result is in the order of the requests.
pub fn family_peaks(
    family: &PlantFamily,
    order: usize,
    x: &[f64],
    plants: &[usize],
    starts: &[f64],
    gain_tol: f64,
    threads: usize,
) -> Result<Vec<Peak>> {
    if plants.len() != starts.len() {
        return Err(Error::input(
            "frequencies",
            format!("expected one per plant index ({}), got {}", plants.len(), starts.len()),
        ));
    }
    if let Some(&j) = plants.iter().find(|&&j| j >= family.len()) {
        return Err(Error::input("plants", format!("index {j} is out of range for {} plants", family.len())));
    }
    let k = ControllerMatrices::from_vector(order, family.nu(), family.ny(), x)?;
    let mut used: Vec<usize> = plants.to_vec();
    used.sort_unstable();
    used.dedup();
    let per_plant = parallel_map(used.len(), threads, |u| {
        let j = used[u];
        let own: Vec<f64> = plants.iter().zip(starts).filter(|(&p, _)| p == j).map(|(_, &w)| w).collect();
        hinf_peaks(&family.plants()[j], &k, &own, gain_tol)
    })?;
    let mut queues: Vec<std::vec::IntoIter<Peak>> = per_plant.into_iter().map(Vec::into_iter).collect();
    plants
        .iter()
        .map(|j| {
            let u = used.binary_search(j).map_err(|_| Error::Numerical("family_peaks: a plant is missing".into()))?;
            queues[u].next().ok_or_else(|| Error::Numerical("family_peaks: a piece is missing".into()))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixed_order::spectral_abscissa;
    use crate::testing::Rng;
    use faer::Mat;

    fn stable_plant(rng: &mut Rng, n: usize, nu: usize, ny: usize) -> FixedOrderPlant {
        let mut a = rng.mat(n, n);
        let shift = spectral_abscissa(a.as_ref()).unwrap().value + 1.0;
        for i in 0..n {
            a[(i, i)] -= shift;
        }
        FixedOrderPlant::new(
            a.as_ref(),
            rng.mat(n, 2).as_ref(),
            rng.mat(n, nu).as_ref(),
            rng.mat(2, n).as_ref(),
            rng.mat(ny, n).as_ref(),
            rng.mat(2, 2).as_ref(),
            rng.mat(2, nu).as_ref(),
            rng.mat(ny, 2).as_ref(),
            Mat::<f64>::zeros(ny, nu).as_ref(),
        )
        .unwrap()
    }

    fn family(seed: u64, m: usize) -> PlantFamily {
        let mut rng = Rng(seed);
        PlantFamily::new((0..m).map(|j| stable_plant(&mut rng, 3 + j % 3, 2, 2)).collect()).unwrap()
    }

    #[test]
    fn value_is_the_maximum_and_gradient_that_of_the_active_plant() {
        let fam = family(1, 5);
        let order = 1;
        let mut rng = Rng(2);
        let mut x: Vec<f64> = (0..fam.n_variables(order)).map(|_| 0.05 * rng.normal()).collect();
        x[0] = -2.0;
        for phase in [Phase::Stabilize, Phase::Hinf] {
            let opts = HinfOptions::default();
            let e = evaluate_family(&fam, order, &x, phase, &opts, &[], 0).unwrap();
            let singles: Vec<Evaluation> =
                fam.plants().iter().map(|p| evaluate(p, order, &x, phase, &opts).unwrap()).collect();
            let max = singles.iter().map(|s| s.value).fold(f64::NEG_INFINITY, f64::max);
            assert_eq!(e.value, max);
            assert_eq!(e.values, singles.iter().map(|s| s.value).collect::<Vec<_>>());
            assert_eq!(e.gradient, singles[e.active].gradient);
            assert!(e.value.is_finite());
        }
    }

    #[test]
    fn threads_do_not_change_the_answer() {
        let fam = family(3, 7);
        let order = 2;
        let mut rng = Rng(4);
        let xs =
            Mat::from_fn(5, fam.n_variables(order), |_, j| if j == 0 || j == 3 { -2.0 } else { 0.05 * rng.normal() });
        let warm = vec![f64::NAN; fam.len()];
        let opts = HinfOptions::default();
        let one = evaluate_family_batch(&fam, order, xs.as_ref(), Phase::Hinf, &opts, &warm, 1).unwrap();
        let three = evaluate_family_batch(&fam, order, xs.as_ref(), Phase::Hinf, &opts, &warm, 3).unwrap();
        for (i, (a, b)) in one.iter().zip(&three).enumerate() {
            assert_eq!(a.value.to_bits(), b.value.to_bits());
            assert_eq!(a.gradient, b.gradient);
            let x: Vec<f64> = (0..xs.ncols()).map(|j| xs[(i, j)]).collect();
            let single = evaluate_family(&fam, order, &x, Phase::Hinf, &opts, &warm, 2).unwrap();
            assert_eq!(single.value.to_bits(), a.value.to_bits());
        }
    }

    #[test]
    fn bad_families_are_refused_by_name() {
        assert!(PlantFamily::new(Vec::new()).unwrap_err().to_string().starts_with("plants: "));
        let mut rng = Rng(5);
        let err = PlantFamily::new(vec![stable_plant(&mut rng, 3, 2, 2), stable_plant(&mut rng, 3, 2, 1)]).unwrap_err();
        assert!(err.to_string().starts_with("plants: plants[1] has 2 inputs and 1 measurements"), "{err}");
        let fam = family(6, 3);
        let x = vec![0.0; fam.n_variables(0)];
        let err = evaluate_family(&fam, 0, &x, Phase::Hinf, &HinfOptions::default(), &[1.0], 0).unwrap_err();
        assert!(err.to_string().starts_with("warm_frequencies"));
    }

    /// Pieces come back in the order asked, each that of its own plant, and the piece followed
    /// from a plant's peak frequency is that plant's norm.
    #[test]
    fn family_peaks_follow_each_plants_peaks_in_request_order() {
        let fam = family(7, 4);
        let order = 1;
        let mut rng = Rng(8);
        let mut x: Vec<f64> = (0..fam.n_variables(order)).map(|_| 0.05 * rng.normal()).collect();
        x[0] = -2.0;
        let opts = HinfOptions::default();
        let e = evaluate_family(&fam, order, &x, Phase::Hinf, &opts, &[], 0).unwrap();
        let plants = [3, 0, 2, 0, 1];
        let starts: Vec<f64> = plants.iter().map(|&j| e.peak_frequencies[j]).collect();
        let peaks = family_peaks(&fam, order, &x, &plants, &starts, 1e-12, 3).unwrap();
        let k = ControllerMatrices::from_vector(order, fam.nu(), fam.ny(), &x).unwrap();
        for ((&j, &w), peak) in plants.iter().zip(&starts).zip(&peaks) {
            assert!((peak.value - e.values[j]).abs() <= 1e-9 * e.values[j], "plant {j}: {peak:?} vs {}", e.values[j]);
            let single = &hinf_peaks(&fam.plants()[j], &k, &[w], 1e-12).unwrap()[0];
            assert_eq!(single.value.to_bits(), peak.value.to_bits());
            assert_eq!(single.gradient, peak.gradient);
        }
        let err = family_peaks(&fam, order, &x, &[0, 4], &[1.0, 1.0], 1e-12, 0).unwrap_err();
        assert!(err.to_string().starts_with("plants: index 4"), "{err}");
        let err = family_peaks(&fam, order, &x, &[0], &[1.0, 2.0], 1e-12, 0).unwrap_err();
        assert!(err.to_string().starts_with("frequencies"), "{err}");
    }

    #[test]
    fn parallel_map_keeps_order_and_reports_the_first_error() {
        let squares = parallel_map(100, 4, |i| Ok(i * i)).unwrap();
        assert_eq!(squares, (0..100).map(|i| i * i).collect::<Vec<_>>());
        let err = parallel_map(50, 3, |i| if i % 10 == 7 { Err(Error::Numerical(format!("{i}"))) } else { Ok(i) })
            .unwrap_err();
        assert_eq!(err, Error::Numerical("7".into()));
        assert!(parallel_map(0, 2, Ok).unwrap().is_empty());
    }
}
