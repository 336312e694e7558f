//! Where a step's parallel work starts.

/// Runs `f` on a worker thread of the current rayon pool, and returns what it returns.
///
/// A simulation step runs many short parallel kernels (a 256^2 fluid step has over a
/// hundred). Started from a thread outside the pool, each kernel is injected into the
/// pool and its caller sleeps until it ends: two thread wake-ups per kernel, about 15-25
/// µs on a virtualised two-core machine, longer than a light 256^2 pass takes on one
/// core. Started from a worker, a kernel's pieces go to that worker's own queue and the
/// other workers steal them, at a few µs. `FluidSim::step` and `Simulation::step` wrap
/// themselves in this, so a caller on the main thread pays the hand-off once per step.
///
/// Runs `f` directly when the calling thread already is a worker of a pool (for example
/// inside `ThreadPool::install`) or when the pool has one thread. Which thread runs `f`
/// never changes what it computes.
///
/// ```
/// let on_worker = ff_grid::par::in_pool(|| rayon::current_thread_index().is_some());
/// assert!(on_worker || rayon::current_num_threads() == 1);
/// ```
pub fn in_pool<R: Send>(f: impl FnOnce() -> R + Send) -> R {
    if rayon::current_thread_index().is_some() || rayon::current_num_threads() == 1 {
        f()
    } else {
        rayon::scope(|_| f())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn runs_on_a_worker_of_a_multi_thread_pool_and_returns_the_value() {
        // The test harness's threads are not rayon workers.
        assert!(rayon::current_thread_index().is_none());
        let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        // Inside `install` the caller already is a worker: `f` runs right there.
        let (index, value) = pool.install(|| in_pool(|| (rayon::current_thread_index(), 7)));
        assert!(index.is_some());
        assert_eq!(value, 7);
        // From outside, with the global pool: a worker whenever there is more than one thread.
        let index = in_pool(rayon::current_thread_index);
        assert_eq!(index.is_some(), rayon::current_num_threads() > 1);
        // A one-thread pool runs `f` on the caller.
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let caller = std::thread::current().id();
        let same = one.install(|| in_pool(|| std::thread::current().id()));
        assert_ne!(same, caller, "install itself moves to the pool's thread");
        assert_eq!(one.install(|| in_pool(rayon::current_num_threads)), 1);
    }
}
