//! Many loops that share a controller and a load, each with its own plant, in one call,
//! across threads, keeping running metrics instead of the samples:
//!
//! ```text
//!   loop j:   ẋ = A_j x + B_j u + G_j d,   y = C_j x + n,   u = sat(C_K x_K + D_K y)   (the shared K),
//!   kept:     Σₖ sₖ², maxₖ |sₖ|   for s = N_j x  (the rows of loop j's metric map),   maxₖ |uₖ|,
//! ```
//!
//! over the samples `k = 0..=n_steps` of the run, optionally also for the open loop
//! (`u ≡ 0`) of the same plant. Each loop is exactly what [`super::simulate`] runs for it
//! (the same set-up and step), so its metrics are those of the kept history to rounding
//! (see [`Running`]). What is shared is computed once: the controller's one-step map and
//! its modal form for the batch, the plant's for the closed and the open loop of a sample.
//! With the state not kept and both maps modal, the closed loops of a group of samples run
//! side by side in the SIMD lanes (module `lanes`: each lane the fused step of its own loop,
//! bit for bit), and so do their open loops, in the quiet form (no measurement, noise or
//! control: `u` stays 0); a loop that cannot share the lanes (a dense map) runs alone.
//!
//! The samples are handed out in groups of up to `LOOPS` (eight; fewer when that leaves a worker
//! idle) to `threads` workers (`std::thread::scope`); a loop whose set-up or run fails gets
//! its error (the others are unaffected), and a worker that panics reports it for the loops
//! it had not finished, so nothing panics across the caller.

use super::lanes::{self, LOOPS};
use super::simulator::{Prepared, Simulator};
use super::spec::{Dims, Load, LoopSpec, Method, OutputSpec, Running, Samples};
use super::step::Dynamics;
use crate::error::{Error, Result};
use faer::{Mat, MatRef};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// One loop of a batch: its plant `[A, B, G, C]` and its metric map (rows × n).
#[derive(Debug, Clone, Copy)]
pub struct BatchPlant<'a> {
    pub plant: [MatRef<'a, f64>; 4],
    pub metric_map: MatRef<'a, f64>,
}

impl BatchPlant<'_> {
    /// The loop of this plant with the controller of `template`, and what it keeps.
    fn spec<'s>(&'s self, template: &LoopSpec<'s>, empty: &'s Mat<f64>) -> (LoopSpec<'s>, OutputSpec<'s>) {
        let [a, b, g, c] = self.plant;
        let outputs = OutputSpec {
            displacement_map: self.metric_map,
            rotation_map: empty.as_ref(),
            voltage: false,
            measured: false,
            state: false,
            decimate: 1,
        };
        (LoopSpec { a, b, g, c, ..*template }, outputs)
    }

    /// The checks of [`Simulator::new`] on this plant's closed loop.
    fn check(&self, template: &LoopSpec<'_>, load: &Load, n_steps: u64) -> Result<Dims> {
        let empty = Mat::<f64>::zeros(0, self.plant[0].nrows());
        let (spec, outputs) = self.spec(template, &empty);
        Dims::check(&spec, load, &outputs, n_steps, None, None)
    }
}

/// The metrics of one loop of a batch.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// Samples accumulated (`n_steps + 1`).
    pub count: usize,
    /// The closed loop's.
    pub closed: Running,
    /// The open loop's (`u ≡ 0`), when asked.
    pub open: Option<Running>,
}

/// The loops of `plants`, each closed with the controller of `template` (whose plant
/// matrices are ignored) under `load` for `n_steps` steps, on `threads` workers; with
/// `open_loop`, each plant's open loop as well. One result per plant, in order.
///
/// # Errors
/// The whole call fails when the first loop's arguments do not pass the checks of
/// [`Simulator::new`] (shapes, limits, noise, the load's coverage: [`Error::InvalidInput`]
/// naming the argument), when the result list cannot be allocated ([`Error::InvalidInput`],
/// argument `plants`) or when the shared controller cannot be discretised; each loop's own
/// failures (as [`super::simulate`]'s) are in its entry.
pub fn simulate_batch(
    template: &LoopSpec<'_>,
    plants: &[BatchPlant<'_>],
    load: &Load,
    n_steps: u64,
    open_loop: bool,
    threads: usize,
) -> Result<Vec<Result<Outcome>>> {
    let count = plants.len();
    let mut slots: Vec<Mutex<Option<Result<Outcome>>>> = Vec::new();
    if slots.try_reserve_exact(count).is_err() {
        return Err(Error::input("plants", format!("{count} loops are more than can be allocated")));
    }
    slots.extend((0..count).map(|_| Mutex::new(None)));
    if let Some(first) = plants.first() {
        first.check(template, load, n_steps)?;
    }
    let shared = Shared::new(template, plants.first(), open_loop)?;
    // Groups of loops that fill the lanes of one side-by-side run, small enough that every
    // worker gets some.
    let workers = threads.clamp(1, count.max(1));
    let group = count.div_ceil(workers).clamp(1, LOOPS);
    let next = AtomicUsize::new(0);
    let work = || loop {
        let start = next.fetch_add(1, Ordering::Relaxed).saturating_mul(group);
        let Some(members) = plants.get(start..(start + group).min(count)).filter(|m| !m.is_empty()) else { break };
        let outcomes = shared.run(template, members, load, n_steps);
        for (slot, outcome) in slots[start..].iter().zip(outcomes) {
            if let Ok(mut slot) = slot.lock() {
                *slot = Some(outcome);
            }
        }
    };
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(work);
        }
    });
    Ok(slots
        .into_iter()
        .map(|slot| {
            slot.into_inner()
                .ok()
                .flatten()
                .unwrap_or_else(|| Err(Error::Numerical("the worker thread running this loop panicked".into())))
        })
        .collect())
}

/// What the loops of a batch share: the controller's maps (ZOH; RK4 loops are set up one
/// by one, with their stability check) and the open loop's order-0 controller.
struct Shared {
    controller: Option<Dynamics>,
    open: Option<OpenLoop>,
}

/// The open loop's controller: order 0, `D_K = 0`.
struct OpenLoop {
    ak: Mat<f64>,
    bk: Mat<f64>,
    ck: Mat<f64>,
    dk: Mat<f64>,
    dynamics: Option<Dynamics>,
}

impl Shared {
    fn new(template: &LoopSpec<'_>, first: Option<&BatchPlant<'_>>, open_loop: bool) -> Result<Self> {
        let zoh = template.method == Method::Zoh;
        let controller = if zoh { Some(Prepared::exact_controller(template)?) } else { None };
        let open = match (open_loop, first) {
            (true, Some(first)) => {
                let (m, p) = (first.plant[1].ncols(), first.plant[3].nrows());
                let (ak, bk, ck, dk) = (Mat::zeros(0, 0), Mat::zeros(0, p), Mat::zeros(m, 0), Mat::zeros(m, p));
                let spec = LoopSpec { ak: ak.as_ref(), bk: bk.as_ref(), ck: ck.as_ref(), dk: dk.as_ref(), ..*template };
                let dynamics = if zoh { Some(Prepared::exact_controller(&spec)?) } else { None };
                Some(OpenLoop { ak, bk, ck, dk, dynamics })
            }
            _ => None,
        };
        Ok(Shared { controller, open })
    }

    /// The closed (and open) loops of `plants`, side by side where they can share the lanes.
    fn run(
        &self,
        template: &LoopSpec<'_>,
        plants: &[BatchPlant<'_>],
        load: &Load,
        n_steps: u64,
    ) -> Vec<Result<Outcome>> {
        let mut outcomes: Vec<Result<Outcome>> = Vec::with_capacity(plants.len());
        let (mut closed, mut open) = (Loops::default(), Loops::default());
        for (j, plant) in plants.iter().enumerate() {
            match self.simulators(template, plant, load, n_steps) {
                Ok((dims, closed_loop, open_loop)) => {
                    closed.push(j, closed_loop, &dims);
                    if let Some(open_loop) = open_loop {
                        open.push(j, open_loop, &dims);
                    }
                    outcomes.push(Ok(Outcome { count: 0, closed: Running::default(), open: None }));
                }
                Err(error) => outcomes.push(Err(error)),
            }
        }
        for (j, result) in closed.finish() {
            if let Ok(outcome) = &mut outcomes[j] {
                match result {
                    Ok((count, running)) => (outcome.count, outcome.closed) = (count, running),
                    Err(error) => outcomes[j] = Err(error),
                }
            }
        }
        for (j, result) in open.finish() {
            if let Ok(outcome) = &mut outcomes[j] {
                match result {
                    Ok((_, running)) => outcome.open = Some(running),
                    Err(error) => outcomes[j] = Err(error),
                }
            }
        }
        outcomes
    }

    /// The closed loop of one plant, and its open loop when asked, ready to run.
    fn simulators(
        &self,
        template: &LoopSpec<'_>,
        plant: &BatchPlant<'_>,
        load: &Load,
        n_steps: u64,
    ) -> Result<(Dims, Simulator, Option<Simulator>)> {
        let empty = Mat::<f64>::zeros(0, plant.plant[0].nrows());
        let (spec, outputs) = plant.spec(template, &empty);
        let dims = Dims::check(&spec, load, &outputs, n_steps, None, None)?;
        let shared_plant = match self.controller {
            Some(_) => Some(Prepared::exact_plant(&spec, &dims)?),
            None => None,
        };
        let simulator = |spec: &LoopSpec<'_>, controller: &Option<Dynamics>| -> Result<Simulator> {
            match (&shared_plant, controller) {
                (Some((plant, gamma_d)), Some(controller)) => {
                    let dims = Dims::check(spec, load, &outputs, n_steps, None, None)?;
                    let prepared =
                        Prepared { plant: plant.clone(), controller: controller.clone(), gamma_d: gamma_d.clone() };
                    Ok(Simulator::from_prepared(spec, load.clone(), &outputs, n_steps, (None, None), &dims, prepared))
                }
                _ => Simulator::new(spec, load.clone(), &outputs, n_steps, None, None),
            }
        };
        let closed = simulator(&spec, &self.controller)?;
        let open = match &self.open {
            Some(open) => {
                let spec = LoopSpec {
                    ak: open.ak.as_ref(),
                    bk: open.bk.as_ref(),
                    ck: open.ck.as_ref(),
                    dk: open.dk.as_ref(),
                    ..spec
                };
                Some(simulator(&spec, &open.dynamics)?)
            }
            None => None,
        };
        Ok((dims, closed, open))
    }
}

/// Loops of a group to run together: their index in the group, simulator and samples.
#[derive(Default)]
struct Loops {
    index: Vec<usize>,
    sims: Vec<Simulator>,
    outs: Vec<Samples>,
}

impl Loops {
    fn push(&mut self, j: usize, sim: Simulator, dims: &Dims) {
        self.index.push(j);
        self.sims.push(sim);
        self.outs.push(Samples { running: Some(Running::new(dims.rows_d, dims.m)), ..Samples::default() });
    }

    /// Runs every loop to the end (side by side where they can: [`lanes::run_all`]) and takes
    /// its final sample: `(index, (count, metrics))` for each.
    fn finish(mut self) -> impl Iterator<Item = (usize, Result<(usize, Running)>)> {
        let results = lanes::run_all(&mut self.sims, &mut self.outs, false);
        let loops = self.sims.into_iter().zip(self.outs).zip(results);
        self.index.into_iter().zip(loops).map(|(j, ((mut sim, mut out), result))| {
            let metrics = result.and_then(|()| sim.finish(&mut out)).map(|()| {
                let running = out.running.take().unwrap_or_default();
                (out.count, running)
            });
            (j, metrics)
        })
    }
}
