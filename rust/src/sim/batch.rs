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
//! With the state not kept and both maps modal, each loop runs the fused step, in its quiet
//! form for the open loop (no measurement, noise or control: `u` stays 0).
//!
//! The loops are handed out one at a time to `threads` workers (`std::thread::scope`); a loop
//! whose set-up or run fails gets its error (the others are unaffected), and a worker that
//! panics reports it for the loops it had not finished, so nothing panics across the caller.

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
    let next = AtomicUsize::new(0);
    let work = || loop {
        let j = next.fetch_add(1, Ordering::Relaxed);
        let Some(plant) = plants.get(j) else { break };
        let outcome = shared.run(template, plant, load, n_steps);
        if let Ok(mut slot) = slots[j].lock() {
            *slot = Some(outcome);
        }
    };
    std::thread::scope(|scope| {
        for _ in 0..threads.clamp(1, count.max(1)) {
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

    /// The closed (and open) loop of one plant.
    fn run(&self, template: &LoopSpec<'_>, plant: &BatchPlant<'_>, load: &Load, n_steps: u64) -> Result<Outcome> {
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
        let (count, closed) = metrics(simulator(&spec, &self.controller)?, &dims, n_steps)?;
        let open = match &self.open {
            Some(open) => {
                let spec = LoopSpec {
                    ak: open.ak.as_ref(),
                    bk: open.bk.as_ref(),
                    ck: open.ck.as_ref(),
                    dk: open.dk.as_ref(),
                    ..spec
                };
                Some(metrics(simulator(&spec, &open.dynamics)?, &dims, n_steps)?.1)
            }
            None => None,
        };
        Ok(Outcome { count, closed, open })
    }
}

/// Runs `sim` to the end, keeping running metrics: `(count, metrics)`.
fn metrics(mut sim: Simulator, dims: &Dims, n_steps: u64) -> Result<(usize, Running)> {
    let mut out = Samples { running: Some(Running::new(dims.rows_d, dims.m)), ..Samples::default() };
    sim.run(n_steps, &mut out)?;
    sim.finish(&mut out)?;
    let running = out.running.take().unwrap_or_default();
    Ok((out.count, running))
}
