//! The scheduler's state as a data structure (in the manner of cargo's job
//! queue): for every instance the number of upstream instances not yet
//! settled, its dependents, and a ready queue served lowest plan index
//! first, so the order instances start in is deterministic. Taking and
//! settling an instance cost O(log n + its dependents): a run is linear in
//! the size of the plan, never a rescan of it.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::sync::{Condvar, Mutex};

use super::spec::Plan;

/// Dependency counts, dependents and the ready queue of one run.
#[derive(Debug, Clone)]
pub struct JobQueue {
    /// Upstream instances of each instance not yet settled.
    waiting_on: Vec<u32>,
    /// Instances that read each instance (each listed once).
    dependents: Vec<Vec<u32>>,
    settled: Vec<bool>,
    ready: Ready,
    running: usize,
    unsettled: usize,
}

impl JobQueue {
    /// A queue over `upstreams[i]`, the instances instance `i` reads (in any
    /// order, repeats allowed). Every index must be below `upstreams.len()`
    /// and the graph acyclic (the spec checks it).
    pub fn new<I>(upstreams: impl ExactSizeIterator<Item = I>) -> Self
    where
        I: IntoIterator<Item = usize>,
    {
        let n = upstreams.len();
        let mut waiting_on = vec![0u32; n];
        let mut dependents: Vec<Vec<u32>> = vec![Vec::new(); n];
        let mut ups = Vec::new();
        for (i, list) in upstreams.enumerate() {
            ups.clear();
            ups.extend(list);
            ups.sort_unstable();
            ups.dedup();
            waiting_on[i] = ups.len() as u32;
            for &u in &ups {
                dependents[u].push(i as u32);
            }
        }
        let ready = Ready {
            initial: (0..n as u32)
                .filter(|&i| waiting_on[i as usize] == 0)
                .collect(),
            taken: 0,
            later: BinaryHeap::new(),
        };
        JobQueue {
            waiting_on,
            dependents,
            settled: vec![false; n],
            ready,
            running: 0,
            unsettled: n,
        }
    }

    /// The queue of a plan's instances.
    pub fn for_plan(plan: &Plan) -> Self {
        JobQueue::new(
            plan.instances
                .iter()
                .map(|inst| inst.inputs.values().flatten().map(|(u, _)| *u)),
        )
    }

    /// The ready instance with the lowest index, now counted as running.
    pub fn pop(&mut self) -> Option<usize> {
        let i = self.ready.pop()?;
        self.running += 1;
        Some(i as usize)
    }

    /// Record that instance `i` (taken with [`JobQueue::pop`]) is settled and
    /// make the dependents whose inputs are now all settled ready. Settling
    /// an instance twice changes nothing (the drop guard may settle one
    /// whose outcome was already recorded).
    pub fn settle(&mut self, i: usize) {
        if std::mem::replace(&mut self.settled[i], true) {
            return;
        }
        self.running -= 1;
        self.unsettled -= 1;
        for &d in &self.dependents[i] {
            let w = &mut self.waiting_on[d as usize];
            *w -= 1;
            if *w == 0 {
                self.ready.later.push(Reverse(d));
            }
        }
    }

    /// Instances taken and not yet settled.
    pub fn running(&self) -> usize {
        self.running
    }

    /// Every instance is settled.
    pub fn finished(&self) -> bool {
        self.unsettled == 0
    }

    /// How many instances read instance `i`.
    pub fn dependent_count(&self, i: usize) -> usize {
        self.dependents[i].len()
    }
}

/// The ready instances, served lowest index first: those ready from the
/// start in a list already in ascending order (read with a cursor: a sweep
/// of 10⁶ independent instances is 10⁶ of them, and a heap of that size
/// costs a cache miss per level on every pop), and those a settle made
/// ready in a heap. The two never hold the same instance (an instance
/// becomes ready once), so the smaller of the two fronts is the lowest
/// ready index: the order a single heap of both gives.
#[derive(Debug, Clone)]
struct Ready {
    initial: Vec<u32>,
    taken: usize,
    later: BinaryHeap<Reverse<u32>>,
}

impl Ready {
    fn pop(&mut self) -> Option<u32> {
        let first = self.initial.get(self.taken).copied();
        match (first, self.later.peek()) {
            (Some(a), Some(&Reverse(b))) if b < a => self.later.pop().map(|Reverse(b)| b),
            (Some(a), _) => {
                self.taken += 1;
                Some(a)
            }
            (None, _) => self.later.pop().map(|Reverse(b)| b),
        }
    }
}

/// A [`JobQueue`] shared by the workers of a run.
pub struct SharedQueue {
    queue: Mutex<Guarded>,
    wake: Condvar,
}

/// The queue and the number of workers asleep on it, under one lock: a
/// settle wakes workers only when one sleeps (a wake is a system call, and
/// a 10⁵-instance no-op rerun settles 10⁵ instances while nobody waits).
struct Guarded {
    queue: JobQueue,
    sleepers: usize,
}

impl SharedQueue {
    pub fn new(queue: JobQueue) -> Self {
        SharedQueue {
            queue: Mutex::new(Guarded { queue, sleepers: 0 }),
            wake: Condvar::new(),
        }
    }

    /// Blocks until an instance is ready, then returns it with the number of
    /// instances running (itself included); `None` once every instance is
    /// settled.
    pub fn next(&self) -> Option<(usize, usize)> {
        let mut g = self.lock();
        loop {
            if let Some(i) = g.queue.pop() {
                return Some((i, g.queue.running()));
            }
            if g.queue.finished() {
                if g.sleepers > 0 {
                    self.wake.notify_all();
                }
                return None;
            }
            // Nothing ready while instances run: a settle wakes us. (With
            // nothing running and nothing ready the plan would have a
            // cycle, which the spec refuses.)
            debug_assert!(
                g.queue.running() > 0,
                "a plan with a cycle reached the queue"
            );
            g.sleepers += 1;
            g = self
                .wake
                .wait(g)
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            g.sleepers -= 1;
        }
    }

    /// Settle instance `i` and wake the waiting workers, if any.
    pub fn settle(&self, i: usize) {
        let mut g = self.lock();
        g.queue.settle(i);
        if g.sleepers > 0 {
            self.wake.notify_all();
        }
    }

    pub fn dependent_count(&self, i: usize) -> usize {
        self.lock().queue.dependent_count(i)
    }

    /// Instances running now.
    pub fn running(&self) -> usize {
        self.lock().queue.running()
    }

    /// The queue even when a panicking thread poisoned its mutex (every
    /// update leaves it consistent).
    fn lock(&self) -> std::sync::MutexGuard<'_, Guarded> {
        self.queue
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn queue(ups: &[&[usize]]) -> JobQueue {
        JobQueue::new(ups.iter().map(|l| l.iter().copied()))
    }

    #[test]
    fn ready_instances_come_lowest_index_first_and_dependents_wait_for_all_inputs() {
        // 0, 1 sources; 2 reads 0 and 1; 3 reads 1 (twice); 4 reads 2 and 3.
        let mut q = queue(&[&[], &[], &[0, 1], &[1, 1], &[3, 2]]);
        assert_eq!(q.pop(), Some(0));
        assert_eq!(q.pop(), Some(1));
        assert_eq!(q.pop(), None, "2 and 3 wait for their inputs");
        q.settle(1);
        assert_eq!(q.pop(), Some(3), "3 reads only 1; the repeat counts once");
        assert_eq!(q.pop(), None, "2 still waits for 0");
        q.settle(0);
        q.settle(3);
        assert_eq!(q.pop(), Some(2));
        assert_eq!(q.pop(), None, "4 waits for 2");
        q.settle(2);
        assert_eq!(q.pop(), Some(4));
        assert!(!q.finished());
        q.settle(4);
        assert!(q.finished());
        assert_eq!(q.running(), 0);
    }

    /// A settle wakes workers only when one sleeps: a worker asleep while
    /// the only running instance runs must be woken by the settle that
    /// readies two more (so both run at once, on two workers), and by the
    /// last settle (else it sleeps for ever).
    #[test]
    fn a_sleeping_worker_is_woken_by_the_settle_that_readies_work() {
        // 0 fans out to 1 and 2, which 3 gathers
        let q = std::sync::Arc::new(SharedQueue::new(queue(&[&[], &[0], &[0], &[1, 2]])));
        let (done, finished) = std::sync::mpsc::channel();
        for worker in 0..3 {
            let (q, done) = (q.clone(), done.clone());
            std::thread::spawn(move || {
                while let Some((i, _)) = q.next() {
                    std::thread::sleep(std::time::Duration::from_millis(100));
                    done.send((i, worker)).unwrap();
                    q.settle(i);
                }
            });
        }
        drop(done);
        let mut by = [usize::MAX; 4];
        for _ in 0..4 {
            let (i, worker) = finished
                .recv_timeout(std::time::Duration::from_secs(10))
                .expect("every instance runs: no worker is left asleep");
            by[i] = worker;
        }
        assert_ne!(by[1], by[2], "1 and 2 ran on two workers at once");
        // and every worker returns once all is settled
        assert!(finished
            .recv_timeout(std::time::Duration::from_secs(10))
            .is_err());
    }

    #[test]
    fn an_instance_a_settle_readies_comes_before_higher_sources_ready_from_the_start() {
        // 1 reads 0; 2, 3, 4 are sources: once 0 settles, 1 is the lowest
        // ready index, ahead of the sources still in the initial list
        let mut q = queue(&[&[], &[0], &[], &[], &[]]);
        assert_eq!((q.pop(), q.pop()), (Some(0), Some(2)));
        q.settle(0);
        assert_eq!(
            (q.pop(), q.pop(), q.pop(), q.pop()),
            (Some(1), Some(3), Some(4), None)
        );
    }

    #[test]
    fn the_split_ready_queue_serves_the_order_of_one_heap_on_random_plans() {
        // random DAGs (edges only to lower indices), settling in a
        // pseudo-random order of the running ones: the order instances are
        // taken equals that of one binary heap over every ready instance
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut rnd = |m: usize| {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 33) as usize % m
        };
        for n in [1usize, 2, 7, 40, 300] {
            let ups: Vec<Vec<usize>> = (0..n)
                .map(|i| {
                    (0..rnd(3))
                        .filter(|_| i > 0)
                        .map(|_| rnd(i.max(1)))
                        .collect()
                })
                .collect();
            let mut q = JobQueue::new(ups.iter().map(|l| l.iter().copied()));
            // the reference: one heap, dependency counts by hand
            let mut waiting: Vec<usize> = ups
                .iter()
                .map(|l| {
                    let mut l = l.clone();
                    l.sort_unstable();
                    l.dedup();
                    l.len()
                })
                .collect();
            let mut heap: BinaryHeap<Reverse<usize>> =
                (0..n).filter(|&i| waiting[i] == 0).map(Reverse).collect();
            let mut running = Vec::new();
            let mut settled = 0;
            while settled < n {
                for _ in 0..=rnd(3) {
                    let want = heap.pop().map(|Reverse(i)| i);
                    assert_eq!(q.pop(), want, "n {n}");
                    running.extend(want);
                }
                if running.is_empty() {
                    continue;
                }
                let i = running.swap_remove(rnd(running.len()));
                q.settle(i);
                settled += 1;
                for (d, l) in ups.iter().enumerate() {
                    let mut l = l.clone();
                    l.sort_unstable();
                    l.dedup();
                    if l.contains(&i) {
                        waiting[d] -= 1;
                        if waiting[d] == 0 {
                            heap.push(Reverse(d));
                        }
                    }
                }
            }
            assert!(q.finished() && q.pop().is_none());
        }
    }

    #[test]
    fn settling_twice_is_harmless() {
        let mut q = queue(&[&[], &[0], &[0]]);
        assert_eq!(q.pop(), Some(0));
        q.settle(0);
        q.settle(0);
        assert_eq!(q.running(), 0);
        assert_eq!((q.pop(), q.pop(), q.pop()), (Some(1), Some(2), None));
        q.settle(1);
        q.settle(2);
        q.settle(2);
        assert!(q.finished());
    }

    #[test]
    fn a_million_instance_chain_and_fan_settle_in_linear_time() {
        // A fan of n sources into one gather, then a chain of n: O(n log n)
        // total work, which a rescanning scheduler (O(n²)) cannot do here.
        let n = 500_000;
        let mut ups: Vec<Vec<usize>> = (0..n).map(|_| Vec::new()).collect();
        ups.push((0..n).collect());
        for k in 0..n {
            ups.push(vec![n + k]);
        }
        let t = std::time::Instant::now();
        let mut q = JobQueue::new(ups.into_iter());
        let mut order = Vec::new();
        while let Some(i) = q.pop() {
            order.push(i);
            q.settle(i);
        }
        assert!(q.finished());
        assert_eq!(order, (0..2 * n + 1).collect::<Vec<_>>());
        assert!(t.elapsed().as_secs_f64() < 5.0, "{:?}", t.elapsed());
    }

    #[test]
    fn shared_queue_workers_settle_every_instance_exactly_once() {
        let n = 2000;
        let ups: Vec<Vec<usize>> = (0..n)
            .map(|i| if i < 10 { vec![] } else { vec![i % 10, i - 1] })
            .collect();
        let q = SharedQueue::new(JobQueue::new(ups.into_iter()));
        let seen: Vec<std::sync::atomic::AtomicUsize> = (0..n)
            .map(|_| std::sync::atomic::AtomicUsize::new(0))
            .collect();
        std::thread::scope(|s| {
            for _ in 0..4 {
                s.spawn(|| {
                    while let Some((i, running)) = q.next() {
                        assert!(running >= 1);
                        seen[i].fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        q.settle(i);
                    }
                });
            }
        });
        assert!(seen
            .iter()
            .all(|c| c.load(std::sync::atomic::Ordering::Relaxed) == 1));
    }
}
