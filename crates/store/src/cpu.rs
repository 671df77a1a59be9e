//! CPU-bound work inside a request: the statistics' bootstraps over thousands of frames, and
//! building an evaluation's kept frames. Run on an async worker thread, a few hundred
//! milliseconds of it hold up every task queued on that worker (other requests, the database
//! connections' I/O) even while the other workers idle; [`heavy`] lets the runtime hand that
//! worker's queue to another thread first (`tokio::task::block_in_place`).

use tokio::runtime::{Handle, RuntimeFlavor};

/// Runs `f`, CPU-bound, without holding up the other tasks of the current worker: on a
/// multi-threaded runtime through `block_in_place`; elsewhere (a current-thread runtime, as
/// tests use, or no runtime) simply in place.
pub fn heavy<T>(f: impl FnOnce() -> T) -> T {
    match Handle::try_current() {
        Ok(handle) if handle.runtime_flavor() == RuntimeFlavor::MultiThread => {
            tokio::task::block_in_place(f)
        }
        _ => f(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn it_runs_in_place_without_a_runtime() {
        assert_eq!(heavy(|| 6 * 7), 42);
    }

    #[tokio::test(flavor = "current_thread")]
    async fn it_runs_in_place_on_a_current_thread_runtime() {
        assert_eq!(heavy(|| "same"), "same");
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 1)]
    async fn on_a_multi_threaded_runtime_the_workers_queue_goes_on_while_it_runs() {
        // On the runtime's only worker, a task spawns another (queued on that worker) and then
        // waits, CPU-bound, for it. Run in place, the queued task could never run; through
        // `heavy` the runtime hands the worker's queue to another thread.
        let seen = tokio::spawn(async {
            let (tx, rx) = std::sync::mpsc::channel();
            let queued = tokio::spawn(async move {
                let _ = tx.send(());
            });
            let seen = heavy(|| rx.recv_timeout(std::time::Duration::from_secs(10)).is_ok());
            queued.await.expect("the queued task");
            seen
        })
        .await
        .expect("the task");
        assert!(
            seen,
            "the queued task did not run while the worker was busy"
        );
    }
}
