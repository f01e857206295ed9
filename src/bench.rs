//! The kernel benchmarks of `slurry bench`: the bare stream–collide sweep on a periodic lattice
//! ([`kernel`]), a scene's own fluid kernel ([`scene_kernel`]: its lattice, collision,
//! precision, boundaries and body force, a bed of fixed IMB disks mapped once, nothing else),
//! and, for scenes with moving disks or IBM, its whole coupled step ([`scene_coupled`]).
//! Each times `repeat` runs of `steps` steps after a warm-up of a tenth of them and reports
//! the best and the median rate in MLUPS (million lattice-cell updates per second).

use std::time::Instant;

use thiserror::Error;

use crate::coupling::Simulation;
use crate::lbm::{
    Boundaries, CollisionModel, FluidParams, LbmError, LbmSolver, Precision, Streaming,
};
use crate::math::Real;

/// Why a benchmark could not run.
#[derive(Debug, Error)]
pub enum BenchError {
    /// The solver could not be built.
    #[error(transparent)]
    Build(#[from] LbmError),
    /// The thread pool could not be built.
    #[error(transparent)]
    Pool(#[from] rayon::ThreadPoolBuildError),
    /// The scene has no fluid kernel of its own (its disks move, or it uses IBM).
    #[error("{0}")]
    NoKernel(&'static str),
    /// Stepping the scene's kernel failed part-way.
    #[error("stepping the kernel failed: {0}")]
    Stepping(&'static str),
    /// The scene's run ended (diverged, failed) before a whole window was timed.
    #[error("the scene's run ended: {0}")]
    Run(String),
}

/// The bare kernel to time: a periodic `nx × ny` lattice at `τ = 0.8` with a small shear
/// wave.
#[derive(Clone, Copy, Debug)]
pub struct KernelBench {
    /// Cells along x (default 200).
    pub nx: usize,
    /// Cells along y (default 600).
    pub ny: usize,
    /// Timed steps per repetition (default 1000).
    pub steps: u64,
    /// Collision model (default BGK).
    pub collision: CollisionModel,
    /// Storage float (default f64).
    pub precision: Precision,
    /// Streaming pattern (default in place).
    pub streaming: Streaming,
    /// Worker threads (default: all cores).
    pub threads: Option<usize>,
    /// Repetitions (default 5).
    pub repeat: usize,
}

/// Rates measured [MLUPS], best and median, with the threads used.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rates {
    /// The best repetition.
    pub best: f64,
    /// The median repetition.
    pub median: f64,
    /// Worker threads.
    pub threads: usize,
}

/// Times the bare kernel of `b`.
pub fn kernel(b: &KernelBench) -> Result<Rates, BenchError> {
    match b.precision {
        Precision::F64 => kernel_in::<f64>(b),
        Precision::F32 => kernel_in::<f32>(b),
    }
}

/// The memory-streaming ceiling of a lattice's sweep on this machine: the rate at which its
/// populations can merely be read and written once each, by the same threads over the same
/// bytes (a STREAM-like pass: in place, `a ← s·a` over one buffer of the lattice's size, as the
/// in-place pattern moves its data; two buffers, `b ← s·a`, as the pull kernel does). A
/// kernel that reads and writes every population once a step beats it only by the machine's
/// noise; the fraction of it a kernel reaches says how much is left to gain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ceiling {
    /// Bandwidth of the best pass [GB/s] (bytes read plus bytes written).
    pub gbs: f64,
    /// The same as lattice updates [MLUPS] ([`bytes_per_update`] per update).
    pub mlups: f64,
}

/// Measures the [`Ceiling`] for an `nx × ny` lattice in `precision` with `streaming`'s buffers
/// on `threads` workers (default: all cores): the best of `repeat` timed runs of passes after
/// a warm-up pass.
pub fn ceiling(
    nx: usize,
    ny: usize,
    precision: Precision,
    streaming: Streaming,
    threads: Option<usize>,
    repeat: usize,
) -> Result<Ceiling, BenchError> {
    let (pool, _) = thread_pool(threads)?;
    let bytes = crate::lbm::distributions::buffer_bytes(nx, ny, precision.bytes()) as usize;
    // The pass is the same whatever the float: only the bytes moved matter.
    let n = bytes / 8;
    let two = streaming == Streaming::Pull;
    let mut a = vec![1.0f64; n];
    let mut b = if two { vec![0.0f64; n] } else { Vec::new() };
    // Enough passes for ~50 ms at 50 GB/s, at least 3.
    let passes = (2_500_000_000 / (2 * bytes).max(1)).max(3);
    let chunk = n.div_ceil(pool.current_num_threads().max(1)).max(1);
    let best = pool.install(|| {
        use rayon::prelude::*;
        let pass = |a: &mut Vec<f64>, b: &mut Vec<f64>| {
            if two {
                b.par_chunks_mut(chunk).zip(a.par_chunks(chunk)).for_each(|(d, s)| {
                    for (d, s) in d.iter_mut().zip(s) {
                        *d = 0.999 * *s;
                    }
                });
                std::mem::swap(a, b);
            } else {
                a.par_chunks_mut(chunk).for_each(|c| {
                    for v in c {
                        *v *= 0.999;
                    }
                });
            }
        };
        pass(&mut a, &mut b);
        (0..repeat.max(1))
            .map(|_| {
                let t = Instant::now();
                for _ in 0..passes {
                    pass(&mut a, &mut b);
                }
                t.elapsed().as_secs_f64()
            })
            .fold(f64::INFINITY, f64::min)
    });
    // Keep the passes observable.
    std::hint::black_box(&a);
    let gbs = 2.0 * bytes as f64 * passes as f64 / best / 1e9;
    Ok(Ceiling { gbs, mlups: gbs * 1e9 / bytes_per_update(precision) / 1e6 })
}

/// Bytes of populations one cell update reads and writes (nine each way) in `precision`.
pub fn bytes_per_update(precision: Precision) -> f64 {
    2.0 * 9.0 * precision.bytes() as f64
}

fn kernel_in<T: Real>(b: &KernelBench) -> Result<Rates, BenchError> {
    let (pool, threads) = thread_pool(b.threads)?;
    let (nx, ny) = (b.nx, b.ny);
    let params = FluidParams {
        nx,
        ny,
        tau: 0.8,
        collision: b.collision,
        boundaries: Boundaries::periodic(),
        body_force: [0.0, 0.0],
    };
    let mut solver = LbmSolver::<T>::with_streaming(params, b.streaming, |x, y| {
        let kx = 2.0 * std::f64::consts::PI / nx as f64;
        let ky = 2.0 * std::f64::consts::PI / ny as f64;
        (1.0, 0.01 * (ky * y as f64).sin(), 0.01 * (kx * x as f64).sin())
    })?;
    let rates = time_steps(&pool, (nx * ny) as f64, b.steps, b.repeat, || solver.step());
    Ok(Rates { best: rates[rates.len() - 1], median: rates[rates.len() / 2], threads })
}

/// Times the fluid kernel of the scene `sim` ([`Simulation::step_kernel`]) for `repeat` runs
/// of `steps` steps on `threads` threads; nothing is stepped if the scene has no such kernel.
pub fn scene_kernel(
    sim: &mut Simulation,
    steps: u64,
    threads: Option<usize>,
    repeat: usize,
) -> Result<Rates, BenchError> {
    let (pool, threads) = thread_pool(threads)?;
    pool.install(|| sim.step_kernel()).map_err(BenchError::NoKernel)?;
    let p = sim.fluid().params();
    let cells = (p.nx * p.ny) as f64;
    let mut failed = None;
    let rates = time_steps(&pool, cells, steps, repeat, || {
        if let Err(why) = sim.step_kernel() {
            failed = Some(why);
        }
    });
    if let Some(why) = failed {
        return Err(BenchError::Stepping(why));
    }
    Ok(Rates { best: rates[rates.len() - 1], median: rates[rates.len() / 2], threads })
}

/// A scene's whole coupled step, timed ([`scene_coupled`]).
#[derive(Clone, Debug, PartialEq)]
pub struct CoupledRates {
    /// Rates of the windows [MLUPS], best and median, with the threads used.
    pub rates: Rates,
    /// Wall time per step of each stage in the median window [ms], in execution order.
    pub stage_ms: Vec<(&'static str, f64)>,
    /// Steps timed in all (the windows may end early: the scene's duration, or its run
    /// stopping).
    pub steps: u64,
}

/// Times the whole coupled step of the scene `sim` (built to be observed every step): every
/// stage a run takes (mapping or forcing, fluid, hydrodynamic forces, DEM, monitor), for
/// `repeat` consecutive windows of `steps` steps after a warm-up of a tenth of them, on
/// `threads` threads; the scene moves on from one window to the next, as in a run. For scenes
/// whose disks move or that use IBM, which have no fluid kernel of their own.
pub fn scene_coupled(
    sim: &mut Simulation,
    steps: u64,
    threads: Option<usize>,
    repeat: usize,
) -> Result<CoupledRates, BenchError> {
    use crate::coupling::{Control, Frame, Observer, StageTimings};
    /// Marks the windows' ends and stops after the last.
    struct Windows {
        ends: Vec<u64>,
        marks: Vec<(u64, Instant, StageTimings)>,
    }
    impl Observer for Windows {
        type Error = std::convert::Infallible;
        fn observe(&mut self, f: &Frame<'_>) -> Result<Control, Self::Error> {
            if self.ends.contains(&f.step) {
                self.marks.push((f.step, Instant::now(), f.timings.clone()));
            }
            let last = self.ends.last().copied().unwrap_or(0);
            Ok(if f.step >= last { Control::Stop } else { Control::Continue })
        }
    }
    let (pool, threads) = thread_pool(threads)?;
    let p = sim.fluid().params();
    let cells = (p.nx * p.ny) as f64;
    let start = sim.fluid().steps();
    let warm = (steps / 10).max(1);
    let ends: Vec<u64> =
        (0..=repeat.max(1) as u64).map(|k| start + warm + k * steps.max(1)).collect();
    let mut w = Windows { ends, marks: Vec::new() };
    let report = pool.install(|| sim.run(&mut w));
    if let Some(reason) = report.status.reason().filter(|_| w.marks.len() < 2) {
        return Err(BenchError::Run(reason));
    }
    let mut windows: Vec<(f64, Vec<(&'static str, f64)>)> = w
        .marks
        .windows(2)
        .map(|m| {
            let ((s0, t0, a), (s1, t1, b)) = (&m[0], &m[1]);
            let n = (s1 - s0).max(1) as f64;
            let rate = cells * n / t1.duration_since(*t0).as_secs_f64() / 1e6;
            let stages = crate::coupling::Stage::ALL
                .iter()
                .map(|&st| (st.name(), 1e3 * b.get(st).saturating_sub(a.get(st)).as_secs_f64() / n))
                .collect();
            (rate, stages)
        })
        .collect();
    if windows.is_empty() {
        return Err(BenchError::Run("the scene ended before a whole window".into()));
    }
    windows.sort_by(|a, b| a.0.total_cmp(&b.0));
    let timed = w.marks.last().map_or(0, |m| m.0) - w.marks.first().map_or(0, |m| m.0);
    let median = windows[windows.len() / 2].clone();
    Ok(CoupledRates {
        rates: Rates { best: windows[windows.len() - 1].0, median: median.0, threads },
        stage_ms: median.1,
        steps: timed,
    })
}

/// The rates of `repeat` timed runs of `steps` steps after a warm-up of a tenth of them,
/// sorted (MLUPS).
fn time_steps(
    pool: &rayon::ThreadPool,
    cells: f64,
    steps: u64,
    repeat: usize,
    mut step: impl FnMut() + Send,
) -> Vec<f64> {
    let mut rates: Vec<f64> = pool.install(|| {
        for _ in 0..(steps / 10).max(1) {
            step();
        }
        (0..repeat.max(1))
            .map(|_| {
                let t = Instant::now();
                for _ in 0..steps {
                    step();
                }
                cells * steps as f64 / t.elapsed().as_secs_f64() / 1e6
            })
            .collect()
    });
    rates.sort_by(|a, b| a.total_cmp(b));
    rates
}

/// A pool of `threads` workers (default: one a core), and its size.
fn thread_pool(threads: Option<usize>) -> Result<(rayon::ThreadPool, usize), BenchError> {
    let threads =
        threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    Ok((rayon::ThreadPoolBuilder::new().num_threads(threads).build()?, threads))
}
