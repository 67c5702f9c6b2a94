//! `Engine::step` allocates nothing once its buffers are warm (ARCHITECTURE's
//! invariant of the DEM loop): the bond pass's per-chunk sums and break
//! lists and the particle pass's sums used to be collected into new vectors
//! every step. A counting global allocator in this test binary (its only
//! test, so no other test allocates meanwhile) counts every allocation on
//! the threads of the pool that steps the engine (the rayon workers, which
//! run the passes and the sequential parts alike) while a 2 400-disk lattice
//! is compressed, on one thread and on two.
//!
//! Only the threads of the pool being measured count. On loaded CI runs
//! 1–2 allocations fell in the two-thread window now and then (7 runs in
//! 60 with two busy processes beside the test); a backtrace from the
//! allocator put them in `crossbeam_epoch::internal::Local::finalize`, a
//! thread-local destructor of the one-thread pool's worker, which exits on
//! its own time after that pool is dropped, while the two-thread pool is
//! already being measured. Each pool's threads now carry its own id, and
//! every worker of the measured pool has run once before the window opens
//! (a worker that first runs inside it registers with crossbeam-epoch).

use bpmcal::dem::{Engine, EngineParams, FIX_T, FIX_X, FIX_Y};
use bpmcal::model::Specimen;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

/// The id of the pool whose threads are being counted (0: none).
static MEASURED_POOL: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// The id of the stepping pool a thread belongs to, 0 outside one (a
    /// `const` cell: no allocation, no destructor, so the allocator may
    /// read it, even from another thread-local's destructor).
    static POOL: Cell<usize> = const { Cell::new(0) };
}

fn count() {
    let pool = POOL.with(Cell::get);
    if pool != 0 && pool == MEASURED_POOL.load(Ordering::SeqCst) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// A square lattice of touching disks, nx × ny, bonded to the right and
/// upper neighbours; the bottom row fixed, the top row pushed down.
fn lattice(nx: usize, ny: usize, r: f64) -> Specimen {
    let (mut x, mut y, mut bonds) = (Vec::new(), Vec::new(), Vec::new());
    for j in 0..ny {
        for i in 0..nx {
            x.push(r + 2.0 * r * i as f64);
            y.push(r + 2.0 * r * j as f64);
        }
    }
    for j in 0..ny {
        for i in 0..nx {
            let k = (j * nx + i) as u32;
            if i + 1 < nx {
                bonds.push([k, k + 1]);
            }
            if j + 1 < ny {
                bonds.push([k, k + nx as u32]);
            }
        }
    }
    bonds.sort();
    let n = nx * ny;
    Specimen {
        width: 2.0 * r * nx as f64,
        height: 2.0 * r * ny as f64,
        x,
        y,
        r: vec![r; n],
        bonds,
        bottom: (0..n).map(|k| k < nx).collect(),
        top: (0..n).map(|k| k >= n - nx).collect(),
    }
}

/// Allocations during `steps` steps after `warm` warm-up steps.
fn allocations_while_stepping(threads: usize, warm: usize, steps: usize) -> usize {
    let id = threads; // one pool per thread count
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .start_handler(move |_| POOL.with(|c| c.set(id)))
        .build()
        .unwrap();
    // Every worker up and through its first look for work (which registers
    // it with crossbeam-epoch: an allocation) before anything is measured:
    // under load a worker can first run inside the measured window.
    pool.broadcast(|_| ());
    pool.install(|| {
        let spec = lattice(60, 40, 0.5e-3);
        let mut e = Engine::new(&spec, &EngineParams::default()).unwrap();
        for p in 0..spec.x.len() {
            if spec.bottom[p] {
                e.prescribe(p, FIX_X | FIX_Y | FIX_T, [0.0; 3]);
            } else if spec.top[p] {
                e.prescribe(p, FIX_X | FIX_Y | FIX_T, [0.0, -0.01, 0.0]);
            }
        }
        for k in 0..warm {
            e.step(k % 10 == 0).unwrap();
        }
        MEASURED_POOL.store(id, Ordering::SeqCst);
        let before = ALLOCATIONS.load(Ordering::SeqCst);
        for k in 0..steps {
            e.step(k % 10 == 0).unwrap();
        }
        let after = ALLOCATIONS.load(Ordering::SeqCst);
        MEASURED_POOL.store(0, Ordering::SeqCst);
        assert_eq!(POOL.with(Cell::get), id, "the engine stepped on the pool");
        // the specimen is loaded: every bond carries force
        assert!(e.ledger().elastic_bonds > 0.0);
        after - before
    })
}

#[test]
fn a_warm_step_allocates_nothing_on_one_thread_or_two() {
    for threads in [1, 2] {
        let n = allocations_while_stepping(threads, 50, 500);
        assert_eq!(n, 0, "{n} allocations in 500 steps on {threads} thread(s)");
    }
}
