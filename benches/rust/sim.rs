//! Criterion bench of the closed-loop step: a random 16-state plant (paper sizes: 4
//! voltages, 8 nodal loads, 4 measurements) with a random 36-state controller, 52 states
//! in all, 10⁵ and 10⁶ steps with saturation and noise, in modal coordinates (both
//! subsystems pass the conditioning test, as the paper plant and its H∞ design do; with
//! the state not kept this is the fused step on a CPU with AVX2 and FMA) and with the
//! dense step forced; and the batch kernel (`simulate_batch`): 64 such plants closed with one
//! controller of order 2 and opened, 10⁴ steps each, running metrics only, on one thread and
//! on two. `benches/bench_sim.py` times the paper loop itself.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use faer::Mat;
use smartbeam::sim::{
    simulate, simulate_batch, BatchPlant, Form, Load, LoopSpec, Method, NoiseModel, OutputSpec, Simulator, StepForm,
    Xoshiro256,
};

fn random(rng: &mut Xoshiro256, rows: usize, cols: usize, scale: f64, shift: f64) -> Mat<f64> {
    Mat::from_fn(rows, cols, |i, j| scale * rng.uniform_pm1() - if i == j { shift } else { 0.0 })
}

/// A random stable-ish plant `[A, B, G, C]`: `n` states, `m` voltages, `q` loads, `p` measurements.
fn random_plant(rng: &mut Xoshiro256, n: usize, m: usize, q: usize, p: usize) -> [Mat<f64>; 4] {
    [random(rng, n, n, 1.0, 3.0), random(rng, n, m, 1.0, 0.0), random(rng, n, q, 1.0, 0.0), random(rng, p, n, 1.0, 0.0)]
}

/// A random controller `[A_K, B_K, C_K, D_K]` of order `k` from `p` measurements to `m` voltages.
fn random_controller(rng: &mut Xoshiro256, k: usize, p: usize, m: usize) -> [Mat<f64>; 4] {
    [random(rng, k, k, 1.0, 8.0), random(rng, k, p, 0.3, 0.0), random(rng, m, k, 0.3, 0.0), random(rng, m, p, 0.1, 0.0)]
}

/// `q` random loads sampled every 10 steps of `dt`, long enough for `steps` steps.
fn load_every_ten_steps(rng: &mut Xoshiro256, steps: u64, q: usize, dt: f64) -> Load {
    let nt = (steps / 10 + 1) as usize;
    let t: Vec<f64> = (0..nt).map(|j| (10 * j) as f64 * dt).collect();
    let forces: Vec<f64> = (0..nt * q).map(|_| rng.uniform_pm1()).collect();
    Load::new(t, forces, q).expect("valid load")
}

fn bench_loop(c: &mut Criterion) {
    let (n, m, q, p, k) = (16, 4, 8, 4, 36);
    let mut rng = Xoshiro256::from_seed(1);
    let [a, b, g, cm] = random_plant(&mut rng, n, m, q, p);
    let [ak, bk, ck, dk] = random_controller(&mut rng, k, p, m);
    let v_max = [0.5; 4];
    let dt = 1e-3;
    let spec = LoopSpec::new(
        [a.as_ref(), b.as_ref(), g.as_ref(), cm.as_ref(), ak.as_ref(), bk.as_ref(), ck.as_ref(), dk.as_ref()],
        &v_max,
        Some(NoiseModel { relative: 0.01, absolute: 5e-5, seed: 0 }),
        dt,
        Method::Zoh,
        StepForm::Auto,
    );
    let maps = Mat::from_fn(4, n, |i, j| f64::from(u8::from(j == 2 * i)));
    let outputs = OutputSpec {
        displacement_map: maps.as_ref(),
        rotation_map: maps.as_ref(),
        voltage: true,
        measured: true,
        state: false,
        decimate: 10,
    };
    let mut group = c.benchmark_group("closed_loop_52_states");
    group.sample_size(10);
    for steps in [100_000u64, 1_000_000] {
        // A load sampled every 10 steps (1 ms wind record at dt = 0.1 ms).
        let load = load_every_ten_steps(&mut rng, steps, q, dt);
        for (name, form) in [("modal", StepForm::Auto), ("dense", StepForm::Dense)] {
            let spec = LoopSpec { form, ..spec };
            let sim = Simulator::new(&spec, load.clone(), &outputs, steps, None, None).expect("valid loop");
            let expected = if form == StepForm::Auto { Form::Modal } else { Form::Dense };
            assert_eq!(sim.forms(), (expected, expected), "the {name} case must run {name}");
            group.bench_with_input(BenchmarkId::new(name, steps), &steps, |bench, &steps| {
                bench.iter(|| simulate(&spec, load.clone(), &outputs, steps, None).expect("stable loop"))
            });
        }
    }
    group.finish();
}

fn bench_batch(c: &mut Criterion) {
    let (n, m, q, p, k, count, steps) = (16, 4, 8, 4, 2, 64, 10_000u64);
    let mut rng = Xoshiro256::from_seed(2);
    let plants: Vec<[Mat<f64>; 4]> = (0..count).map(|_| random_plant(&mut rng, n, m, q, p)).collect();
    let [ak, bk, ck, dk] = random_controller(&mut rng, k, p, m);
    let v_max = [0.5; 4];
    let dt = 1e-3;
    let none = Mat::<f64>::zeros(0, 0);
    let template = LoopSpec::new(
        [
            none.as_ref(),
            none.as_ref(),
            none.as_ref(),
            none.as_ref(),
            ak.as_ref(),
            bk.as_ref(),
            ck.as_ref(),
            dk.as_ref(),
        ],
        &v_max,
        Some(NoiseModel { relative: 0.01, absolute: 5e-5, seed: 0 }),
        dt,
        Method::Zoh,
        StepForm::Auto,
    );
    let tip = Mat::from_fn(1, n, |_, j| f64::from(u8::from(j == n / 2 - 1)));
    let batch: Vec<BatchPlant<'_>> = plants
        .iter()
        .map(|[a, b, g, cm]| BatchPlant {
            plant: [a.as_ref(), b.as_ref(), g.as_ref(), cm.as_ref()],
            metric_map: tip.as_ref(),
        })
        .collect();
    let load = load_every_ten_steps(&mut rng, steps, q, dt);
    let mut group = c.benchmark_group("batch_64_loops_closed_and_open_10k_steps");
    group.sample_size(10);
    for threads in [1usize, 2] {
        group.bench_with_input(BenchmarkId::new("threads", threads), &threads, |bench, &threads| {
            bench.iter(|| simulate_batch(&template, &batch, &load, steps, true, threads).expect("valid batch"))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_loop, bench_batch);
criterion_main!(benches);
