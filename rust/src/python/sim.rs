//! Bindings of [`crate::sim`].

use crate::error::Error;
use crate::sim::{self, Load, LoopSpec, Method, NoiseModel, OutputSpec, Samples, Simulator, StepForm, Xoshiro256};
use faer::Mat;
use numpy::ndarray::Axis;
use numpy::{IntoPyArray, PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3};
use pyo3::prelude::*;

use super::batch::{copy, workers};
use super::convert::{samples_to_pyarray as rows, to_mat, to_pyarray as from_mat};

fn method(name: &str) -> Result<Method, Error> {
    match name {
        "zoh" => Ok(Method::Zoh),
        "rk4" => Ok(Method::Rk4),
        other => Err(Error::input("method", format!("must be 'zoh' or 'rk4', got {other:?}"))),
    }
}

fn step_form(name: &str) -> Result<StepForm, Error> {
    match name {
        "auto" => Ok(StepForm::Auto),
        "dense" => Ok(StepForm::Dense),
        other => Err(Error::input("step_form", format!("must be 'auto' or 'dense', got {other:?}"))),
    }
}

/// The load's sample times and row-major forces (`forces` columns), checked against each other.
fn load_samples(
    load_t: &PyReadonlyArray1<'_, f64>,
    load_forces: &PyReadonlyArray2<'_, f64>,
) -> Result<(Vec<f64>, Vec<f64>, usize), Error> {
    let forces = load_forces.as_array();
    let load_t = load_t.as_array().to_vec();
    if forces.nrows() != load_t.len() {
        return Err(Error::input("load", format!("{} force rows for {} sample times", forces.nrows(), load_t.len())));
    }
    Ok((load_t, forces.iter().copied().collect(), forces.ncols()))
}

type Kept<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
);

/// A discretised closed loop that runs in chunks, carrying its state (and noise stream).
///
/// Every argument is checked (and RK4 stability verified) in the constructor, before
/// any work; ``step_form="auto"`` runs each subsystem in modal coordinates when its basis
/// is well conditioned (``forms`` tells which), ``"dense"`` forces the dense maps.
/// ``run(max_steps)`` advances at most that many steps with the GIL released
/// and returns the number done; the kept samples accumulate in buffers reserved up
/// front, and ``finish()`` adds the final sample and hands them over (without a copy) as
/// ``(steps, displacement, rotation, voltage, measured, state)``.
#[pyclass(module = "smartbeam_rs._core")]
pub struct ClosedLoop {
    inner: Simulator,
    samples: Samples,
}

#[pymethods]
impl ClosedLoop {
    #[new]
    #[pyo3(signature = (*, a, b, g, c, ak, bk, ck, dk, v_max, dt, method, noise, load_t, load_forces,
        displacement_map, rotation_map, voltage, measured, state, decimate, n_steps, x0=None, step_form="auto"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        a: PyReadonlyArray2<'_, f64>,
        b: PyReadonlyArray2<'_, f64>,
        g: PyReadonlyArray2<'_, f64>,
        c: PyReadonlyArray2<'_, f64>,
        ak: PyReadonlyArray2<'_, f64>,
        bk: PyReadonlyArray2<'_, f64>,
        ck: PyReadonlyArray2<'_, f64>,
        dk: PyReadonlyArray2<'_, f64>,
        v_max: PyReadonlyArray1<'_, f64>,
        dt: f64,
        method: &str,
        noise: Option<(f64, f64, u64)>,
        load_t: PyReadonlyArray1<'_, f64>,
        load_forces: PyReadonlyArray2<'_, f64>,
        displacement_map: PyReadonlyArray2<'_, f64>,
        rotation_map: PyReadonlyArray2<'_, f64>,
        voltage: bool,
        measured: bool,
        state: bool,
        decimate: usize,
        n_steps: u64,
        x0: Option<PyReadonlyArray1<'_, f64>>,
        step_form: &str,
    ) -> PyResult<Self> {
        let method = self::method(method)?;
        let form = self::step_form(step_form)?;
        let mats = [&a, &b, &g, &c, &ak, &bk, &ck, &dk, &displacement_map, &rotation_map].map(to_mat);
        let v_max = v_max.as_array().to_vec();
        let x0 = x0.map(|v| v.as_array().to_vec());
        let (load_t, forces, q) = load_samples(&load_t, &load_forces)?;
        let noise = noise.map(|(relative, absolute, seed)| NoiseModel { relative, absolute, seed });
        let inner = py.detach(|| {
            let [a, b, g, c, ak, bk, ck, dk, dmap, rmap] = mats.each_ref().map(|m| m.as_ref());
            let spec = LoopSpec::new([a, b, g, c, ak, bk, ck, dk], &v_max, noise, dt, method, form);
            let outputs = OutputSpec { displacement_map: dmap, rotation_map: rmap, voltage, measured, state, decimate };
            let load = Load::new(load_t, forces, q)?;
            Simulator::new(&spec, load, &outputs, n_steps, x0.as_deref(), None)
        })?;
        let samples = inner.samples()?;
        Ok(ClosedLoop { inner, samples })
    }

    /// Total number of steps.
    #[getter]
    fn n_steps(&self) -> u64 {
        self.inner.n_steps()
    }

    /// Steps done so far.
    #[getter]
    fn steps_done(&self) -> u64 {
        self.inner.steps_done()
    }

    /// The coordinates of the plant and of the controller: ``"modal"`` or ``"dense"``.
    #[getter]
    fn forms(&self) -> (&'static str, &'static str) {
        let (plant, controller) = self.inner.forms();
        (plant.name(), controller.name())
    }

    /// Samples kept by the whole run.
    #[getter]
    fn n_samples(&self) -> u64 {
        self.inner.n_samples()
    }

    /// Advance at most ``max_steps`` steps; the number done.
    fn run(&mut self, py: Python<'_>, max_steps: u64) -> PyResult<u64> {
        let (inner, samples) = (&mut self.inner, &mut self.samples);
        Ok(py.detach(|| inner.run(max_steps, samples))?)
    }

    /// Add the final sample (at ``n_steps``, when on the decimation grid) and return
    /// every kept sample.
    fn finish<'py>(&mut self, py: Python<'py>) -> PyResult<Kept<'py>> {
        self.inner.finish(&mut self.samples)?;
        let out = std::mem::take(&mut self.samples);
        let (wd, wr, wv, wy, ws) = self.inner.widths();
        let c = out.count;
        Ok((
            rows(py, c, wd, out.displacement)?,
            rows(py, c, wr, out.rotation)?,
            rows(py, c, wv, out.voltage)?,
            rows(py, c, wy, out.measured)?,
            rows(py, c, ws, out.state)?,
        ))
    }
}

/// ``e^A`` by balanced scaling and squaring with the [13/13] Padé approximant.
#[pyfunction]
pub fn expm<'py>(py: Python<'py>, a: PyReadonlyArray2<'py, f64>) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let a = to_mat(&a);
    let e = py.detach(|| sim::expm(a.as_ref()))?;
    Ok(from_mat(py, &e))
}

/// One-step maps ``(Phi, Gamma)`` of ``x' = A x + B w`` with ``w`` held over ``dt``.
#[pyfunction]
#[pyo3(signature = (a, b, dt, method="zoh"))]
#[allow(clippy::type_complexity)]
pub fn discretize<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    b: PyReadonlyArray2<'py, f64>,
    dt: f64,
    method: &str,
) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>)> {
    let exact = self::method(method)? == Method::Zoh;
    let (a, b) = (to_mat(&a), to_mat(&b));
    if a.nrows() != a.ncols() || b.nrows() != a.nrows() {
        return Err(Error::input(
            "b",
            format!(
                "A is {}×{}, B is {}×{}: need A square and B with A's rows",
                a.nrows(),
                a.ncols(),
                b.nrows(),
                b.ncols()
            ),
        )
        .into());
    }
    crate::error::ensure_positive("dt", dt)?;
    let (phi, gamma) = py.detach(|| sim::discretize(a.as_ref(), b.as_ref(), dt, exact))?;
    Ok((from_mat(py, &phi), from_mat(py, &gamma)))
}

/// The first ``count`` uniform draws in ``[-1, 1)`` of the noise stream of ``seed``.
#[pyfunction]
pub fn noise_stream<'py>(py: Python<'py>, seed: u64, count: usize) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let mut draws: Vec<f64> = Vec::new();
    if draws.try_reserve_exact(count).is_err() {
        let bytes = count as f64 * 8.0;
        return Err(
            Error::input("count", format!("{count} draws need {bytes:.3e} bytes, more than can be allocated")).into()
        );
    }
    let mut rng = Xoshiro256::from_seed(seed);
    py.detach(|| draws.extend((0..count).map(|_| rng.uniform_pm1())));
    Ok(draws.into_pyarray(py))
}

/// A whole run of a loop in one call (GIL released), every kept sample's
/// ``(displacement, rotation, voltage, measured, state)``. With `sampled = (ratio, delay, adc,
/// dac_bits)` it is the sampled-data loop of [`crate::sim::sampled`]: a discrete controller
/// every `ratio` steps of `dt`, `delay` controller samples late, optional converters
/// (`adc = (bits, ranges)`, `dac_bits` over `v_max`). Without, it is the joint loop of
/// [`crate::sim::joint`]: plant and continuous controller in each step's exact map.
#[pyfunction]
#[pyo3(signature = (*, a, b, g, c, ak, bk, ck, dk, v_max, dt, noise, load_t, load_forces, displacement_map,
    rotation_map, state, decimate, n_steps, sampled=None, x0=None))]
#[allow(clippy::too_many_arguments)]
pub fn whole_loop<'py>(
    py: Python<'py>,
    a: PyReadonlyArray2<'py, f64>,
    b: PyReadonlyArray2<'py, f64>,
    g: PyReadonlyArray2<'py, f64>,
    c: PyReadonlyArray2<'py, f64>,
    ak: PyReadonlyArray2<'py, f64>,
    bk: PyReadonlyArray2<'py, f64>,
    ck: PyReadonlyArray2<'py, f64>,
    dk: PyReadonlyArray2<'py, f64>,
    v_max: PyReadonlyArray1<'py, f64>,
    dt: f64,
    noise: Option<(f64, f64, u64)>,
    load_t: PyReadonlyArray1<'py, f64>,
    load_forces: PyReadonlyArray2<'py, f64>,
    displacement_map: PyReadonlyArray2<'py, f64>,
    rotation_map: PyReadonlyArray2<'py, f64>,
    state: bool,
    decimate: usize,
    n_steps: u64,
    sampled: Option<SampledArguments<'py>>,
    x0: Option<PyReadonlyArray1<'py, f64>>,
) -> PyResult<Kept<'py>> {
    let sampled = sampled.map(|(ratio, delay, adc, dac_bits)| {
        let adc = adc.map(|(bits, range)| sim::Converter { bits, range: range.as_array().to_vec() });
        (ratio, delay, adc, dac_bits)
    });
    let mats = [&a, &b, &g, &c, &ak, &bk, &ck, &dk, &displacement_map, &rotation_map].map(to_mat);
    let v_max = v_max.as_array().to_vec();
    let x0 = x0.map(|v| v.as_array().to_vec());
    let (load_t, forces, q) = load_samples(&load_t, &load_forces)?;
    let noise = noise.map(|(relative, absolute, seed)| NoiseModel { relative, absolute, seed });
    let (n, m, p, k) = (mats[0].nrows(), mats[1].ncols(), mats[3].nrows(), mats[4].nrows());
    let out = py.detach(|| {
        let [a, b, g, c, ak, bk, ck, dk, dmap, rmap] = mats.each_ref().map(|m| m.as_ref());
        let base = LoopSpec::new([a, b, g, c, ak, bk, ck, dk], &v_max, noise, dt, Method::Zoh, StepForm::Dense);
        let outputs =
            OutputSpec { displacement_map: dmap, rotation_map: rmap, voltage: true, measured: true, state, decimate };
        let load = Load::new(load_t, forces, q)?;
        match sampled {
            Some((ratio, delay, adc, dac_bits)) => {
                let spec = sim::SampledSpec { base, ratio, delay, adc, dac_bits };
                sim::simulate_sampled(&spec, &load, &outputs, n_steps, x0.as_deref())
            }
            None => sim::simulate_joint(&base, &load, &outputs, n_steps, x0.as_deref()),
        }
    })?;
    let count = out.count;
    let (wd, wr) = (mats[8].nrows(), mats[9].nrows());
    Ok((
        rows(py, count, wd, out.displacement)?,
        rows(py, count, wr, out.rotation)?,
        rows(py, count, m, out.voltage)?,
        rows(py, count, p, out.measured)?,
        rows(py, count, if state { n + k } else { 0 }, out.state)?,
    ))
}

/// [`whole_loop`]'s `sampled`: `(ratio, delay, adc = (bits, ranges), dac_bits)`.
type SampledArguments<'py> = (u64, usize, Option<(u32, PyReadonlyArray1<'py, f64>)>, Option<u32>);

/// Per-loop metrics of [`simulate_batch`]: `(count, sum_squares, peak, peak_voltage,
/// open_sum_squares, open_peak, errors)`.
type BatchMetrics<'py> = (
    usize,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Vec<Option<String>>,
);

/// The loops of `N` stacked plants with one controller, running metrics only (see
/// [`crate::sim::batch`]), on `threads` workers with the GIL released. Rows of a loop whose
/// run failed are NaN and its error is in `errors`.
#[pyfunction]
#[pyo3(signature = (*, a, b, g, c, metric_map, ak, bk, ck, dk, v_max, dt, method, noise, load_t, load_forces,
    n_steps, open_loop, step_form="auto", threads=None))]
#[allow(clippy::too_many_arguments)]
pub fn simulate_batch<'py>(
    py: Python<'py>,
    a: PyReadonlyArray3<'py, f64>,
    b: PyReadonlyArray3<'py, f64>,
    g: PyReadonlyArray3<'py, f64>,
    c: PyReadonlyArray3<'py, f64>,
    metric_map: PyReadonlyArray3<'py, f64>,
    ak: PyReadonlyArray2<'py, f64>,
    bk: PyReadonlyArray2<'py, f64>,
    ck: PyReadonlyArray2<'py, f64>,
    dk: PyReadonlyArray2<'py, f64>,
    v_max: PyReadonlyArray1<'py, f64>,
    dt: f64,
    method: &str,
    noise: Option<(f64, f64, u64)>,
    load_t: PyReadonlyArray1<'py, f64>,
    load_forces: PyReadonlyArray2<'py, f64>,
    n_steps: u64,
    open_loop: bool,
    step_form: &str,
    threads: Option<usize>,
) -> PyResult<BatchMetrics<'py>> {
    let method = self::method(method)?;
    let form = self::step_form(step_form)?;
    let threads = workers(threads)?;
    let stacks = [a.as_array(), b.as_array(), g.as_array(), c.as_array(), metric_map.as_array()];
    let count = stacks[0].len_of(Axis(0));
    for (name, stack) in ["b", "g", "c", "metric_map"].iter().zip(&stacks[1..]) {
        if stack.len_of(Axis(0)) != count {
            return Err(Error::input(
                name,
                format!("must stack as many loops as a ({count}), got {}", stack.len_of(Axis(0))),
            )
            .into());
        }
    }
    let controller = [&ak, &bk, &ck, &dk].map(to_mat);
    let v_max = v_max.as_array().to_vec();
    let (load_t, forces, q) = load_samples(&load_t, &load_forces)?;
    let noise = noise.map(|(relative, absolute, seed)| NoiseModel { relative, absolute, seed });
    let (metric_rows, m) = (stacks[4].shape()[1], stacks[1].shape()[2]);
    let outcomes = py.detach(|| -> Result<Vec<_>, Error> {
        let mut owned: Vec<[Mat<f64>; 5]> = Vec::new();
        if owned.try_reserve_exact(count).is_err() {
            return Err(Error::input("a", format!("{count} loops are more than can be allocated")));
        }
        owned.extend((0..count).map(|j| stacks.each_ref().map(|s| copy(s, j))));
        let plants: Vec<sim::BatchPlant<'_>> = owned
            .iter()
            .map(|[a, b, g, c, map]| sim::BatchPlant {
                plant: [a.as_ref(), b.as_ref(), g.as_ref(), c.as_ref()],
                metric_map: map.as_ref(),
            })
            .collect();
        let empty = Mat::<f64>::zeros(0, 0);
        let [ak, bk, ck, dk] = controller.each_ref().map(|m| m.as_ref());
        let template = LoopSpec::new(
            [empty.as_ref(), empty.as_ref(), empty.as_ref(), empty.as_ref(), ak, bk, ck, dk],
            &v_max,
            noise,
            dt,
            method,
            form,
        );
        let load = Load::new(load_t, forces, q)?;
        sim::simulate_batch(&template, &plants, &load, n_steps, open_loop, threads)
    })?;
    let mut columns = [(); 5].map(|_| Vec::new());
    let widths = [metric_rows, metric_rows, m, metric_rows, metric_rows];
    for (column, width) in columns.iter_mut().zip(widths) {
        if column.try_reserve_exact(count * width).is_err() {
            return Err(
                Error::input("a", format!("the metrics of {count} loops are more than can be allocated")).into()
            );
        }
    }
    let mut errors = Vec::with_capacity(count);
    let mut samples = 0;
    for outcome in outcomes {
        let values: [Option<&Vec<f64>>; 5] = match &outcome {
            Ok(o) => {
                samples = o.count;
                let open = o.open.as_ref();
                [
                    Some(&o.closed.sum_squares),
                    Some(&o.closed.peak),
                    Some(&o.closed.peak_voltage),
                    open.map(|r| &r.sum_squares),
                    open.map(|r| &r.peak),
                ]
            }
            Err(_) => [None; 5],
        };
        for ((column, width), value) in columns.iter_mut().zip(widths).zip(values) {
            match value {
                Some(v) => column.extend_from_slice(v),
                None => column.extend(std::iter::repeat_n(f64::NAN, width)),
            }
        }
        errors.push(outcome.err().map(|e| e.to_string()));
    }
    let [sum_squares, peak, peak_voltage, open_sum_squares, open_peak] = columns;
    Ok((
        samples,
        rows(py, count, metric_rows, sum_squares)?,
        rows(py, count, metric_rows, peak)?,
        rows(py, count, m, peak_voltage)?,
        rows(py, count, metric_rows, open_sum_squares)?,
        rows(py, count, metric_rows, open_peak)?,
        errors,
    ))
}
