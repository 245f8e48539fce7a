//! Loops side by side in the SIMD lanes: up to [`LOOPS`] loops that share a controller, a
//! load schedule and a noise stream, each with its own plant, stepped as one, lane `l` of
//! every vector holding loop `l`:
//!
//! ```text
//!   zᵢ = (zᵢ⁽⁰⁾, …, zᵢ⁽ᴸ⁻¹⁾)                                  one vector per slot i for L loops,
//!   yᵢ = Σⱼ C̃ᵢⱼ∘zⱼ + (ρ|·| + α)·rᵢ                            rᵢ one draw for all (the same seed),
//!   uᵢ = sat(Σⱼ (C̃_K)ᵢⱼ z_{K,j} + Σⱼ (D_K)ᵢⱼ yⱼ)                 shared coefficients, broadcast,
//!   z⁺ᵢ = d₁ᵢ∘zᵢ + d₂ᵢ∘z_{partner(i)} + fᵢ + Σⱼ Γ̃ᵢⱼ∘uⱼ          each lane its own plant,
//!   z⁺_{K,i} likewise with the shared map and y,   kept: Σ sₖ², maxₖ |sₖ| (s = Ñ z), maxₖ |uₖ|
//! ```
//!
//! (`∘`: lane by lane.) A loop stepped alone is a chain of small dependent products
//! (`z → y → u → z⁺`) on four-wide registers half filled with padding; side by side,
//! each operation serves `L` loops and the chains of the loops overlap. On loops of the
//! paper's shape (16 plant states, an order-2 controller, four sensors and actuators, the
//! tip's metrics) a step takes 290 instructions per loop instead of the fused step's 707,
//! and 71 instead of 311 without control (callgrind; eight loops, two vectors per value:
//! with one vector it was 434, with three 257 but more padding lanes in small groups).
//!
//! **Exactly the fused step.** Each lane performs the operations of the fused step (module
//! `fused`) of its own loop in the same order — the same four accumulators per sum, the
//! same pairing of the input terms, the same compensated sums and peaks — so with the
//! AVX2/FMA token a loop's metrics are those of its own run bit for bit. The portable
//! instance (the scalar twin, any CPU) rounds each multiply-add in two steps, as the
//! portable kernels of [`super::kernels`] do. Slots that stay zero (the padding of a modal
//! form, e.g. six of the eight slots of an order-2 controller: no dynamics, inputs, load or
//! initial value) are skipped: their terms are exact zeros. Without control (`u ≡ 0`, the
//! quiet open loop) the step is the plant's recursion and the metrics only.
//!
//! [`run_all`] runs a set of simulators to their end, those that can share lanes in groups
//! of [`LOOPS`] (made by [`Lanes::new`] from their fused forms), the others one by one.

#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use super::fused::{Columns, Fused, WIDTH};
use super::simulator::{kept_samples, Simulator};
use super::spec::{Running, Samples};
use super::Xoshiro256;
use crate::error::Result;
use crate::simd::{self, Simd, WithSimd};

/// AVX2 vectors per lane group.
const VECTORS: usize = 2;

/// Loops per lane group: four per AVX2 vector.
pub(super) const LOOPS: usize = WIDTH * VECTORS;

/// One value of every loop of a group (lane `l`: loop `l`).
#[derive(Debug, Clone, Copy, PartialEq)]
#[repr(C, align(32))]
struct Pack([f64; LOOPS]);

impl Pack {
    const ZERO: Pack = Pack([0.0; LOOPS]);

    fn splat(x: f64) -> Pack {
        Pack([x; LOOPS])
    }
}

/// The lane-by-lane operations: explicit AVX2/FMA with that token, plain loops otherwise.
mod ops {
    use super::Pack;
    use crate::simd::Simd;
    #[cfg(target_arch = "x86_64")]
    use {
        super::{VECTORS, WIDTH},
        std::arch::x86_64::{
            __m256d, _mm256_add_pd, _mm256_andnot_pd, _mm256_blendv_pd, _mm256_cmp_pd, _mm256_fmadd_pd, _mm256_load_pd,
            _mm256_max_pd, _mm256_min_pd, _mm256_mul_pd, _mm256_or_pd, _mm256_set1_pd, _mm256_store_pd, _mm256_sub_pd,
            _CMP_GE_OQ, _CMP_UNORD_Q,
        },
    };

    /// Vector `v` of a pack (an aligned load: packs are 32-byte aligned).
    ///
    /// # Safety
    /// AVX; `v < VECTORS`.
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn get(a: &Pack, v: usize) -> __m256d {
        // SAFETY: the caller's contract: the four values are inside the pack.
        unsafe { _mm256_load_pd(a.0.as_ptr().add(WIDTH * v)) }
    }

    /// Stores vector `v` of a pack.
    ///
    /// # Safety
    /// As [`get`].
    #[cfg(target_arch = "x86_64")]
    #[inline(always)]
    unsafe fn set(a: &mut Pack, v: usize, x: __m256d) {
        // SAFETY: the caller's contract.
        unsafe { _mm256_store_pd(a.0.as_mut_ptr().add(WIDTH * v), x) }
    }

    /// `name(simd, a, …)`: `$avx2` on each vector with the AVX2/FMA token, `$portable` on
    /// each lane otherwise (the arguments named alike in both).
    macro_rules! lanewise {
        ($(#[$doc:meta])* $name:ident($($arg:ident),+) => $avx2:expr, $portable:expr) => {
            $(#[$doc])*
            #[inline(always)]
            pub(super) fn $name<S: Simd>(_simd: S, $($arg: Pack),+) -> Pack {
                #[cfg(target_arch = "x86_64")]
                if S::AVX2_FMA {
                    let mut out = Pack::ZERO;
                    for v in 0..VECTORS {
                        // SAFETY: a token with `AVX2_FMA` exists only on a CPU with AVX2 and
                        // FMA, and v < VECTORS.
                        unsafe {
                            $(let $arg = get(&$arg, v);)+
                            set(&mut out, v, $avx2);
                        }
                    }
                    return out;
                }
                Pack(std::array::from_fn(|l| {
                    $(let $arg = $arg.0[l];)+
                    $portable
                }))
            }
        };
    }

    lanewise!(add(a, b) => _mm256_add_pd(a, b), a + b);
    lanewise!(sub(a, b) => _mm256_sub_pd(a, b), a - b);
    lanewise!(mul(a, b) => _mm256_mul_pd(a, b), a * b);
    lanewise!(
        /// `a·b + c`: one rounding with the AVX2/FMA token, two otherwise (as the portable kernels).
        fma(a, b, c) => _mm256_fmadd_pd(a, b, c), c + a * b
    );
    lanewise!(
        /// `a > b ? a : b` (`vmaxpd`: a NaN in `b` passes through).
        max(a, b) => _mm256_max_pd(a, b), if a > b { a } else { b }
    );
    lanewise!(
        /// `a < b ? a : b` (`vminpd`).
        min(a, b) => _mm256_min_pd(a, b), if a < b { a } else { b }
    );
    lanewise!(
        /// `|a|`: the sign bit cleared.
        abs(a) => _mm256_andnot_pd(_mm256_set1_pd(-0.0), a), a.abs()
    );
    lanewise!(
        /// `a ≥ b or a is NaN ? a : b` (as `Running`'s peaks: a NaN sticks).
        max_keeping_nan(a, b) => {
            let keep = _mm256_or_pd(_mm256_cmp_pd::<_CMP_GE_OQ>(a, b), _mm256_cmp_pd::<_CMP_UNORD_Q>(a, a));
            _mm256_blendv_pd(b, a, keep)
        },
        if a >= b || a.is_nan() { a } else { b }
    );
}

/// `(a₀ + a₁) + (a₂ + a₃)`: the fused step's reduction of its four chains.
#[inline(always)]
fn reduce<S: Simd>(simd: S, acc: [Pack; WIDTH]) -> Pack {
    ops::add(simd, ops::add(simd, acc[0], acc[1]), ops::add(simd, acc[2], acc[3]))
}

/// `Σⱼ cⱼ∘xⱼ` over the columns of `c` (each lane's own coefficients), as the fused step's
/// `apply` sums it: term `j` in chain `j mod 4` (the tail beyond the last whole four in
/// chain 0), then [`reduce`].
#[inline(always)]
fn dense_sum<S: Simd>(simd: S, c: &[Pack], x: &[Pack]) -> Pack {
    let x = &x[..c.len()];
    let whole = c.len() / WIDTH * WIDTH;
    let mut acc = [Pack::ZERO; WIDTH];
    for (cb, xb) in c[..whole].chunks_exact(WIDTH).zip(x[..whole].chunks_exact(WIDTH)) {
        for k in 0..WIDTH {
            acc[k] = ops::fma(simd, cb[k], xb[k], acc[k]);
        }
    }
    for (cj, xj) in c[whole..].iter().zip(&x[whole..]) {
        acc[0] = ops::fma(simd, *cj, *xj, acc[0]);
    }
    reduce(simd, acc)
}

/// The terms `(j, cⱼ)` of a sum with shared coefficients by the chain the fused step puts
/// them in (as [`dense_sum`]), without the columns of idle slots (`idle(j)`: exact zeros).
type Chains = [Vec<(usize, f64)>; WIDTH];

fn chains(c: &[f64], idle: impl Fn(usize) -> bool) -> Chains {
    let whole = c.len() / WIDTH * WIDTH;
    let mut chains = Chains::default();
    for (j, &cj) in c.iter().enumerate().filter(|&(j, _)| !idle(j)) {
        chains[if j < whole { j % WIDTH } else { 0 }].push((j, cj));
    }
    chains
}

/// `Σⱼ cⱼ xⱼ` of [`Chains`] (the coefficients broadcast), then [`reduce`].
#[inline(always)]
fn sparse_sum<S: Simd>(simd: S, chains: &Chains, x: &[Pack]) -> Pack {
    let mut acc = [Pack::ZERO; WIDTH];
    for k in 0..WIDTH {
        for &(j, c) in &chains[k] {
            acc[k] = ops::fma(simd, Pack::splat(c), x[j], acc[k]);
        }
    }
    reduce(simd, acc)
}

/// A modal map of the group by slot: `d₁`, `d₂` and the input columns `Γ̃` (`width` per
/// slot); each lane's own (the plant, `Pack`) or shared (the controller, `f64`).
#[derive(Debug, Clone)]
struct Map<T> {
    /// Slots per half: the partner of slot `i` is `i ± half`.
    half: usize,
    /// Inputs in whole groups of four (`4·groups`).
    width: usize,
    d1: Vec<T>,
    d2: Vec<T>,
    gamma: Vec<T>,
}

/// One slot of the fused step's `advance`: `fma(d₂, z_partner, fma(d₁, z, start))`, then
/// the input terms — for four inputs `(Γ̃₀w₀ + Γ̃₂w₂) + (Γ̃₁w₁ + Γ̃₃w₃)` added at once, else one
/// multiply-add each — skipped when `QUIET` (`w ≡ 0`). `lane` makes a pack of a coefficient.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn slot<S: Simd, const QUIET: bool, T: Copy>(
    simd: S,
    (d1, d2): (T, T),
    (own, partner): (Pack, Pack),
    start: Pack,
    gamma: &[T],
    w: &[Pack],
    lane: impl Fn(T) -> Pack,
) -> Pack {
    let acc = ops::fma(simd, lane(d2), partner, ops::fma(simd, lane(d1), own, start));
    if QUIET {
        return acc;
    }
    if let (Ok(g), Ok(w)) = (<&[T; WIDTH]>::try_from(gamma), <&[Pack; WIDTH]>::try_from(w)) {
        let t0 = ops::mul(simd, lane(g[0]), w[0]);
        let t1 = ops::mul(simd, lane(g[1]), w[1]);
        let t0 = ops::fma(simd, lane(g[2]), w[2], t0);
        let t1 = ops::fma(simd, lane(g[3]), w[3], t1);
        return ops::add(simd, acc, ops::add(simd, t0, t1));
    }
    // A plain loop: `ops` inlines only into functions compiled with AVX2, which a closure is not.
    let mut acc = acc;
    for (&g, &wj) in gamma.iter().zip(w) {
        acc = ops::fma(simd, lane(g), wj, acc);
    }
    acc
}

/// Loops side by side in the SIMD lanes (see the module docs): their maps and their state.
#[derive(Debug, Clone)]
pub(super) struct Lanes {
    /// Real loops (lanes beyond them repeat loop 0 and are dropped).
    loops: usize,
    ns: usize,
    ks: usize,
    m: usize,
    plant: Map<Pack>,
    controller: Map<f64>,
    /// `C̃` (`p × ns`) and the displacement rows of `Ñ` (`rows × ns`), row-major, each lane's own.
    output: Vec<Pack>,
    nodes: Vec<Pack>,
    /// The rows of `[C̃_K D_K]` (shared) by chain, without the idle slots' columns.
    control: Vec<Chains>,
    /// The controller's slots that are not idle, with their partners.
    controller_slots: Vec<(usize, usize)>,
    /// `−v_max` and `v_max` per actuator (`0 − v_max`, as the fused step makes it).
    low: Vec<f64>,
    high: Vec<f64>,
    quiet: bool,
    noise: Option<(Xoshiro256, f64, f64)>,
    decimate: u64,
    phase: u64,
    /// `[z; u]` (`ns + plant.width`) and `[z_K; y]` (`ks + controller.width`), with the next ones.
    plant_state: Vec<Pack>,
    plant_next: Vec<Pack>,
    controller_state: Vec<Pack>,
    controller_next: Vec<Pack>,
    /// The load term `f = Γ̃_d d` of the current load sample.
    load_term: Vec<Pack>,
    /// Running metrics: `Σ s²` with its compensation and `max |s|` per row, `max |u|` per actuator.
    sums: Vec<Pack>,
    compensations: Vec<Pack>,
    peaks: Vec<Pack>,
    peak_voltages: Vec<Pack>,
}

/// One loop of a group and where its samples go.
type Member<'a> = (&'a mut Simulator, &'a mut Samples);

/// `value(l)` for every lane (`l ≥ loops`: loop 0's).
fn pack(loops: usize, value: impl Fn(usize) -> f64) -> Pack {
    Pack(std::array::from_fn(|l| value(if l < loops { l } else { 0 })))
}

/// Whether two simulators' loops can share lanes: the same sizes, controller, limits,
/// noise, load and schedule, and both at the same step.
fn compatible(a: &Simulator, b: &Simulator) -> bool {
    let (Some(fa), Some(fb)) = (&a.fused, &b.fused) else { return false };
    let same_controller = fa.controller.half == fb.controller.half
        && fa.controller.groups == fb.controller.groups
        && fa.controller.d1 == fb.controller.d1
        && fa.controller.d2 == fb.controller.d2
        && fa.controller.gamma == fb.controller.gamma
        && fa.control.data == fb.control.data;
    let noise = |s: &Simulator| s.noise.as_ref().map(|(rng, rel, abs)| (rng.clone(), rel.to_bits(), abs.to_bits()));
    (fa.ns, fa.ks, fa.m, fa.p, fa.rows_d, fa.quiet) == (fb.ns, fb.ks, fb.m, fb.p, fb.rows_d, fb.quiet)
        && (fa.plant.half, fa.plant.groups) == (fb.plant.half, fb.plant.groups)
        && same_controller
        && fa.limits == fb.limits
        && noise(a) == noise(b)
        && (a.dt.to_bits(), a.n_steps, a.step, a.decimate, a.phase)
            == (b.dt.to_bits(), b.n_steps, b.step, b.decimate, b.phase)
        && a.load == b.load
}

/// Whether `out` keeps running metrics of the size `fused` records.
fn records_running(fused: &Fused, out: &Samples) -> bool {
    out.running.as_ref().is_some_and(|r| r.sum_squares.len() == fused.rows_d && r.peak_voltage.len() == fused.m)
}

/// Value of row `i`, column `j` of a map by groups of four rows, in one loop.
fn entry(map: &Columns, i: usize, j: usize) -> f64 {
    map.data[(i / WIDTH) * map.cols + j][i % WIDTH]
}

impl Lanes {
    /// The group of `members` (1 to [`LOOPS`] loops, each with a fused form, running metrics
    /// and [`compatible`] with the first), their maps and state packed into the lanes.
    fn new(members: &[Member<'_>]) -> Self {
        let loops = members.len();
        let sims: Vec<&Simulator> = members.iter().map(|(sim, _)| &**sim).collect();
        let forms: Vec<&Fused> = sims.iter().filter_map(|sim| sim.fused.as_ref()).collect();
        let first = forms[0];
        let (ns, ks, m, p, rows) = (first.ns, first.ks, first.m, first.p, first.rows_d);
        let lane = |f: &dyn Fn(usize) -> f64| pack(loops, f);

        let (pw, kw) = (WIDTH * first.plant.groups, WIDTH * first.controller.groups);
        // Slot i of a modal map is lane i % 4 of its chunk i / 4.
        let slot = |v: &[[f64; WIDTH]], i: usize| v[i / WIDTH][i % WIDTH];
        let plant_gamma = |l: usize, i: usize, j: usize| forms[l].plant.gamma[(i / WIDTH) * pw + j][i % WIDTH];
        let d1: Vec<Pack> = (0..ns).map(|i| lane(&|l| slot(&forms[l].plant.d1, i))).collect();
        let d2: Vec<Pack> = (0..ns).map(|i| lane(&|l| slot(&forms[l].plant.d2, i))).collect();
        let gamma: Vec<Pack> = (0..ns * pw).map(|e| lane(&|l| plant_gamma(l, e / pw, e % pw))).collect();

        let kc = &first.controller;
        let kd1: Vec<f64> = (0..ks).map(|i| slot(&kc.d1, i)).collect();
        let kd2: Vec<f64> = (0..ks).map(|i| slot(&kc.d2, i)).collect();
        let controller_gamma = |i: usize, j: usize| kc.gamma[(i / WIDTH) * kw + j][i % WIDTH];
        let kgamma: Vec<f64> = (0..ks * kw).map(|e| controller_gamma(e / kw, e % kw)).collect();
        let controller_idle = |i: usize| {
            kd1[i] == 0.0
                && kd2[i] == 0.0
                && (0..kw).all(|j| kgamma[i * kw + j] == 0.0)
                && sims.iter().all(|sim| sim.work[sim.k0 + i] == 0.0)
        };
        let khalf = WIDTH * kc.half;
        let controller_slots = (0..ks)
            .filter(|&i| !controller_idle(i))
            .map(|i| (i, if i < khalf { i + khalf } else { i - khalf }))
            .collect();
        let cols = ks + p;
        let control = (0..m)
            .map(|i| {
                let row: Vec<f64> = (0..cols).map(|j| entry(&first.control, i, j)).collect();
                chains(&row, |j| j < ks && controller_idle(j))
            })
            .collect();

        let output = (0..p * ns).map(|e| lane(&|l| entry(&forms[l].output, e / ns, e % ns))).collect();
        let nodes = (0..rows * ns).map(|e| lane(&|l| entry(&forms[l].nodes, e / ns, e % ns))).collect();
        let high: Vec<f64> = (0..m).map(|i| first.limits[i / WIDTH][i % WIDTH]).collect();

        let state = |len: usize, start: &dyn Fn(&Simulator) -> usize| -> Vec<Pack> {
            (0..len).map(|i| lane(&|l| sims[l].work[start(sims[l]) + i])).collect()
        };
        let plant_state = state(ns + pw, &|_| 0);
        let controller_state = state(ks + kw, &|sim| sim.k0);
        let running = |part: &dyn Fn(&Running) -> &Vec<f64>, len: usize| -> Vec<Pack> {
            (0..len).map(|i| lane(&|l| members[l].1.running.as_ref().map_or(0.0, |r| part(r)[i]))).collect()
        };
        Lanes {
            loops,
            ns,
            ks,
            m,
            plant: Map { half: WIDTH * first.plant.half, width: pw, d1, d2, gamma },
            controller: Map { half: khalf, width: kw, d1: kd1, d2: kd2, gamma: kgamma },
            output,
            nodes,
            control,
            controller_slots,
            low: high.iter().map(|h| 0.0 - h).collect(),
            high,
            quiet: first.quiet,
            noise: sims[0].noise.clone(),
            decimate: sims[0].decimate,
            phase: sims[0].phase,
            plant_next: plant_state.clone(),
            plant_state,
            controller_next: controller_state.clone(),
            controller_state,
            load_term: vec![Pack::ZERO; ns],
            sums: running(&|r| &r.sum_squares, rows),
            compensations: running(&|r| &r.compensation, rows),
            peaks: running(&|r| &r.peak, rows),
            peak_voltages: running(&|r| &r.peak_voltage, m),
        }
    }

    /// Runs the group to its last step (segment by segment of the load, as
    /// [`Simulator::run`]) with the `portable` instance or the CPU's best, then writes each
    /// loop's state, generator, phase and metrics back into its simulator and samples.
    fn run_to_end(&mut self, members: &mut [Member<'_>], portable: bool) {
        let (first, n_steps) = (members[0].0.step, members[0].0.n_steps);
        let mut step = first;
        while step < n_steps {
            let segment = members[0].0.load_segment(n_steps - step);
            for (l, (sim, _)) in members.iter_mut().enumerate() {
                // The same load and schedule: every loop's segment is the first's.
                if l > 0 {
                    sim.load_segment(segment);
                }
                sim.step += segment;
            }
            let sims: Vec<&Simulator> = members.iter().map(|(sim, _)| &**sim).collect();
            for (i, f) in self.load_term.iter_mut().enumerate() {
                *f = pack(self.loops, |l| sims[l].load_term[i]);
            }
            let job = Steps { lanes: self, steps: segment };
            if portable {
                simd::scalar(job);
            } else {
                simd::dispatch(job);
            }
            step += segment;
        }
        let kept = kept_samples(members[0].0.phase, n_steps - first, self.decimate) as usize;
        for (l, (sim, out)) in members.iter_mut().enumerate() {
            let k0 = sim.k0;
            for (i, v) in self.plant_state.iter().enumerate() {
                sim.work[i] = v.0[l];
            }
            for (i, v) in self.controller_state.iter().enumerate() {
                sim.work[k0 + i] = v.0[l];
            }
            sim.noise.clone_from(&self.noise);
            sim.phase = self.phase;
            out.count += kept;
            if let Some(running) = out.running.as_mut() {
                let lane = |packs: &[Pack]| packs.iter().map(|v| v.0[l]).collect();
                running.sum_squares = lane(&self.sums);
                running.compensation = lane(&self.compensations);
                running.peak = lane(&self.peaks);
                running.peak_voltage = lane(&self.peak_voltages);
            }
        }
    }

    /// `steps` steps with the load term fixed (`QUIET`: without control, `u ≡ 0`).
    #[inline(always)]
    fn steps<S: Simd, const QUIET: bool>(&mut self, simd: S, steps: u64) {
        let (ns, ks, m) = (self.ns, self.ks, self.m);
        let mut noise = self.noise.clone();
        let mut phase = self.phase;
        let mut z = std::mem::take(&mut self.plant_state);
        let mut z_next = std::mem::take(&mut self.plant_next);
        let mut zk = std::mem::take(&mut self.controller_state);
        let mut zk_next = std::mem::take(&mut self.controller_next);
        let splat = Pack::splat;
        for _ in 0..steps {
            if !QUIET {
                for (i, row) in self.output.chunks_exact(ns).enumerate() {
                    let clean = dense_sum(simd, row, &z);
                    zk[ks + i] = match noise.as_mut() {
                        Some((rng, rel, abs)) => {
                            let level = ops::add(simd, ops::mul(simd, splat(*rel), ops::abs(simd, clean)), splat(*abs));
                            ops::add(simd, clean, ops::mul(simd, level, splat(rng.uniform_pm1())))
                        }
                        None => clean,
                    };
                }
                for (i, row) in self.control.iter().enumerate() {
                    let v = sparse_sum(simd, row, &zk);
                    z[ns + i] = ops::min(simd, splat(self.high[i]), ops::max(simd, splat(self.low[i]), v));
                }
            }
            if phase == 0 {
                for (r, row) in self.nodes.chunks_exact(ns).enumerate() {
                    let s = dense_sum(simd, row, &z);
                    // Kahan's step, as `Running::add`.
                    let y = ops::sub(simd, ops::mul(simd, s, s), self.compensations[r]);
                    let t = ops::add(simd, self.sums[r], y);
                    self.compensations[r] = ops::sub(simd, ops::sub(simd, t, self.sums[r]), y);
                    self.sums[r] = t;
                    self.peaks[r] = ops::max_keeping_nan(simd, self.peaks[r], ops::abs(simd, s));
                }
                if !QUIET {
                    for (peak, &u) in self.peak_voltages.iter_mut().zip(&z[ns..ns + m]) {
                        *peak = ops::max_keeping_nan(simd, *peak, ops::abs(simd, u));
                    }
                }
            }
            self.advance_plant::<S, QUIET>(simd, &z, &mut z_next);
            let (map, (state, y)) = (&self.controller, zk.split_at(ks));
            for &(i, partner) in &self.controller_slots {
                let gamma = &map.gamma[i * map.width..(i + 1) * map.width];
                let dynamics = ((map.d1[i], map.d2[i]), (state[i], state[partner]));
                zk_next[i] = slot::<S, false, f64>(simd, dynamics.0, dynamics.1, Pack::ZERO, gamma, y, splat);
            }
            std::mem::swap(&mut z, &mut z_next);
            std::mem::swap(&mut zk, &mut zk_next);
            phase += 1;
            if phase == self.decimate {
                phase = 0;
            }
        }
        (self.plant_state, self.plant_next, self.controller_state, self.controller_next) = (z, z_next, zk, zk_next);
        self.noise = noise;
        self.phase = phase;
    }

    /// The plant's `z⁺` from `[z; u]` into `next`, slot by slot ([`slot`]): the first half
    /// with the second as partners, then the second.
    #[inline(always)]
    fn advance_plant<S: Simd, const QUIET: bool>(&self, simd: S, state: &[Pack], next: &mut [Pack]) {
        let Map { half: h, width, ref d1, ref d2, ref gamma } = self.plant;
        let (z, u) = state.split_at(2 * h);
        let (first, second) = z.split_at(h);
        for (own, partner, at) in [(first, second, 0), (second, first, h)] {
            let slots = (d1[at..at + h].iter().zip(&d2[at..at + h])).zip(own.iter().zip(partner));
            let inputs = self.load_term[at..at + h].iter().zip(gamma[at * width..(at + h) * width].chunks_exact(width));
            for ((out, ((&a, &b), (&zo, &zp))), (&f, g)) in next[at..at + h].iter_mut().zip(slots).zip(inputs) {
                *out = slot::<S, QUIET, Pack>(simd, (a, b), (zo, zp), f, g, u, |x| x);
            }
        }
    }
}

/// [`Lanes::steps`] as a [`WithSimd`] job.
struct Steps<'a> {
    lanes: &'a mut Lanes,
    steps: u64,
}

impl WithSimd for Steps<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        if self.lanes.quiet {
            self.lanes.steps::<S, true>(simd, self.steps);
        } else {
            self.lanes.steps::<S, false>(simd, self.steps);
        }
    }
}

/// Runs every simulator of `sims` from its step to its last (as [`Simulator::run`] would),
/// its samples into the same entry of `outs`: those with a fused form and running metrics
/// that are [`compatible`] with the first of them side by side, [`LOOPS`] at a time (with
/// the `portable` instance, or the CPU's best), the others one by one. Each loop's result:
/// its [`Simulator::run`]'s, or the divergence check of its lanes.
pub(super) fn run_all(sims: &mut [Simulator], outs: &mut [Samples], portable: bool) -> Vec<Result<()>> {
    let fits = |j: usize| sims[j].fused.as_ref().is_some_and(|fused| records_running(fused, &outs[j]));
    let lead = (0..sims.len()).find(|&j| fits(j));
    let shared: Vec<bool> =
        (0..sims.len()).map(|j| lead.is_some_and(|lead| fits(j) && compatible(&sims[lead], &sims[j]))).collect();
    let mut results: Vec<Option<Result<()>>> = (0..sims.len()).map(|_| None).collect();
    if shared.iter().filter(|&&s| s).count() >= 2 {
        let (mut indices, mut members) = (vec![], vec![]);
        for (j, member) in sims.iter_mut().zip(outs.iter_mut()).enumerate().filter(|(j, _)| shared[*j]) {
            indices.push(j);
            members.push(member);
        }
        for (group, indices) in members.chunks_mut(LOOPS).zip(indices.chunks(LOOPS)) {
            Lanes::new(group).run_to_end(group, portable);
            for (&j, (sim, _)) in indices.iter().zip(group.iter()) {
                results[j] = Some(sim.check_finite());
            }
        }
    }
    sims.iter_mut()
        .zip(outs.iter_mut())
        .zip(results)
        .map(|((sim, out), result)| result.unwrap_or_else(|| sim.run(sim.n_steps - sim.step, out).map(|_| ())))
        .collect()
}
