//! A container's loop: many composed units ([`crate::plant::PlantCore::composed`]) stepped
//! by one thread on one real-time deadline, their inputs and outputs tagged with the
//! unit's index in the thread's share. A container runs several of these loops (one per
//! core by default), each on its own units, all on the same period.
//!
//! A unit whose model diverges is reported and stops; the others go on (one caliper's
//! fault must not take the train's other brakes with it).

use crate::plant::{
    catch_up, end_ns, take, InProcessValve, PlantCore, PlantInput, PlantLoopIo, PlantNodeConfig,
    PlantOutput, PlantSummary, IDLE,
};
use brake_node::diagnostics::{Diagnostic, Level};
use brake_node::driver::{LoopIo, Pace, Period, Taken, UnitView};

/// The loop's view of the units' I/O: inputs and outputs with the unit they belong to.
pub type UnitsLoopIo<'a> = dyn LoopIo<(usize, PlantInput), (usize, PlantOutput)> + 'a;

/// Runs `units` composed units of `cfg` and `valve` in real time on the wall clock until
/// `node.duration` has passed (0: until the I/O closes): at each period, the inputs that
/// arrived go to their units, then every unit publishes (when due) and steps, by as many
/// periods as passed since the last tick. The ticker spins the last `spin_ns` before each
/// deadline. Returns the
/// units' summaries, in order.
pub fn drive_units(
    cfg: &PlantNodeConfig,
    valve: &InProcessValve,
    units: usize,
    io: &mut UnitsLoopIo<'_>,
    wall_clock: fn() -> i64,
    spin_ns: i64,
) -> anyhow::Result<Vec<PlantSummary>> {
    let mut cores = (0..units)
        .map(|_| PlantCore::composed(cfg, valve.clone()))
        .collect::<Result<Vec<_>, _>>()?;
    let mut stopped = vec![false; units];
    let dt_ns = brake_node::timing::nanos_of_secs(cfg.integration.step);
    let end = end_ns(cfg);
    let mut pace = Pace::new(dt_ns, spin_ns, false);
    let mut buf = Vec::with_capacity(64);
    let t0 = wall_clock();
    let mut failed = None;
    // Every way out passes the timing line: a stop comes mostly while the loop emits.
    'run: loop {
        if end.is_some_and(|e| wall_clock() - t0 >= e) {
            break;
        }
        let period = pace.next(io, &mut buf, IDLE, wall_clock, |io, (u, input), now| {
            let Some(core) = cores.get_mut(u) else {
                return Taken::Taken;
            };
            let mut view = UnitView { io, unit: u };
            match take(core, &mut view as &mut PlantLoopIo<'_>, input, now.ns()) {
                Ok(()) => Taken::Taken,
                Err(e) => {
                    failed = Some(e);
                    Taken::Stop
                }
            }
        });
        // The periods a late tick skipped are integrated with the next (the units' valves
        // are in-process): every unit's sim time keeps wall time on a loaded host.
        let (t_ns, periods) = match period {
            Period::Closed => break,
            Period::NotYet => continue,
            Period::Due {
                now_ns,
                periods,
                missed,
                ..
            } => (now_ns, periods.max(1) + catch_up(missed)),
        };
        for (u, core) in cores.iter_mut().enumerate() {
            if stopped[u] {
                continue;
            }
            let published = core.publish(t_ns)?;
            if core.publish_due() && !io.emit((u, published)) {
                break 'run;
            }
            if let Err(e) = core.step(periods) {
                stopped[u] = true;
                let message = format!("unit stopped: its model failed: {e}");
                tracing::error!(unit = u, "{message}");
                if !io.emit((
                    u,
                    PlantOutput::Diagnostic(Diagnostic::new(Level::Error, message)),
                )) {
                    break 'run;
                }
            }
        }
    }
    tracing::info!(
        units,
        steps = cores.first().map_or(0, PlantCore::steps),
        missed_periods = pace.wall_missed(),
        "real-time container loop timing"
    );
    if let Some(e) = failed {
        return Err(e);
    }
    Ok(summaries(&cores))
}

fn summaries(cores: &[PlantCore]) -> Vec<PlantSummary> {
    cores.iter().map(PlantCore::summary).collect()
}
