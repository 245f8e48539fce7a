//! Unit tests of the closed-loop simulator on seeded random and analytic loops.

use super::*;
use crate::error::Error;
use faer::Mat;

struct Rand(Xoshiro256);

impl Rand {
    fn mat(&mut self, rows: usize, cols: usize, scale: f64) -> Mat<f64> {
        Mat::from_fn(rows, cols, |_, _| scale * self.0.uniform_pm1())
    }
}

/// A random, well-scaled plant and controller with a stable closed loop.
struct Case {
    a: Mat<f64>,
    b: Mat<f64>,
    g: Mat<f64>,
    c: Mat<f64>,
    ak: Mat<f64>,
    bk: Mat<f64>,
    ck: Mat<f64>,
    dk: Mat<f64>,
}

impl Case {
    fn new(seed: u64, n: usize, m: usize, q: usize, p: usize, k: usize) -> Self {
        let mut r = Rand(Xoshiro256::from_seed(seed));
        let shift = |a: Mat<f64>, s: f64| &a - s * Mat::<f64>::identity(a.nrows(), a.nrows());
        Case {
            a: shift(r.mat(n, n, 1.0), 2.5),
            b: r.mat(n, m, 1.0),
            g: r.mat(n, q, 1.0),
            c: r.mat(p, n, 1.0),
            ak: shift(r.mat(k, k, 1.0), 3.0),
            bk: r.mat(k, p, 0.3),
            ck: r.mat(m, k, 0.3),
            dk: r.mat(m, p, 0.1),
        }
    }

    /// The plant alone (an order-0 controller with `D_K = 0`).
    fn uncontrolled(a: Mat<f64>, b: Mat<f64>, g: Mat<f64>, c: Mat<f64>) -> Self {
        let (m, p) = (b.ncols(), c.nrows());
        Case { a, b, g, c, ak: Mat::zeros(0, 0), bk: Mat::zeros(0, p), ck: Mat::zeros(m, 0), dk: Mat::zeros(m, p) }
    }

    fn spec<'a>(&'a self, v_max: &'a [f64], dt: f64, method: Method, noise: Option<NoiseModel>) -> LoopSpec<'a> {
        LoopSpec {
            a: self.a.as_ref(),
            b: self.b.as_ref(),
            g: self.g.as_ref(),
            c: self.c.as_ref(),
            ak: self.ak.as_ref(),
            bk: self.bk.as_ref(),
            ck: self.ck.as_ref(),
            dk: self.dk.as_ref(),
            v_max,
            noise,
            dt,
            method,
            form: StepForm::Auto,
        }
    }
}

fn no_maps(n: usize) -> Mat<f64> {
    Mat::zeros(0, n)
}

fn keep_all(maps: &Mat<f64>) -> OutputSpec<'_> {
    OutputSpec {
        displacement_map: maps.as_ref(),
        rotation_map: maps.as_ref(),
        voltage: true,
        measured: true,
        state: true,
        decimate: 1,
    }
}

/// A load with a fresh random sample every `every` steps of length `dt`, covering `steps` steps.
fn random_load(seed: u64, q: usize, steps: usize, every: usize, dt: f64) -> Load {
    let mut r = Rand(Xoshiro256::from_seed(seed));
    let nt = steps / every + 1;
    let t: Vec<f64> = (0..nt).map(|j| (j * every) as f64 * dt).collect();
    let f = r.mat(nt, q, 1.0);
    let forces = (0..nt).flat_map(|i| (0..q).map(move |j| (i, j))).map(|(i, j)| f[(i, j)]).collect();
    Load::new(t, forces, q).unwrap()
}

fn row(v: &[f64], width: usize, i: usize) -> &[f64] {
    &v[i * width..(i + 1) * width]
}

/// The step order of the module docs with plain faer products (independent of the padded kernel).
#[allow(clippy::too_many_arguments)]
fn naive(
    case: &Case,
    load: &Load,
    v_max: &[f64],
    dt: f64,
    steps: usize,
    exact: bool,
) -> (Vec<Mat<f64>>, Vec<Mat<f64>>) {
    let (n, m, q, k) = (case.a.nrows(), case.b.ncols(), case.g.ncols(), case.ak.nrows());
    let bg = Mat::from_fn(n, m + q, |i, j| if j < m { case.b[(i, j)] } else { case.g[(i, j - m)] });
    let (phi, gamma) = discretize(case.a.as_ref(), bg.as_ref(), dt, exact).unwrap();
    let (phik, gammak) = discretize(case.ak.as_ref(), case.bk.as_ref(), dt, exact).unwrap();
    let mut x = Mat::<f64>::zeros(n, 1);
    let mut xk = Mat::<f64>::zeros(k, 1);
    let (mut xs, mut us) = (vec![], vec![]);
    for step in 0..=steps {
        let y = &case.c * &x;
        let mut u = &case.ck * &xk + &case.dk * &y;
        for j in 0..m {
            u[(j, 0)] = u[(j, 0)].clamp(-v_max[j], v_max[j]);
        }
        xs.push(x.clone());
        us.push(u.clone());
        let t = step as f64 * dt;
        let j = load.t.iter().rposition(|&tj| tj <= t + 1e-6 * dt).unwrap();
        let d = Mat::from_fn(q, 1, |i, _| load.forces[j * q + i]);
        let w = Mat::from_fn(m + q, 1, |i, _| if i < m { u[(i, 0)] } else { d[(i - m, 0)] });
        x = &phi * &x + &gamma * &w;
        xk = &phik * &xk + &gammak * &y;
    }
    (xs, us)
}

#[test]
fn scalar_step_response_is_exact_under_zoh() {
    // ẋ = −a x + b d, d = 1: x(t) = (b/a)(1 − e^{−at}) at every sample, whatever dt.
    let (a, b) = (3.0, 2.0);
    let am = Mat::from_fn(1, 1, |_, _| -a);
    let bm = Mat::<f64>::zeros(1, 1);
    let gm = Mat::from_fn(1, 1, |_, _| b);
    let cm = Mat::from_fn(1, 1, |_, _| 1.0);
    let case = Case::uncontrolled(am, bm, gm, cm);
    let spec = case.spec(&[f64::INFINITY], 0.37, Method::Zoh, None);
    let maps = no_maps(1);
    let load = Load::new(vec![0.0, 100.0], vec![1.0, 1.0], 1).unwrap();
    let out = simulate(&spec, load, &keep_all(&maps), 20, None).unwrap();
    assert_eq!(out.count, 21);
    for (i, y) in out.measured.iter().enumerate() {
        let exact = b / a * (1.0 - (-a * 0.37 * i as f64).exp());
        assert!((y - exact).abs() < 1e-15, "{i}: {y} vs {exact}");
    }
}

#[test]
fn kernel_matches_plain_products_with_saturation_and_coarse_load() {
    let (n, m, q, p, k) = (13, 3, 5, 4, 9);
    let case = Case::new(1, n, m, q, p, k);
    let (dt, steps) = (0.01, 400);
    let load = random_load(2, q, steps, 7, dt);
    let v_max = [0.02, 0.03, f64::INFINITY];
    for (method, exact) in [(Method::Zoh, true), (Method::Rk4, false)] {
        let spec = case.spec(&v_max, dt, method, None);
        let maps = no_maps(n);
        let out = simulate(&spec, load.clone(), &keep_all(&maps), steps as u64, None).unwrap();
        let (xs, us) = naive(&case, &load, &v_max, dt, steps, exact);
        let mut saturated = 0;
        for i in 0..=steps {
            let state = row(&out.state, n + k, i);
            let scale = 1.0 + (0..n).map(|r| xs[i][(r, 0)].abs()).fold(0.0, f64::max);
            for r in 0..n {
                assert!((state[r] - xs[i][(r, 0)]).abs() < 1e-12 * scale, "{method:?} step {i}");
            }
            let u = row(&out.voltage, m, i);
            for j in 0..m {
                assert!(u[j].abs() <= v_max[j], "limit {j} exceeded at step {i}");
                assert!((u[j] - us[i][(j, 0)]).abs() < 1e-12);
                saturated += usize::from(u[j].abs() == v_max[j]);
            }
        }
        assert!(saturated > 50, "the test must exercise the limits ({saturated})");
    }
}

#[test]
fn chunked_runs_equal_one_run_bit_for_bit() {
    let (n, m, q, p, k) = (6, 2, 3, 2, 4);
    let case = Case::new(4, n, m, q, p, k);
    let noise = Some(NoiseModel { relative: 0.01, absolute: 1e-3, seed: 9 });
    let spec = case.spec(&[0.1, 0.1], 0.02, Method::Zoh, noise);
    let load = random_load(5, q, 1000, 3, 0.02);
    let maps = Mat::from_fn(2, n, |i, j| f64::from(u8::from(i == j)));
    let outputs = OutputSpec { decimate: 3, ..keep_all(&maps) };
    let whole = simulate(&spec, load.clone(), &outputs, 1000, None).unwrap();
    let mut sim = Simulator::new(&spec, load, &outputs, 1000, None, None).unwrap();
    let mut parts = Samples::default();
    for chunk in [1, 7, 300, 5000] {
        sim.run(chunk, &mut parts).unwrap();
    }
    sim.finish(&mut parts).unwrap();
    assert_eq!(whole, parts);
    assert_eq!(whole.count as u64, sim.n_samples());
    assert!(sim.finish(&mut parts).is_err());
}

#[test]
fn noise_is_the_documented_uniform_law_from_the_seed() {
    let (n, m, q, p, k) = (5, 2, 2, 3, 0);
    let case = Case::new(6, n, m, q, p, k);
    let (rel, abs) = (0.05, 0.01);
    let spec = case.spec(&[1.0, 1.0], 0.05, Method::Zoh, Some(NoiseModel { relative: rel, absolute: abs, seed: 42 }));
    let load = random_load(7, q, 50, 1, 0.05);
    let maps = no_maps(n);
    let out = simulate(&spec, load, &keep_all(&maps), 50, None).unwrap();
    let mut rng = Xoshiro256::from_seed(42);
    for i in 0..out.count {
        let x = row(&out.state, n, i);
        for r in 0..p {
            let clean: f64 = (0..n).map(|j| case.c[(r, j)] * x[j]).sum();
            let expected = clean + (rel * clean.abs() + abs) * rng.uniform_pm1();
            assert!((out.measured[i * p + r] - expected).abs() < 1e-14, "sample {i}, output {r}");
        }
    }
}

#[test]
fn rk4_converges_to_zoh_at_fourth_order() {
    let (n, m, q, p, k) = (8, 2, 2, 2, 4);
    let case = Case::new(8, n, m, q, p, k);
    let inf = [f64::INFINITY; 2];
    let mut errors = vec![];
    for h in [0.04f64, 0.02, 0.01] {
        let steps = (2.0 / h).round() as u64;
        let load = Load::new(vec![0.0, 10.0], vec![1.0, -0.5, 1.0, -0.5], q).unwrap();
        let maps = no_maps(n);
        let run =
            |method| simulate(&case.spec(&inf, h, method, None), load.clone(), &keep_all(&maps), steps, None).unwrap();
        let (zoh, rk4) = (run(Method::Zoh), run(Method::Rk4));
        let err = zoh.state.iter().zip(&rk4.state).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        errors.push(err);
    }
    for w in errors.windows(2) {
        let order = (w[0] / w[1]).log2();
        assert!((3.7..4.4).contains(&order), "observed order {order} ({errors:?})");
    }
}

#[test]
fn rk4_beyond_its_stability_limit_is_refused() {
    // A lightly damped 1000 rad/s oscillator: RK4 needs ω·dt below about 2.8.
    let am = Mat::from_fn(2, 2, |i, j| match (i, j) {
        (0, 1) => 1.0,
        (1, 0) => -1e6,
        (1, 1) => -2.0,
        _ => 0.0,
    });
    let bm = Mat::<f64>::zeros(2, 1);
    let gm = Mat::from_fn(2, 1, |i, _| f64::from(u8::from(i == 1)));
    let cm = Mat::from_fn(1, 2, |_, j| f64::from(u8::from(j == 0)));
    let case = Case::uncontrolled(am, bm, gm, cm);
    let maps = no_maps(2);
    let load = Load::new(vec![0.0, 1.0], vec![0.0, 0.0], 1).unwrap();
    let try_dt = |dt: f64, method| {
        Simulator::new(&case.spec(&[1.0], dt, method, None), load.clone(), &keep_all(&maps), 10, None, None).map(|_| ())
    };
    assert!(try_dt(2.5e-3, Method::Rk4).is_ok());
    let err = try_dt(3.0e-3, Method::Rk4).unwrap_err();
    assert!(matches!(err, Error::InvalidInput { argument: "dt", .. }), "{err}");
    assert!(err.to_string().contains("RK4 is unstable"));
    assert!(try_dt(3.0e-3, Method::Zoh).is_ok());
}

#[test]
fn bad_arguments_are_rejected_before_any_work() {
    let (n, m, q, p, k) = (4, 1, 2, 1, 2);
    let case = Case::new(10, n, m, q, p, k);
    let maps = no_maps(n);
    let load = random_load(11, q, 10, 1, 0.1);
    let argument = |r: Result<Simulator>| match r {
        Err(Error::InvalidInput { argument, .. }) => argument,
        other => panic!("expected an input error, got {other:?}"),
    };
    let ok = case.spec(&[1.0], 0.1, Method::Zoh, None);
    assert!(Simulator::new(&ok, load.clone(), &keep_all(&maps), 10, None, None).is_ok());
    let bad_dt = case.spec(&[1.0], 0.0, Method::Zoh, None);
    assert_eq!(argument(Simulator::new(&bad_dt, load.clone(), &keep_all(&maps), 10, None, None)), "dt");
    let bad_limit = case.spec(&[-1.0], 0.1, Method::Zoh, None);
    assert_eq!(argument(Simulator::new(&bad_limit, load.clone(), &keep_all(&maps), 10, None, None)), "v_max");
    assert_eq!(argument(Simulator::new(&ok, load.clone(), &keep_all(&maps), 12, None, None)), "load");
    let bk = Mat::<f64>::zeros(k, p + 1);
    let mismatched = LoopSpec { bk: bk.as_ref(), ..ok };
    assert_eq!(argument(Simulator::new(&mismatched, load.clone(), &keep_all(&maps), 10, None, None)), "B_K");
    assert_eq!(argument(Simulator::new(&ok, load.clone(), &keep_all(&maps), 10, Some(&[0.0; 3]), None)), "x0");
    let zero_dec = OutputSpec { decimate: 0, ..keep_all(&maps) };
    assert_eq!(argument(Simulator::new(&ok, load.clone(), &zero_dec, 10, None, None)), "decimate");
    assert!(matches!(
        Load::new(vec![0.0, f64::NAN], vec![0.0; 4], 2),
        Err(Error::InvalidInput { argument: "load", .. })
    ));
    assert!(matches!(Load::new(vec![0.0, 0.0], vec![0.0; 4], 2), Err(Error::InvalidInput { argument: "load", .. })));
    assert!(matches!(Load::new(vec![0.0, 1.0], vec![0.0; 3], 2), Err(Error::InvalidInput { argument: "load", .. })));
}

#[test]
fn a_diverging_loop_is_reported() {
    let am = Mat::from_fn(1, 1, |_, _| 800.0);
    let (bm, gm, cm) = (Mat::<f64>::zeros(1, 1), Mat::from_fn(1, 1, |_, _| 1.0), Mat::from_fn(1, 1, |_, _| 1.0));
    let case = Case::uncontrolled(am, bm, gm, cm);
    let spec = case.spec(&[1.0], 0.1, Method::Zoh, None);
    let maps = no_maps(1);
    let load = Load::new(vec![0.0, 10.0], vec![1.0, 1.0], 1).unwrap();
    let err = simulate(&spec, load, &keep_all(&maps), 100, None).unwrap_err();
    assert!(matches!(err, Error::Numerical(_)), "{err}");
}

/// Largest difference of two sample sets relative to the largest entry of `b`.
fn relative_difference(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |s, v| s.max(v.abs()));
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max) / scale
}

#[test]
fn modal_and_dense_runs_agree_with_saturation_noise_and_odd_orders() {
    // Odd orders exercise the idle slot of an unpaired real eigenvalue.
    let (n, m, q, p, k) = (11, 3, 4, 2, 7);
    let case = Case::new(12, n, m, q, p, k);
    let (dt, steps) = (0.01, 600);
    let load = random_load(13, q, steps, 5, dt);
    let v_max = [0.01, 0.008, f64::INFINITY];
    let noise = Some(NoiseModel { relative: 0.01, absolute: 1e-3, seed: 3 });
    let maps = Mat::from_fn(3, n, |i, j| f64::from(u8::from(j == 3 * i)));
    let x0: Vec<f64> = (0..n).map(|i| 0.1 * i as f64 - 0.4).collect();
    for method in [Method::Zoh, Method::Rk4] {
        let run = |form| {
            let spec = LoopSpec { form, ..case.spec(&v_max, dt, method, noise) };
            let mut sim = Simulator::new(&spec, load.clone(), &keep_all(&maps), steps as u64, Some(&x0), None).unwrap();
            let mut out = sim.samples().unwrap();
            sim.run(steps as u64, &mut out).unwrap();
            let end = sim.state();
            sim.finish(&mut out).unwrap();
            (sim.forms(), out, end)
        };
        let (modal_forms, modal, modal_end) = run(StepForm::Auto);
        let (dense_forms, dense, dense_end) = run(StepForm::Dense);
        assert_eq!(modal_forms, (Form::Modal, Form::Modal), "{method:?}");
        assert_eq!(dense_forms, (Form::Dense, Form::Dense));
        assert_eq!(modal.state.len(), dense.state.len());
        let saturated = dense.voltage.iter().zip(v_max.iter().cycle()).filter(|(u, v)| u.abs() == **v).count();
        assert!(saturated > 50, "the run must exercise the limits ({saturated})");
        for (a, b) in [
            (&modal.state, &dense.state),
            (&modal.voltage, &dense.voltage),
            (&modal.measured, &dense.measured),
            (&modal.displacement, &dense.displacement),
            (&modal.rotation, &dense.rotation),
            (&modal_end.0, &dense_end.0),
            (&modal_end.1, &dense_end.1),
        ] {
            assert!(relative_difference(a, b) < 1e-11, "{method:?}: {}", relative_difference(a, b));
        }
    }
}

#[test]
fn a_defective_controller_keeps_the_dense_step() {
    // A_K = −3 I + N (one 5×5 Jordan block): no eigenvector basis, so the dense map.
    let (n, m, q, p, k) = (6, 2, 2, 2, 5);
    let mut case = Case::new(14, n, m, q, p, k);
    case.ak = Mat::from_fn(k, k, |i, j| {
        if i == j {
            -3.0
        } else if j == i + 1 {
            1.0
        } else {
            0.0
        }
    });
    let (dt, steps) = (0.02, 300);
    let load = random_load(15, q, steps, 3, dt);
    let v_max = [0.05, 0.05];
    let spec = case.spec(&v_max, dt, Method::Zoh, None);
    let maps = no_maps(n);
    let sim = Simulator::new(&spec, load.clone(), &keep_all(&maps), steps as u64, None, None).unwrap();
    assert_eq!(sim.forms(), (Form::Modal, Form::Dense));
    let out = simulate(&spec, load.clone(), &keep_all(&maps), steps as u64, None).unwrap();
    let (xs, us) = naive(&case, &load, &v_max, dt, steps, true);
    let flat = |v: &[Mat<f64>]| v.iter().flat_map(|x| (0..x.nrows()).map(move |i| x[(i, 0)])).collect::<Vec<_>>();
    let states: Vec<f64> = (0..=steps).flat_map(|i| row(&out.state, n + k, i)[..n].to_vec()).collect();
    assert!(relative_difference(&states, &flat(&xs)) < 1e-12);
    assert!(relative_difference(&out.voltage, &flat(&us)) < 1e-12);
}

#[test]
fn modal_form_reproduces_the_map_and_rejects_a_jordan_block() {
    let case = Case::new(16, 9, 2, 1, 1, 1);
    let (phi, gamma) = discretize(case.a.as_ref(), case.b.as_ref(), 0.05, true).unwrap();
    let modal = Modal::new(phi.as_ref(), gamma.as_ref()).expect("a random map is diagonalisable");
    assert!(modal.condition >= 1.0 && modal.condition < modal::MAX_CONDITION);
    // One step from a random z in both coordinates: V (Λ z + Γ̃ w) = Φ V z + Γ w.
    let mut r = Rand(Xoshiro256::from_seed(17));
    let (z, w) = (r.mat(modal.len(), 1, 1.0), r.mat(2, 1, 1.0));
    let zs: Vec<f64> = (0..modal.len()).map(|i| z[(i, 0)]).collect();
    let x = &modal.to_state * &z;
    let mut next = vec![0.0; modal.len()];
    modal.step(crate::simd::Scalar, &zs, &[w[(0, 0)], w[(1, 0)]], &vec![0.0; modal.len()], &mut next);
    let back = &modal.to_state * Mat::from_fn(modal.len(), 1, |i, _| next[i]);
    let expected = &phi * &x + &gamma * &w;
    let err = (0..9).map(|i| (back[(i, 0)] - expected[(i, 0)]).abs()).fold(0.0, f64::max);
    assert!(err < 1e-13, "{err}");
    let jordan = Mat::from_fn(4, 4, |i, j| {
        if i == j {
            0.5
        } else if j == i + 1 {
            1.0
        } else {
            0.0
        }
    });
    assert!(Modal::new(jordan.as_ref(), Mat::<f64>::zeros(4, 1).as_ref()).is_none());
}

#[test]
fn fused_and_general_steps_agree_to_rounding() {
    // (n, m, q, p, k, node rows (displacement, rotation), decimate): the paper's shape
    // (whole groups of four), then groups split between displacements and rotations, more
    // than four sensors and actuators, odd orders and decimation.
    for (seed, (n, m, q, p, k, (rd, rr), decimate)) in [
        (6, 4, 8, 4, 12, (4, 4), 1),
        (11, 3, 4, 5, 7, (3, 2), 3),
        (9, 6, 2, 2, 10, (5, 6), 1),
        (4, 1, 1, 1, 3, (0, 1), 2),
    ]
    .into_iter()
    .enumerate()
    {
        let seed = seed as u64;
        let case = Case::new(40 + seed, n, m, q, p, k);
        let (dt, steps) = (0.01, 700);
        let load = random_load(50 + seed, q, steps, 7, dt);
        let v_max: Vec<f64> = (0..m).map(|j| if j == 1 { f64::INFINITY } else { 0.004 }).collect();
        let noise = Some(NoiseModel { relative: 0.01, absolute: 1e-3, seed: 8 + seed });
        let maps = Case::new(60 + seed, n, 1, 1, rd + rr, 1).c;
        let (dmap, rmap) = (maps.as_ref().subrows(0, rd), maps.as_ref().subrows(rd, rr));
        let outputs = OutputSpec {
            displacement_map: dmap,
            rotation_map: rmap,
            voltage: true,
            measured: true,
            state: false,
            decimate,
        };
        let x0: Vec<f64> = (0..n).map(|i| 0.1 * i as f64 - 0.3).collect();
        let spec = case.spec(&v_max, dt, Method::Zoh, noise);
        let run = |fused: bool| {
            let sim = Simulator::new(&spec, load.clone(), &outputs, steps as u64, Some(&x0), None).unwrap();
            let mut sim = if fused { sim } else { sim.without_fused_step() };
            assert_eq!(sim.forms(), (Form::Modal, Form::Modal));
            assert_eq!(sim.fused.is_some(), fused);
            let mut out = sim.samples().unwrap();
            for chunk in [1, 5, 64, 10_000] {
                sim.run(chunk, &mut out).unwrap();
            }
            let end = sim.state();
            sim.finish(&mut out).unwrap();
            (out, end)
        };
        let ((fast, fast_end), (general, general_end)) = (run(true), run(false));
        assert_eq!(fast.count, general.count);
        let saturated = general.voltage.iter().filter(|u| u.abs() == 0.004).count();
        assert!(saturated > 20, "case {seed}: the run must exercise the limits ({saturated})");
        for (name, a, b) in [
            ("voltage", &fast.voltage, &general.voltage),
            ("measured", &fast.measured, &general.measured),
            ("displacement", &fast.displacement, &general.displacement),
            ("rotation", &fast.rotation, &general.rotation),
            ("x", &fast_end.0, &general_end.0),
            ("x_K", &fast_end.1, &general_end.1),
        ] {
            assert_eq!(a.len(), b.len(), "case {seed}: {name}");
            let diff = if b.is_empty() { 0.0 } else { relative_difference(a, b) };
            assert!(diff < 1e-12, "case {seed}: {name} differs by {diff:e}");
        }
    }
}

#[test]
fn kept_samples_that_cannot_be_allocated_are_refused_with_their_size() {
    let (n, m, q, p) = (3, 1, 1, 1);
    let case = Case::uncontrolled(Case::new(21, n, m, q, p, 0).a, Mat::zeros(n, m), Mat::zeros(n, q), Mat::zeros(p, n));
    let spec = case.spec(&[f64::INFINITY], 1e-5, Method::Zoh, None);
    let maps = Mat::<f64>::identity(n, n);
    let load = Load::new(vec![0.0, 1e300], vec![0.0, 0.0], q).unwrap();
    // 10¹⁸ steps: every sample would need 8.8e19 bytes; 2⁶⁴ − 2 steps overflow the sizes.
    for n_steps in [1_000_000_000_000_000_000u64, MAX_STEPS] {
        let sim = Simulator::new(&spec, load.clone(), &keep_all(&maps), n_steps, None, None).unwrap();
        let err = sim.samples().unwrap_err();
        let Error::InvalidInput { argument: "decimate", reason } = &err else { panic!("{err}") };
        let count = u128::from(n_steps) + 1;
        assert!(reason.contains(&format!("keeps {count} samples of 11 values")), "{reason}");
        assert!(reason.contains("bytes") && reason.contains("the state alone is 3 values"), "{reason}");
        // The suggested decimation fits.
        let suggested: u64 = reason.split("decimate = ").nth(2).unwrap().split(' ').next().unwrap().parse().unwrap();
        let outputs = OutputSpec { decimate: suggested as usize, ..keep_all(&maps) };
        let sim = Simulator::new(&spec, load.clone(), &outputs, n_steps, None, None).unwrap();
        assert!(sim.samples().is_ok() && sim.n_samples() * 11 * 8 <= 1 << 31, "{}", sim.n_samples());
    }
    let err = Simulator::new(&spec, load.clone(), &keep_all(&maps), u64::MAX, None, None).unwrap_err();
    assert!(matches!(err, Error::InvalidInput { argument: "t_final", .. }), "{err}");
    // A run whose samples fit is never refused, however long: 10¹⁸ steps, one sample in 10¹⁷.
    let outputs = OutputSpec { decimate: 100_000_000_000_000_000, ..keep_all(&maps) };
    let sim = Simulator::new(&spec, load, &outputs, 1_000_000_000_000_000_000, None, None).unwrap();
    assert_eq!(sim.samples().unwrap().count, 0);
    assert_eq!(sim.n_samples(), 11);
}

#[test]
fn a_load_sample_beyond_the_run_does_not_stall_the_set_up() {
    // The second sample starts at 1e300 s (after 1e305 steps of 1e-5 s): it never takes
    // over, and the run equals one with the first sample alone.
    let (n, m, q, p) = (4, 1, 2, 1);
    let case = Case::new(17, n, m, q, p, 2);
    let spec = case.spec(&[1.0], 1e-5, Method::Zoh, None);
    let maps = no_maps(n);
    let forces = vec![0.5, -1.0, 7.0, 7.0];
    let far = Load::new(vec![-1e300, 1e300], forces.clone(), q).unwrap();
    let held = Load::new(vec![0.0, 1.0], [&forces[..q], &forces[..q]].concat(), q).unwrap();
    let a = simulate(&spec, far, &keep_all(&maps), 500, None).unwrap();
    let b = simulate(&spec, held, &keep_all(&maps), 500, None).unwrap();
    assert_eq!(a, b);
    // Likewise with a step so small that t / dt overflows every integer.
    let tiny = case.spec(&[1.0], 1e-300, Method::Zoh, None);
    let far = Load::new(vec![0.0, 1.0], forces, q).unwrap();
    let c = simulate(&tiny, far, &keep_all(&maps), 50, None).unwrap();
    assert_eq!(c.count, 51);
}

#[test]
fn batch_metrics_are_those_of_the_kept_histories_of_each_loop() {
    // Three plants, one controller (the first case's): each loop's metrics against `simulate`
    // keeping every sample, for the closed loop and for its open loop (u ≡ 0), with noise and saturation.
    let cases: Vec<Case> = (0..3).map(|s| Case::new(40 + s, 6, 2, 3, 2, 3)).collect();
    let maps = Mat::from_fn(2, 6, |i, j| f64::from(u8::from(j == 2 * i + 1)));
    let v_max = [0.005, 0.01];
    let noise = Some(NoiseModel { relative: 0.02, absolute: 0.01, seed: 9 });
    let (dt, steps) = (1e-2, 400u64);
    let load = random_load(5, 3, steps as usize, 7, dt);
    let template = cases[0].spec(&v_max, dt, Method::Zoh, noise);
    let plants: Vec<BatchPlant<'_>> = cases
        .iter()
        .map(|c| BatchPlant {
            plant: [c.a.as_ref(), c.b.as_ref(), c.g.as_ref(), c.c.as_ref()],
            metric_map: maps.as_ref(),
        })
        .collect();
    let outcomes = simulate_batch(&template, &plants, &load, steps, true, 2).unwrap();
    let keep = OutputSpec { state: false, ..keep_all(&maps) };
    let mut saturated = false;
    for (case, outcome) in cases.iter().zip(outcomes) {
        let outcome = outcome.unwrap();
        let open = Case::uncontrolled(case.a.clone(), case.b.clone(), case.g.clone(), case.c.clone());
        for (loop_case, running) in [(&cases[0], &outcome.closed), (&open, outcome.open.as_ref().unwrap())] {
            let spec = LoopSpec {
                ak: loop_case.ak.as_ref(),
                bk: loop_case.bk.as_ref(),
                ck: loop_case.ck.as_ref(),
                dk: loop_case.dk.as_ref(),
                ..case.spec(&v_max, dt, Method::Zoh, noise)
            };
            let kept = simulate(&spec, load.clone(), &keep, steps, None).unwrap();
            assert_eq!(kept.count, outcome.count);
            for r in 0..2 {
                let column: Vec<f64> = (0..kept.count).map(|i| row(&kept.displacement, 2, i)[r]).collect();
                let sum: f64 = column.iter().map(|v| v * v).sum();
                let peak = column.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                assert!((running.sum_squares[r] - sum).abs() <= 1e-13 * sum, "{} vs {sum}", running.sum_squares[r]);
                assert_eq!(running.peak[r], peak);
            }
            for (a, limit) in v_max.iter().enumerate() {
                let peak = (0..kept.count).map(|i| row(&kept.voltage, 2, i)[a].abs()).fold(0.0f64, f64::max);
                assert_eq!(running.peak_voltage[a], peak);
                saturated |= peak == *limit;
            }
        }
    }
    assert!(saturated, "the limits must be reached");
}

#[test]
fn a_batch_refuses_a_bad_first_loop_and_reports_a_diverging_one() {
    let good = Case::new(3, 4, 1, 1, 1, 2);
    let mut bad = Case::new(3, 4, 1, 1, 1, 2);
    bad.a = &bad.a + 400.0 * Mat::<f64>::identity(4, 4);
    let maps = Mat::from_fn(1, 4, |_, j| f64::from(u8::from(j == 0)));
    let load = random_load(1, 1, 2000, 10, 1e-2);
    let template = good.spec(&[1.0], 1e-2, Method::Zoh, None);
    fn plant<'a>(c: &'a Case, maps: &'a Mat<f64>) -> BatchPlant<'a> {
        BatchPlant { plant: [c.a.as_ref(), c.b.as_ref(), c.g.as_ref(), c.c.as_ref()], metric_map: maps.as_ref() }
    }
    let outcomes =
        simulate_batch(&template, &[plant(&good, &maps), plant(&bad, &maps)], &load, 2000, false, 1).unwrap();
    assert!(outcomes[0].is_ok());
    assert!(matches!(&outcomes[1], Err(Error::Numerical(message)) if message.contains("diverged")));
    let short = simulate_batch(&template, &[plant(&good, &maps)], &load, 5000, false, 1);
    assert!(matches!(short, Err(Error::InvalidInput { .. })));
}

/// Loops of one controller, each with its own plant (`Case::new(seed + j, …)`'s), running metrics only.
fn side_by_side_loops(
    seed: u64,
    (n, m, q, p, k): (usize, usize, usize, usize, usize),
    count: usize,
    open: bool,
) -> (Vec<Simulator>, Vec<Samples>) {
    let (dt, steps) = (0.01, 700u64);
    let load = random_load(seed, q, steps as usize, 7, dt);
    let controller = Case::new(seed, n, m, q, p, k);
    let v_max: Vec<f64> = (0..m).map(|j| if j == 1 { f64::INFINITY } else { 0.004 }).collect();
    let noise = Some(NoiseModel { relative: 0.01, absolute: 1e-3, seed: 8 + seed });
    let maps = Case::new(seed + 100, n, 1, 1, 2, 1).c;
    let empty = no_maps(n);
    let outputs = OutputSpec {
        displacement_map: maps.as_ref(),
        rotation_map: empty.as_ref(),
        voltage: false,
        measured: false,
        state: false,
        decimate: 3,
    };
    let x0: Vec<f64> = (0..n).map(|i| 0.1 * i as f64 - 0.3).collect();
    (0..count)
        .map(|j| {
            let plant = Case::new(seed + 1 + j as u64, n, m, q, p, k);
            let uncontrolled = Case::uncontrolled(plant.a.clone(), plant.b.clone(), plant.g.clone(), plant.c.clone());
            let gain = if open { &uncontrolled } else { &controller };
            let spec = LoopSpec {
                ak: gain.ak.as_ref(),
                bk: gain.bk.as_ref(),
                ck: gain.ck.as_ref(),
                dk: gain.dk.as_ref(),
                ..plant.spec(&v_max, dt, Method::Zoh, noise)
            };
            let sim = Simulator::new(&spec, load.clone(), &outputs, steps, Some(&x0), None).unwrap();
            assert_eq!(sim.forms(), (Form::Modal, if open { Form::Dense } else { Form::Modal }));
            (sim, Samples { running: Some(Running::new(2, m)), ..Samples::default() })
        })
        .unzip()
}

/// A loop's `(count, metrics, final state)`.
type Finished = (usize, Running, (Vec<f64>, Vec<f64>));

/// Each loop's [`Finished`] after the final sample.
fn finished(mut sims: Vec<Simulator>, mut outs: Vec<Samples>) -> Vec<Finished> {
    sims.iter_mut()
        .zip(outs.iter_mut())
        .map(|(sim, out)| {
            let state = sim.state();
            sim.finish(out).unwrap();
            (out.count, out.running.take().unwrap(), state)
        })
        .collect()
}

#[test]
fn loops_side_by_side_are_their_own_runs() {
    // (n, m, q, p, k): the paper's shape (four inputs each way, an order-2 controller with six
    // idle slots), then odd orders (idle plant and controller slots) and more than four
    // sensors and actuators (inputs in two groups); closed loops with saturation and noise,
    // and open loops (u ≡ 0, the quiet step); 11 loops: a full group and a padded one.
    for (seed, shape) in [(1, (16, 4, 8, 4, 2)), (2, (7, 3, 2, 5, 3)), (3, (9, 6, 1, 2, 5))] {
        for open in [false, true] {
            let (mut sims, mut outs) = side_by_side_loops(seed, shape, 11, open);
            assert!(sims.iter().all(|sim| sim.fused.is_some()));
            let results = super::lanes::run_all(&mut sims, &mut outs, false);
            assert!(results.iter().all(Result::is_ok));
            let lanes = finished(sims, outs);
            let (mut sims, mut outs) = side_by_side_loops(seed, shape, 11, open);
            for (sim, out) in sims.iter_mut().zip(outs.iter_mut()) {
                sim.run(700, out).unwrap();
            }
            let alone = finished(sims, outs);
            let saturated = alone.iter().filter(|(_, r, _)| r.peak_voltage.contains(&0.004)).count();
            assert!(open || saturated > 5, "case {seed}: the limits must be reached ({saturated})");
            for (j, (a, b)) in lanes.iter().zip(&alone).enumerate() {
                assert_eq!(a.0, b.0);
                if crate::simd::avx2_fma_available() {
                    // The lanes do what the fused step does, bit for bit.
                    assert_eq!(a, b, "case {seed} (open: {open}), loop {j}");
                } else {
                    for (x, y) in [(&a.1.sum_squares, &b.1.sum_squares), (&a.1.peak, &b.1.peak), (&a.2 .0, &b.2 .0)] {
                        assert!(relative_difference(x, y) < 1e-12, "case {seed} (open: {open}), loop {j}");
                    }
                }
            }
        }
    }
}

#[test]
fn portable_and_simd_lanes_agree_to_rounding() {
    for open in [false, true] {
        let (mut sims, mut outs) = side_by_side_loops(4, (16, 4, 8, 4, 2), 8, open);
        super::lanes::run_all(&mut sims, &mut outs, true);
        let portable = finished(sims, outs);
        let (mut sims, mut outs) = side_by_side_loops(4, (16, 4, 8, 4, 2), 8, open);
        super::lanes::run_all(&mut sims, &mut outs, false);
        let simd = finished(sims, outs);
        for (a, b) in portable.iter().zip(&simd) {
            assert_eq!(a.0, b.0);
            for (x, y) in [
                (&a.1.sum_squares, &b.1.sum_squares),
                (&a.1.peak, &b.1.peak),
                (&a.1.peak_voltage, &b.1.peak_voltage),
                (&a.2 .0, &b.2 .0),
            ] {
                let diff = if x == y { 0.0 } else { relative_difference(x, y) };
                assert!(diff < 1e-12, "open: {open}: {diff:e}");
            }
        }
    }
}
