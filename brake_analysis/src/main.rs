use brake_controller::closed_loop::{run_scenario, LoopInputs};
use brake_controller::linear::analyse;
use brake_controller::{BrakeLoop, ControllerParams};
use brake_plant_sim::disturbance::Profile;
use brake_plant_sim::scenario::Scenario;
use brake_plant_sim::PlantParams;
fn main() {
    let area = std::f64::consts::PI * 0.01f64.powi(2);
    let mut lp = BrakeLoop::new(PlantParams::default(), ControllerParams::default()).unwrap();
    for (dy, dx) in [(-0.012, 0.0), (0.02, 0.0), (0.0, -0.01), (0.0, 0.01)] {
        let a0 = lp.plant().pose(0.0, 0.0).unwrap().alpha;
        let a = lp.plant().pose(dy, dx).unwrap().alpha;
        println!(
            "alpha0 {a0:.5} dy {dy} dx {dx}: {:.2} %",
            (a / a0 - 1.0) * 100.0
        );
    }
    for bar in [10.0, 50.0, 100.0] {
        let demand = bar * 1e5 * area;
        let r = analyse(&mut lp, &LoopInputs::constant(demand, 0.38)).unwrap();
        let op = r.operating_point;
        println!(
            "p_set {bar} bar: demand {demand:.1} N  p {:.2} bar y {:.2} um F_S {:.2} N err {:.3} %",
            op.pressure / 1e5,
            op.spool_position * 1e6,
            op.supporting_force,
            (op.supporting_force / demand - 1.0) * 100.0
        );
        println!(
            "  a3 {:.3e} a2 {:.3e} a1 {:.3e} a0 {:.3e} stable {} full {}",
            r.reduced.a3, r.reduced.a2, r.reduced.a1, r.reduced.a0, r.reduced_stable, r.full_stable
        );
        println!("  reduced poles {:?}", r.reduced_poles);
        println!("  full poles {:?}", r.full_poles);
        println!("  reduced margins {:?}", r.reduced_margins);
        println!("  full margins {:?}", r.full_margins);
    }
    {
        let mut s = lp.initial_state();
        let inp = LoopInputs::constant(1570.8, 0.38);
        let n = 500_000;
        let t0 = std::time::Instant::now();
        for _ in 0..n {
            s = lp.step(&s, &inp).unwrap();
        }
        let el = t0.elapsed().as_secs_f64();
        println!(
            "raw step: {:.1} ns/step -> {:.0}x real time at 20 us; F_S end {:.2}",
            el / n as f64 * 1e9,
            20e-6 * n as f64 / el,
            s.plant.pressure
        );
    }
    for (h, n) in [(20e-6, 4u32), (50e-6, 4), (100e-6, 4), (160e-6, 4)] {
        let steps = Profile::Steps {
            points: vec![
                [0.0, 0.0],
                [0.05, 314.16],
                [0.25, 1570.8],
                [0.45, 3141.6],
                [0.65, 1570.8],
                [0.85, 314.16],
                [1.05, 0.0],
            ],
        };
        let sc = Scenario::with_demand("steps", 1.2, steps, 0.38);
        let run = |h: f64, sub: u32| {
            let mut p = PlantParams::default();
            p.integration.step = h;
            p.integration.substeps = sub;
            let mut lp = BrakeLoop::new(p, ControllerParams::default()).unwrap();
            let s0 = lp.initial_state();
            run_scenario(&mut lp, &sc, s0).unwrap().0
        };
        let a = run(h, 1);
        let b = run(h, n);
        let mut worst: f64 = 0.0;
        let mut worst_rel: f64 = 0.0;
        for i in 0..a.len() {
            let d = (a.supporting_force[i] - b.supporting_force[i]).abs();
            worst = worst.max(d);
            if b.demand[i] > 100.0 {
                worst_rel = worst_rel.max(d / b.demand[i]);
            }
        }
        println!(
            "h {h}: max |dF_S| {worst:.3} N, max rel to demand {:.4} %",
            worst_rel * 100.0
        );
    }
    let steps = Profile::Steps {
        points: vec![
            [0.0, 0.0],
            [0.05, 314.16],
            [0.25, 1570.8],
            [0.45, 3141.6],
            [0.65, 1570.8],
            [0.85, 314.16],
            [1.05, 0.0],
        ],
    };
    let sc = Scenario::with_demand("steps", 1.25, steps, 0.38);
    let t0 = std::time::Instant::now();
    let s0 = lp.initial_state();
    let (tr, _) = run_scenario(&mut lp, &sc, s0).unwrap();
    let el = t0.elapsed().as_secs_f64();
    println!("sim 1.25 s in {el:.3} s: {:.0}x real time", 1.25 / el);
    for t in [
        0.049, 0.06, 0.07, 0.1, 0.24, 0.26, 0.3, 0.44, 0.5, 0.64, 0.84, 1.04, 1.1, 1.24,
    ] {
        let i = (t / 1e-3) as usize;
        println!(
            "t {t}: F_S {:.2} p {:.2} bar y {:.2} um x {:.3} mm",
            tr.supporting_force[i],
            tr.pressure[i] / 1e5,
            tr.spool_position[i] * 1e6,
            tr.piston_position[i] * 1e3
        );
    }
}
#[allow(dead_code)]
fn bench_steps() {}
