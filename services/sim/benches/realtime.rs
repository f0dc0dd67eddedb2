//! Real-time factor of the simulator: one snake, and 64 snakes in one process.
//!
//! `cargo bench -p srs-sim --bench realtime` (release profile). Prints a table.

use srs_sim::{GaitParams, Sim, SimParams};
use std::f32::consts::FRAC_PI_2;
use std::hint::black_box;
use std::time::Instant;

const DT: f64 = 1e-3;

/// CPU time of the calling thread [s]: unlike wall time it does not count the
/// time other processes on this shared machine hold the core.
fn thread_cpu_s() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc == 0 {
        ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
    } else {
        f64::NAN
    }
}

/// Steps `sims` for `sim_s` seconds each, refreshing the command every 50 ms
/// like the sim service does; returns (wall, thread CPU) seconds.
fn run(sims: &mut [Sim], sim_s: f64) -> (f64, f64) {
    let mut g = GaitParams::bang_bang(sims[0].modules(), 1.5, FRAC_PI_2);
    g.steering_offset = 0.1;
    let steps = (sim_s / DT).round() as u64;
    let start = Instant::now();
    let cpu0 = thread_cpu_s();
    for k in 0..steps {
        for s in sims.iter_mut() {
            if k % 50 == 0 {
                s.set_command(g, s.time()).expect("valid command");
            }
            s.step(DT).expect("valid step");
        }
    }
    black_box(sims[0].pose());
    (start.elapsed().as_secs_f64(), thread_cpu_s() - cpu0)
}

fn snakes(n: usize, params: &SimParams) -> Vec<Sim> {
    (0..n)
        .map(|i| Sim::new(params.clone(), i as u64).expect("default params are valid"))
        .collect()
}

/// Median wall time of `REPEATS` runs from fresh snakes (the shared VM is noisy).
const REPEATS: usize = 5;

fn row(label: &str, params: &SimParams, count: usize, sim_s: f64) {
    let mut walls = Vec::new();
    let mut cpus = Vec::new();
    let mut sims = Vec::new();
    for _ in 0..REPEATS {
        sims = snakes(count, params);
        let (wall, cpu) = run(&mut sims, sim_s);
        walls.push(wall);
        cpus.push(cpu);
    }
    walls.sort_by(f64::total_cmp);
    cpus.sort_by(f64::total_cmp);
    let (wall, cpu) = (walls[REPEATS / 2], cpus[REPEATS / 2]);
    let total = sim_s * count as f64;
    let steps = (sim_s / DT).round() * count as f64;
    let iters: f64 =
        sims.iter().map(|s| s.mean_newton_iterations()).sum::<f64>() / sims.len() as f64;
    println!(
        "{label:<32} {:>6} {:>7.1} {:>8.3} {:>8.0} {:>8.0} {:>8.0} {:>8.0} {:>7.2}",
        count,
        sim_s,
        wall,
        total / wall,
        total / walls[0],
        total / cpu,
        cpu / steps * 1e9,
        iters
    );
}

fn main() {
    println!(
        "dt = 1 ms, gait 1.5 Hz, phi = 0.1, command refreshed every 50 ms; one Sim is {} bytes, no heap",
        std::mem::size_of::<Sim>()
    );
    println!(
        "median of {REPEATS} runs; RTF = simulated snake-seconds per second, summed over snakes;"
    );
    println!(
        "'RTF cpu' and ns/step use the thread's CPU time (immune to other load on the machine)"
    );
    println!(
        "{:<32} {:>6} {:>7} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7}",
        "case", "snakes", "sim [s]", "wall [s]", "RTF", "RTF best", "RTF cpu", "ns/step", "newton"
    );
    let p = SimParams::default();
    // Warm up caches and the CPU clock.
    run(&mut snakes(1, &p), 2.0);
    row("1 snake (default, 4 pts/module)", &p, 1, 60.0);
    row("64 snakes, one thread", &p, 64, 2.0);
    // Aggregate: 64 snakes split over the available cores.
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(64);
    let mut all = snakes(64, &p);
    let sim_s = 2.0;
    let start = Instant::now();
    let cpu: f64 = std::thread::scope(|scope| {
        let handles: Vec<_> = all
            .chunks_mut(64usize.div_ceil(threads))
            .map(|chunk| scope.spawn(move || run(chunk, sim_s).1))
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or(f64::NAN))
            .sum()
    });
    let wall = start.elapsed().as_secs_f64();
    println!(
        "{:<32} {:>6} {:>7.1} {:>8.3} {:>8.0} {:>8} {:>8.0} {:>8.0} {:>7}",
        format!("64 snakes, {threads} threads"),
        64,
        sim_s,
        wall,
        sim_s * 64.0 / wall,
        "-",
        sim_s * 64.0 / cpu,
        cpu / (sim_s / DT * 64.0) * 1e9,
        "-"
    );
    println!("  all 64 together: {:.1}x real time", sim_s / wall);
    for k in [1usize, 2, 8] {
        let mut q = p.clone();
        q.body.points_per_module = k;
        row(&format!("1 snake, {k} pts/module"), &q, 1, 20.0);
    }
}
