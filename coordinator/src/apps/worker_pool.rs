//! A small pool of OS threads for blocking objective evaluations.

use std::any::Any;
use std::cell::Cell;
use std::collections::VecDeque;
use std::future::Future;
use std::panic::{self, AssertUnwindSafe};
use std::pin::Pin;
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::task::{Context, Poll};
use std::thread;

use futures::channel::oneshot;

use super::{AppsError, EvalOutcome};

/// A unit of blocking work.
pub(crate) type Task = Box<dyn FnOnce() -> EvalOutcome + Send>;

thread_local! {
    /// Set on pool threads: a pool thread that waits for a job still queued runs it itself.
    static ON_POOL_THREAD: Cell<bool> = const { Cell::new(false) };
}

/// A fixed set of OS threads that run evaluations.
///
/// Cheap to clone (clones share the threads); the threads exit once the last clone is dropped
/// and the queue is empty. Nested use cannot deadlock: when a pool thread waits on a job (an
/// objective that itself runs a search on this or another pool), it runs the job itself if no
/// thread has taken it yet, so a job is only ever waited on while someone is running it.
#[derive(Clone)]
pub struct WorkerPool {
    handle: Arc<PoolHandle>,
}

impl std::fmt::Debug for WorkerPool {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("WorkerPool")
            .field("threads", &self.handle.threads)
            .finish_non_exhaustive()
    }
}

/// Owned by the user-facing clones only, so its drop means nobody can submit any more.
struct PoolHandle {
    shared: Arc<Shared>,
    threads: usize,
}

struct Shared {
    queue: Mutex<Queue>,
    work_ready: Condvar,
}

struct Queue {
    jobs: VecDeque<Arc<JobSlot>>,
    shutdown: bool,
}

/// One job; whoever takes the work out of the slot runs it, exactly once.
struct JobSlot {
    work: Mutex<Option<(Task, oneshot::Sender<EvalOutcome>)>>,
}

impl JobSlot {
    fn take(&self) -> Option<(Task, oneshot::Sender<EvalOutcome>)> {
        lock(&self.work).take()
    }
}

/// Locks ignoring poisoning: tasks run outside every lock and their panics are caught, so a
/// poisoned lock still guards consistent data.
fn lock<T>(mutex: &Mutex<T>) -> MutexGuard<'_, T> {
    mutex.lock().unwrap_or_else(PoisonError::into_inner)
}

impl WorkerPool {
    /// Starts `threads` worker threads.
    pub fn new(threads: usize) -> Result<Self, AppsError> {
        if threads == 0 {
            return Err(AppsError::NoThreads);
        }
        let shared = Arc::new(Shared {
            queue: Mutex::new(Queue {
                jobs: VecDeque::new(),
                shutdown: false,
            }),
            work_ready: Condvar::new(),
        });
        for index in 0..threads {
            let worker = Arc::clone(&shared);
            let spawned = thread::Builder::new()
                .name(format!("clothfit-apps-{index}"))
                .spawn(move || worker_loop(&worker));
            if let Err(source) = spawned {
                shared.shut_down();
                return Err(AppsError::ThreadSpawn { index, source });
            }
        }
        Ok(Self {
            handle: Arc::new(PoolHandle { shared, threads }),
        })
    }

    /// The number of worker threads.
    pub fn threads(&self) -> usize {
        self.handle.threads
    }

    /// Queues `task`; the returned future resolves with its outcome. Dropping the future before
    /// a thread has started the task cancels it.
    pub(crate) fn submit(&self, task: Task) -> PoolJob {
        let (sender, receiver) = oneshot::channel();
        let slot = Arc::new(JobSlot {
            work: Mutex::new(Some((task, sender))),
        });
        let shared = &self.handle.shared;
        lock(&shared.queue).jobs.push_back(Arc::clone(&slot));
        shared.work_ready.notify_one();
        PoolJob { slot, receiver }
    }

    /// Runs `work` on a pool thread (or, awaited on one, where it is awaited); the future
    /// gives its value, or why there is none: it panicked, or the pool shut down first.
    pub(crate) fn run<T: Send + 'static>(
        &self,
        work: impl FnOnce() -> T + Send + 'static,
    ) -> impl Future<Output = Result<T, String>> + Send {
        // The pool's jobs return evaluation outcomes; the value travels beside it.
        let slot = Arc::new(Mutex::new(None));
        let job = {
            let slot = Arc::clone(&slot);
            self.submit(Box::new(move || {
                *lock(&slot) = Some(work());
                EvalOutcome::Value(0.0)
            }))
        };
        async move {
            let done = job.await;
            match (done, lock(&slot).take()) {
                (EvalOutcome::Value(_), Some(value)) => Ok(value),
                (EvalOutcome::Failed { reason }, _) => Err(reason),
                (EvalOutcome::Value(_), None) => Err("the work did not run".to_string()),
            }
        }
    }
}

impl Shared {
    fn shut_down(&self) {
        lock(&self.queue).shutdown = true;
        self.work_ready.notify_all();
    }
}

impl Drop for PoolHandle {
    fn drop(&mut self) {
        self.shared.shut_down();
    }
}

fn worker_loop(shared: &Shared) {
    ON_POOL_THREAD.with(|flag| flag.set(true));
    loop {
        let slot = {
            let mut queue = lock(&shared.queue);
            loop {
                if let Some(slot) = queue.jobs.pop_front() {
                    break slot;
                }
                if queue.shutdown {
                    return;
                }
                queue = shared
                    .work_ready
                    .wait(queue)
                    .unwrap_or_else(PoisonError::into_inner);
            }
        };
        // Empty when the waiter ran it inline or dropped (cancelled) it.
        if let Some((task, sender)) = slot.take() {
            // The waiter may be gone (abandoned evaluation): then the result is not needed.
            let _ = sender.send(run_task(task));
        }
    }
}

/// Runs a task, turning a panic into a failed evaluation so one bad point cannot take a
/// thread (and every waiter on it) down.
fn run_task(task: Task) -> EvalOutcome {
    panic::catch_unwind(AssertUnwindSafe(task)).unwrap_or_else(|payload| EvalOutcome::Failed {
        reason: format!(
            "the objective panicked: {}",
            panic_message(payload.as_ref())
        ),
    })
}

fn panic_message(payload: &(dyn Any + Send)) -> &str {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s
    } else {
        "non-string panic payload"
    }
}

/// The future of one submitted job.
pub(crate) struct PoolJob {
    slot: Arc<JobSlot>,
    receiver: oneshot::Receiver<EvalOutcome>,
}

impl Future for PoolJob {
    type Output = EvalOutcome;

    fn poll(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<EvalOutcome> {
        let this = self.get_mut();
        if ON_POOL_THREAD.with(Cell::get) {
            if let Some((task, _sender)) = this.slot.take() {
                return Poll::Ready(run_task(task));
            }
        }
        match Pin::new(&mut this.receiver).poll(cx) {
            Poll::Ready(Ok(outcome)) => Poll::Ready(outcome),
            Poll::Ready(Err(oneshot::Canceled)) => Poll::Ready(EvalOutcome::failed(
                "the worker pool shut down before running the evaluation",
            )),
            Poll::Pending => Poll::Pending,
        }
    }
}

impl Drop for PoolJob {
    fn drop(&mut self) {
        // Cancels the job if no thread has started it.
        drop(self.slot.take());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use futures::executor::block_on;
    use futures::future::join_all;

    #[test]
    fn run_gives_the_works_value_or_why_it_has_none() {
        let pool = WorkerPool::new(2).expect("pool starts");
        assert_eq!(block_on(pool.run(|| "done".to_string())), Ok("done".into()));
        let panicked = block_on(pool.run(|| -> u32 { panic!("boom") }));
        assert!(panicked.is_err_and(|reason| reason.contains("boom")));
    }

    #[test]
    fn runs_jobs_on_all_threads_and_survives_panics() {
        let pool = WorkerPool::new(3).expect("pool starts");
        let jobs: Vec<_> = (0..12)
            .map(|i| {
                pool.submit(Box::new(move || {
                    if i == 5 {
                        panic!("boom {i}");
                    }
                    EvalOutcome::Value(f64::from(i))
                }))
            })
            .collect();
        let outcomes = block_on(join_all(jobs));
        for (i, outcome) in outcomes.iter().enumerate() {
            if i == 5 {
                assert!(
                    matches!(outcome, EvalOutcome::Failed { reason } if reason.contains("boom 5")),
                    "{outcome:?}"
                );
            } else {
                assert_eq!(*outcome, EvalOutcome::Value(i as f64));
            }
        }
    }

    #[test]
    fn zero_threads_is_an_error() {
        assert!(matches!(WorkerPool::new(0), Err(AppsError::NoThreads)));
    }
}
