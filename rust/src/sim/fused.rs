//! One fused step for a loop whose plant and controller both run in modal coordinates (or
//! whose controller has order 0, a static gain: then it has no slots, and with `D_K = 0`, the
//! open loop, the step is *quiet*: `u ≡ 0`, so unless `y` is kept the measurement, noise and
//! control are skipped).
//!
//! ```text
//!   yₖ = C̃ zₖ + nₖ,                 uₖ = sat(C̃_K z_{K,k} + D_K yₖ),
//!   zₖ₊₁ = Λ zₖ + Γ̃_u uₖ + f,        z_{K,k+1} = Λ_K z_{K,k} + Γ̃_K yₖ,
//!   kept every `decimate` steps:    (Ñ_d zₖ, Ñ_r zₖ, uₖ, yₖ)
//! ```
//!
//! (`C̃ = C V`, `C̃_K = C_K V_K`, `Ñ = N V` for the node maps `N`, `Λ`, `Γ̃ = V⁻¹Γ`:
//! [`super::modal`]; `f` the load term of the current load sample.) These are steps 1,
//! 2 and 4 of [`super`] and the same arithmetic as the general step loop's `evaluate`, `record` and `advance`,
//! in another summation order (so the two agree to rounding). What differs is the
//! layout: every map is stored so that one AVX2 register holds four outputs.
//!
//! * The dense maps (`C̃`, `[C̃_K D_K]`, the node maps) by groups of four rows, column
//!   after column ([`Columns`]): `out = Σⱼ (column j) · xⱼ`, four independent FMA
//!   chains over `j` and one broadcast of `xⱼ` each, instead of a dot product per row
//!   and a horizontal reduction.
//! * Each modal map by chunks of four slots ([`Chunks`]), a chunk's input columns next
//!   to each other: `z⁺ = d₁∘z + d₂∘z_partner + f + Σⱼ Γ̃_{·j} wⱼ` in one pass, the two
//!   halves in turn (partner chunk `c ± half` without a select), and for up to four
//!   inputs their broadcasts made once for all chunks.
//! * Samples are written straight into the reserved output buffers, or added to the running
//!   metrics ([`super::Running`]).
//!
//! On the paper loop (16 + 36 states) this takes the step from 848 to 650 instructions
//! (callgrind), 81 → 63 ns without recording and 152 → 132 ns with every sample kept.
//!
//! The work vectors keep the general loop's layout (`[z; u]` from 0, `[z_K; y]` from
//! `k0`), so the final sample, the state and the divergence check read them unchanged.

#![allow(clippy::needless_range_loop)] // index loops mirror the formulas

use super::modal::{Modal, CHUNK, GROUP};
use super::Xoshiro256;
use faer::MatRef;

/// Values per AVX2 register: four outputs, or the four slots of a modal chunk.
pub(super) const WIDTH: usize = 4;
const _: () = assert!(CHUNK == WIDTH);

/// A `rows × cols` map by groups of four rows: `data[g·cols + j]` holds rows
/// `4g..4g + 4` of column `j` (zero beyond `rows`).
#[derive(Debug, Clone)]
pub(super) struct Columns {
    pub(super) cols: usize,
    pub(super) groups: usize,
    pub(super) data: Vec<[f64; WIDTH]>,
}

impl Columns {
    fn new(m: MatRef<'_, f64>) -> Self {
        let (rows, cols) = (m.nrows(), m.ncols());
        let groups = rows.div_ceil(WIDTH);
        let data = (0..groups * cols)
            .map(|e| {
                let (g, j) = (e / cols, e % cols);
                std::array::from_fn(|l| if WIDTH * g + l < rows { m[(WIDTH * g + l, j)] } else { 0.0 })
            })
            .collect();
        Columns { cols, groups, data }
    }
}

/// A modal map by chunks of four slots: `d1[c]`, `d2[c]` and the input columns
/// `gamma[c·4·groups + j]` of chunk `c` (zero for `j ≥ inputs`), whose partner chunk is
/// `c ± half`.
#[derive(Debug, Clone)]
pub(super) struct Chunks {
    pub(super) half: usize,
    /// Groups of four inputs.
    pub(super) groups: usize,
    pub(super) d1: Vec<[f64; CHUNK]>,
    pub(super) d2: Vec<[f64; CHUNK]>,
    pub(super) gamma: Vec<[f64; CHUNK]>,
}

impl Chunks {
    /// The map of a controller of order 0 (no slots, `inputs` inputs).
    fn empty(inputs: usize) -> Self {
        Chunks { half: 0, groups: inputs.div_ceil(WIDTH), d1: vec![], d2: vec![], gamma: vec![] }
    }

    fn new(map: &Modal) -> Self {
        let count = map.len() / CHUNK;
        let (inputs, groups) = (map.inputs, map.inputs.div_ceil(WIDTH));
        let width = WIDTH * groups;
        let gamma = (0..count * width)
            .map(|e| {
                let (c, j) = (e / width, e % width);
                if j < inputs {
                    map.gamma[(j / GROUP) * count + c][j % GROUP]
                } else {
                    [0.0; CHUNK]
                }
            })
            .collect();
        Chunks { half: count / 2, groups, d1: map.d1.clone(), d2: map.d2.clone(), gamma }
    }
}

/// Where a group of node-map rows goes in a sample.
#[derive(Debug, Clone, Copy)]
enum Destination {
    /// Four displacements from this offset.
    Displacement(usize),
    /// Four rotations from this offset.
    Rotation(usize),
    /// Row by row (a group straddling the two, or the zero padding rows).
    Split,
}

/// The fused step of a modal/modal loop (see the module docs).
#[derive(Debug, Clone)]
pub struct Fused {
    pub(super) plant: Chunks,
    pub(super) controller: Chunks,
    pub(super) output: Columns,
    pub(super) control: Columns,
    pub(super) nodes: Columns,
    destinations: Vec<Destination>,
    /// `v_max` by groups of four (`+∞` in the padding lanes, whose values are 0).
    pub(super) limits: Vec<[f64; WIDTH]>,
    pub(super) ns: usize,
    pub(super) ks: usize,
    pub(super) k0: usize,
    pub(super) m: usize,
    pub(super) p: usize,
    pub(super) rows_d: usize,
    pub(super) rows_r: usize,
    pub(super) keep_voltage: bool,
    pub(super) keep_measured: bool,
    /// `u ≡ 0` (an order-0 controller with `D_K = 0`, e.g. the open loop) and `y` not kept:
    /// the measurement, noise and control part of the step is skipped.
    pub(super) quiet: bool,
}

/// The maps of a modal/modal loop in the running coordinates (all from the simulator's
/// setup): plant and controller modal forms (`None`: a controller of order 0, a static gain), `C̃` (`p × ns`), `[C̃_K D_K]`
/// (`m × (ks + p)`), the node maps (`rows_d + rows_r` rows, displacements first, `× ns`).
pub struct FusedSpec<'a> {
    pub plant: &'a Modal,
    pub controller: Option<&'a Modal>,
    pub output: MatRef<'a, f64>,
    pub control: MatRef<'a, f64>,
    pub nodes: MatRef<'a, f64>,
    pub rows_d: usize,
    pub rows_r: usize,
    pub v_max: &'a [f64],
    pub k0: usize,
    pub keep_voltage: bool,
    pub keep_measured: bool,
}

/// The mutable state one run segment works on.
pub struct Segment<'a> {
    pub work: &'a mut Vec<f64>,
    pub next: &'a mut Vec<f64>,
    pub load_term: &'a [f64],
    pub noise: &'a mut Option<(Xoshiro256, f64, f64)>,
    pub phase: &'a mut u64,
    pub decimate: u64,
    /// Room for one sample of the node maps (four values per group of rows).
    pub node_values: &'a mut [f64],
}

impl Fused {
    /// The fused form of a modal/modal loop. The work vectors must have room for four
    /// values of `u` after the plant slots and of `y` after the controller slots, in
    /// whole groups (the simulator pads both segments to multiples of 8).
    pub fn new(spec: &FusedSpec<'_>) -> Self {
        let (m, p) = (spec.control.nrows(), spec.output.nrows());
        let nodes = Columns::new(spec.nodes);
        let rows = spec.rows_d + spec.rows_r;
        let destinations = (0..nodes.groups)
            .map(|g| {
                let (first, last) = (WIDTH * g, WIDTH * g + WIDTH);
                if last <= spec.rows_d {
                    Destination::Displacement(first)
                } else if first >= spec.rows_d && last <= rows {
                    Destination::Rotation(first - spec.rows_d)
                } else {
                    Destination::Split
                }
            })
            .collect();
        let limits = (0..m.div_ceil(WIDTH))
            .map(|g| std::array::from_fn(|l| spec.v_max.get(WIDTH * g + l).copied().unwrap_or(f64::INFINITY)))
            .collect();
        let controller = spec.controller.map_or_else(|| Chunks::empty(p), Chunks::new);
        let quiet = controller.half == 0
            && !spec.keep_measured
            && (0..m).all(|i| (0..spec.control.ncols()).all(|j| spec.control[(i, j)] == 0.0));
        Fused {
            plant: Chunks::new(spec.plant),
            controller,
            output: Columns::new(spec.output),
            control: Columns::new(spec.control),
            nodes,
            destinations,
            limits,
            ns: spec.plant.len(),
            ks: spec.controller.map_or(0, Modal::len),
            k0: spec.k0,
            m,
            p,
            rows_d: spec.rows_d,
            rows_r: spec.rows_r,
            keep_voltage: spec.keep_voltage,
            keep_measured: spec.keep_measured,
            quiet,
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use super::{Chunks, Columns, Destination, Fused, Segment, WIDTH};
    use crate::sim::simulator::kept_samples;
    use crate::sim::spec::Running;
    use crate::sim::Samples;
    use std::arch::x86_64::{
        __m256d, _mm256_add_pd, _mm256_broadcast_sd, _mm256_fmadd_pd, _mm256_loadu_pd, _mm256_max_pd, _mm256_min_pd,
        _mm256_mul_pd, _mm256_setzero_pd, _mm256_storeu_pd, _mm256_sub_pd,
    };

    /// `out[4g..4g + 4] = Σⱼ column(g, j)·x[j]` for every group `g`.
    ///
    /// # Safety
    /// AVX2 + FMA; `x` readable for `cols` values, `out` writable for `4·groups`.
    #[inline(always)]
    unsafe fn apply(map: &Columns, x: *const f64, out: *mut f64) {
        let n = map.cols;
        // SAFETY: column j of group g is data[g·n + j], inside `data` (groups·n entries);
        // the caller guarantees the ranges of `x` and `out`.
        unsafe {
            for g in 0..map.groups {
                let col = map.data.as_ptr().add(g * n).cast::<f64>();
                let term = |j: usize| (_mm256_loadu_pd(col.add(WIDTH * j)), _mm256_broadcast_sd(&*x.add(j)));
                let (mut a0, mut a1, mut a2, mut a3) =
                    (_mm256_setzero_pd(), _mm256_setzero_pd(), _mm256_setzero_pd(), _mm256_setzero_pd());
                let mut j = 0;
                while j + 4 <= n {
                    let (c0, x0) = term(j);
                    let (c1, x1) = term(j + 1);
                    let (c2, x2) = term(j + 2);
                    let (c3, x3) = term(j + 3);
                    a0 = _mm256_fmadd_pd(c0, x0, a0);
                    a1 = _mm256_fmadd_pd(c1, x1, a1);
                    a2 = _mm256_fmadd_pd(c2, x2, a2);
                    a3 = _mm256_fmadd_pd(c3, x3, a3);
                    j += 4;
                }
                while j < n {
                    let (c0, x0) = term(j);
                    a0 = _mm256_fmadd_pd(c0, x0, a0);
                    j += 1;
                }
                let sum = _mm256_add_pd(_mm256_add_pd(a0, a1), _mm256_add_pd(a2, a3));
                _mm256_storeu_pd(out.add(WIDTH * g), sum);
            }
        }
    }

    /// `out = d₁∘z + d₂∘z_partner (+ f) + Σⱼ Γ̃_{·j} w[j]`, chunk by chunk.
    ///
    /// # Safety
    /// AVX2 + FMA; `z`, `f` (if `LOAD`) readable and `out` writable for the map's slots,
    /// `w` readable for its inputs; `out` must not overlap `z`.
    #[inline(always)]
    unsafe fn advance<const LOAD: bool>(map: &Chunks, z: *const f64, w: *const f64, f: *const f64, out: *mut f64) {
        let h = map.half;
        // SAFETY: chunk c < 2h covers slots 4c..4c + 4 of z, f and out; its input columns
        // are gamma[4c·groups..4(c + 1)·groups]; the caller guarantees the ranges (`w`
        // readable for 4·groups values).
        unsafe {
            if map.groups == 1 {
                // Up to four inputs (the paper's loop): their broadcasts serve every chunk.
                let wv = [0, 1, 2, 3].map(|j| _mm256_broadcast_sd(&*w.add(j)));
                for (first, partner) in [(0, h), (h, 0)] {
                    for c in first..first + h {
                        let col = map.gamma.as_ptr().add(WIDTH * c).cast::<f64>();
                        let mut acc = chunk_dynamics::<LOAD>(map, c, partner + c - first, z, f);
                        let t0 = _mm256_mul_pd(_mm256_loadu_pd(col), wv[0]);
                        let t1 = _mm256_mul_pd(_mm256_loadu_pd(col.add(WIDTH)), wv[1]);
                        let t0 = _mm256_fmadd_pd(_mm256_loadu_pd(col.add(2 * WIDTH)), wv[2], t0);
                        let t1 = _mm256_fmadd_pd(_mm256_loadu_pd(col.add(3 * WIDTH)), wv[3], t1);
                        acc = _mm256_add_pd(acc, _mm256_add_pd(t0, t1));
                        _mm256_storeu_pd(out.add(WIDTH * c), acc);
                    }
                }
                return;
            }
            let groups = map.groups;
            for (first, partner) in [(0, h), (h, 0)] {
                for c in first..first + h {
                    let mut acc = chunk_dynamics::<LOAD>(map, c, partner + c - first, z, f);
                    let gamma = map.gamma.as_ptr().add(WIDTH * groups * c).cast::<f64>();
                    for g in 0..groups {
                        let (wj, col) = (w.add(WIDTH * g), gamma.add(WIDTH * WIDTH * g));
                        for j in 0..WIDTH {
                            let wb = _mm256_broadcast_sd(&*wj.add(j));
                            acc = _mm256_fmadd_pd(_mm256_loadu_pd(col.add(WIDTH * j)), wb, acc);
                        }
                    }
                    _mm256_storeu_pd(out.add(WIDTH * c), acc);
                }
            }
        }
    }

    /// `d₁∘z + d₂∘z_partner (+ f)` of chunk `c` (partner chunk `partner`).
    ///
    /// # Safety
    /// As [`advance`].
    #[inline(always)]
    unsafe fn chunk_dynamics<const LOAD: bool>(
        map: &Chunks,
        c: usize,
        partner: usize,
        z: *const f64,
        f: *const f64,
    ) -> __m256d {
        // SAFETY: c and partner are chunks of the map (the caller's loop bounds).
        unsafe {
            let start = if LOAD { _mm256_loadu_pd(f.add(WIDTH * c)) } else { _mm256_setzero_pd() };
            let d1 = map.d1.as_ptr().add(c).cast::<f64>();
            let d2 = map.d2.as_ptr().add(c).cast::<f64>();
            let own = _mm256_fmadd_pd(_mm256_loadu_pd(d1), _mm256_loadu_pd(z.add(WIDTH * c)), start);
            _mm256_fmadd_pd(_mm256_loadu_pd(d2), _mm256_loadu_pd(z.add(WIDTH * partner)), own)
        }
    }

    /// `sat(v) = min(max(v, −v_max), v_max)` lane by lane; a NaN passes through (the
    /// second operand of `max`/`min` is returned when one is NaN), so a diverging loop
    /// is still reported.
    #[inline(always)]
    unsafe fn saturate(v: __m256d, limit: &[f64; WIDTH]) -> __m256d {
        // SAFETY: AVX2 (the caller's contract); `limit` holds four values.
        unsafe {
            let hi = _mm256_loadu_pd(limit.as_ptr());
            let lo = _mm256_sub_pd(_mm256_setzero_pd(), hi);
            _mm256_min_pd(hi, _mm256_max_pd(lo, v))
        }
    }

    /// Output cursors for the samples of one segment (raw, into reserved capacity).
    struct Cursors {
        displacement: *mut f64,
        rotation: *mut f64,
        voltage: *mut f64,
        measured: *mut f64,
    }

    /// Where a segment's kept samples go: straight into the reserved output buffers, or
    /// into running metrics.
    trait Recorder {
        /// Takes the sample of the work vector `cur`.
        ///
        /// # Safety
        /// As [`Fused::run_segment`]; `nodes` holds `4·groups` values.
        unsafe fn take(&mut self, fused: &Fused, cur: *const f64, nodes: &mut [f64]);
    }

    impl Recorder for Cursors {
        #[inline(always)]
        unsafe fn take(&mut self, fused: &Fused, cur: *const f64, nodes: &mut [f64]) {
            // SAFETY: the caller's contract.
            unsafe { fused.record(cur, self, nodes) }
        }
    }

    impl Recorder for Running {
        #[inline(always)]
        unsafe fn take(&mut self, fused: &Fused, cur: *const f64, nodes: &mut [f64]) {
            // SAFETY: the caller's contract: `u` at cur[ns..ns + m].
            unsafe {
                apply(&fused.nodes, cur, nodes.as_mut_ptr());
                self.add(&nodes[..fused.rows_d], std::slice::from_raw_parts(cur.add(fused.ns), fused.m));
            }
        }
    }

    impl Fused {
        /// Runs `steps` steps with the load term fixed (see [`super`]), appending the
        /// kept samples to `out` (or adding them to its running metrics).
        ///
        /// # Safety
        /// The CPU must support AVX2 and FMA, and the work vectors must have the layout
        /// this form was made for ([`Fused::new`]). (Lengths are checked: a short work
        /// vector or load term panics before any access.)
        #[inline(always)]
        pub unsafe fn run_segment(&self, steps: u64, seg: Segment<'_>, out: &mut Samples) {
            let (ns, ks, k0, m, p) = (self.ns, self.ks, self.k0, self.m, self.p);
            let needed = (ns + WIDTH * m.div_ceil(WIDTH)).max(k0 + ks + WIDTH * p.div_ceil(WIDTH));
            assert!(seg.work.len() >= needed && seg.next.len() >= needed && seg.load_term.len() >= ns);
            assert!(k0 >= ns + WIDTH * m.div_ceil(WIDTH) && seg.node_values.len() >= WIDTH * self.nodes.groups);
            // At most the samples `Simulator::run` reserved room for (so they fit in memory).
            let kept = kept_samples(*seg.phase, steps, seg.decimate) as usize;
            out.count += kept;
            if let Some(running) = out.running.as_mut() {
                assert!(running.sum_squares.len() <= WIDTH * self.nodes.groups && running.peak_voltage.len() <= m);
                // SAFETY: the caller's contract and the checks above.
                unsafe { self.steps(steps, seg, running) };
                return;
            }
            let (rows_d, rows_r) = (self.rows_d, self.rows_r);
            let (wv, wy) = (if self.keep_voltage { m } else { 0 }, if self.keep_measured { p } else { 0 });
            out.displacement.reserve(kept * rows_d);
            out.rotation.reserve(kept * rows_r);
            out.voltage.reserve(kept * wv);
            out.measured.reserve(kept * wy);
            let end = |v: &mut Vec<f64>| {
                // SAFETY: `len` is within the allocation (one past the end at most).
                unsafe { v.as_mut_ptr().add(v.len()) }
            };
            let mut at = Cursors {
                displacement: end(&mut out.displacement),
                rotation: end(&mut out.rotation),
                voltage: end(&mut out.voltage),
                measured: end(&mut out.measured),
            };
            // SAFETY: the sample cursors advance by one sample per kept step, `kept` samples
            // in all, within the capacity reserved above, which the lengths then cover.
            unsafe {
                self.steps(steps, seg, &mut at);
                out.displacement.set_len(out.displacement.len() + kept * rows_d);
                out.rotation.set_len(out.rotation.len() + kept * rows_r);
                out.voltage.set_len(out.voltage.len() + kept * wv);
                out.measured.set_len(out.measured.len() + kept * wy);
            }
        }

        /// The step loop of [`Fused::run_segment`], each kept sample to `recorder`.
        ///
        /// # Safety
        /// As [`Fused::run_segment`], whose checks it relies on.
        #[inline(always)]
        unsafe fn steps<R: Recorder>(&self, steps: u64, seg: Segment<'_>, recorder: &mut R) {
            let Segment { work, next, load_term, noise, phase, decimate, node_values } = seg;
            let (ns, ks, k0, p) = (self.ns, self.ks, self.k0, self.p);
            let mut cur = work.as_mut_ptr();
            let mut nxt = next.as_mut_ptr();
            let f = load_term.as_ptr();
            let mut phase_now = *phase;
            // The generator in locals for the segment (written back after it): through the
            // `&mut` its state went to memory and back at every draw.
            let mut rng_now = noise.clone();
            // SAFETY: every access below is within the lengths `run_segment` checked: z at
            // cur[..ns], u at cur[ns..ns + 4⌈m/4⌉], z_K at cur[k0..k0 + ks], y at cur[k0 + ks..k0
            // + ks + 4⌈p/4⌉]. A quiet loop never writes u, which stays 0 in both vectors.
            unsafe {
                for _ in 0..steps {
                    let (u, zk, y) = (cur.add(ns), cur.add(k0), cur.add(k0 + ks));
                    if !self.quiet {
                        apply(&self.output, cur, y);
                        if let Some((rng, rel, abs)) = rng_now.as_mut() {
                            for i in 0..p {
                                let clean = *y.add(i);
                                *y.add(i) = clean + rng.noise(*rel, *abs, clean);
                            }
                        }
                        apply(&self.control, zk, u);
                        for (g, limit) in self.limits.iter().enumerate() {
                            let v = _mm256_loadu_pd(u.add(WIDTH * g));
                            _mm256_storeu_pd(u.add(WIDTH * g), saturate(v, limit));
                        }
                    }
                    if phase_now == 0 {
                        recorder.take(self, cur, node_values);
                    }
                    advance::<true>(&self.plant, cur, u, f, nxt);
                    if ks > 0 {
                        advance::<false>(&self.controller, zk, y, f, nxt.add(k0));
                    }
                    std::mem::swap(&mut cur, &mut nxt);
                    phase_now += 1;
                    if phase_now == decimate {
                        phase_now = 0;
                    }
                }
            }
            *phase = phase_now;
            *noise = rng_now;
            if steps % 2 == 1 {
                std::mem::swap(work, next);
            }
        }

        /// Writes the sample of the work vector `cur` at the cursors and advances them.
        ///
        /// # Safety
        /// As [`Fused::run_segment`]; `nodes` holds `4·groups` values.
        #[inline(always)]
        unsafe fn record(&self, cur: *const f64, at: &mut Cursors, nodes: &mut [f64]) {
            let (rows_d, rows_r, m, p) = (self.rows_d, self.rows_r, self.m, self.p);
            // SAFETY: see `run_segment`: each cursor has room for this sample.
            unsafe {
                apply(&self.nodes, cur, nodes.as_mut_ptr());
                for (g, dest) in self.destinations.iter().enumerate() {
                    let v = _mm256_loadu_pd(nodes.as_ptr().add(WIDTH * g));
                    match *dest {
                        Destination::Displacement(i) => _mm256_storeu_pd(at.displacement.add(i), v),
                        Destination::Rotation(i) => _mm256_storeu_pd(at.rotation.add(i), v),
                        Destination::Split => {
                            for l in 0..WIDTH {
                                let r = WIDTH * g + l;
                                if r < rows_d {
                                    *at.displacement.add(r) = nodes[r];
                                } else if r < rows_d + rows_r {
                                    *at.rotation.add(r - rows_d) = nodes[r];
                                }
                            }
                        }
                    }
                }
                at.displacement = at.displacement.add(rows_d);
                at.rotation = at.rotation.add(rows_r);
                if self.keep_voltage {
                    copy(cur.add(self.ns), at.voltage, m);
                    at.voltage = at.voltage.add(m);
                }
                if self.keep_measured {
                    copy(cur.add(self.k0 + self.ks), at.measured, p);
                    at.measured = at.measured.add(p);
                }
            }
        }
    }

    /// `len` values from `src` to `dst`: one register for the common four.
    #[inline(always)]
    unsafe fn copy(src: *const f64, dst: *mut f64, len: usize) {
        // SAFETY: the caller guarantees both ranges.
        unsafe {
            if len == WIDTH {
                _mm256_storeu_pd(dst, _mm256_loadu_pd(src));
            } else {
                std::ptr::copy_nonoverlapping(src, dst, len);
            }
        }
    }
}
