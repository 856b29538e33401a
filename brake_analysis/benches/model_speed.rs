//! Speed of the pure model: one plant step, one controller step, one coupled loop step
//! and one simulated second, all at the default 50 us step from the 50 bar operating point.
//! "x real time" = 1 s / median time of `simulated_second`.
//!
//! Run: `cargo bench -p brake_analysis --bench model_speed`

use brake_analysis::experiments::Setup;
use brake_controller::closed_loop::LoopInputs;
use brake_controller::linear::operating_point;
use brake_controller::valve::{ControlMode, Feedback, ValveController};
use brake_plant_sim::plant::{Plant, PlantInputs};
use criterion::{black_box, criterion_group, criterion_main, Criterion};
use std::time::Duration;

fn model_speed(c: &mut Criterion) {
    let setup = Setup::default();
    let mut lp = setup.build(ControlMode::Hydromechanical).unwrap();
    let base = LoopInputs::constant(setup.demand_for_bar(50.0), setup.mu0);
    let op = operating_point(&mut lp, &base).unwrap();
    let start = op.state(&lp);
    let dt = lp.step_period();

    let plant = Plant::new(setup.plant.clone()).unwrap();
    let pose = plant.pose(0.0, 0.0).unwrap();
    let u = PlantInputs {
        spool_position: op.spool_position,
        ..PlantInputs::default()
    };
    c.bench_function("plant_step", |b| {
        b.iter(|| plant.step(black_box(&start.plant), black_box(&u), &pose))
    });

    let mut valve = ValveController::new(setup.controller.clone()).unwrap();
    let fb = Feedback {
        supporting_force: op.supporting_force,
        pressure: op.pressure,
    };
    c.bench_function("controller_step", |b| {
        b.iter(|| valve.step(black_box(base.demand), black_box(&fb), dt, 1))
    });

    c.bench_function("loop_step", |b| {
        b.iter(|| lp.step(black_box(&start), black_box(&base)).unwrap())
    });

    let steps = (1.0 / dt).round() as usize;
    let mut g = c.benchmark_group("simulated_second");
    g.sample_size(20).measurement_time(Duration::from_secs(6));
    g.bench_function("loop_1s_at_50us", |b| {
        b.iter(|| {
            let mut s = start;
            for k in 0..steps {
                let demand = base.demand + if k % 2000 < 1000 { 50.0 } else { -50.0 };
                s = lp.step(&s, &LoopInputs { demand, ..base }).unwrap();
            }
            s
        })
    });
    g.finish();
}

criterion_group!(benches, model_speed);
criterion_main!(benches);
