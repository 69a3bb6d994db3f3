//! The pool of registered workers: queues every job's candidates, hands them to workers with
//! room (round-robin between jobs, so concurrent jobs share the workers fairly), and
//! moves a candidate to another worker when its worker fails, misses its deadline or stops
//! sending heartbeats. No candidate is lost: it stays queued or running until a worker answers
//! it or its job gives it up.

use std::collections::{BTreeMap, HashMap, HashSet, VecDeque};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use lru::LruCache;
use tokio::sync::{oneshot, OwnedSemaphorePermit, Semaphore};
use tokio::task::AbortHandle;
use tonic::Code;
use tracing::{debug, info, info_span, warn, Instrument};

use clothfit_proto::security::{AuthChannel, ClientSecurity};
use clothfit_proto::worker_client::WorkerClient;
use clothfit_proto::{self as pb};

use super::metrics::{DispatchMetrics, Outcome};

/// Timing of the pool.
#[derive(Clone, Debug)]
pub struct DispatchConfig {
    /// How often workers are asked to heartbeat.
    pub heartbeat_interval: Duration,
    /// A worker silent this long is dropped and its candidates re-dispatched.
    pub worker_timeout: Duration,
    /// Longest a worker may take for one candidate before it moves elsewhere.
    pub eval_deadline: Duration,
    /// Largest message sent to or accepted from a worker.
    pub max_message_bytes: usize,
    /// How workers are reached: TLS (then only https:// workers may register) and the token.
    pub worker_security: ClientSecurity,
    /// Candidates a worker that runs only frame steps is sent beyond its threads. A step takes
    /// milliseconds, the round trip between two a good part of one: a step waiting in the
    /// worker's own queue starts the moment a thread is free. A whole trial may wait there
    /// too, behind a step, but nothing waits behind a whole trial, which takes minutes.
    pub queued_steps: usize,
}

impl Default for DispatchConfig {
    fn default() -> Self {
        DispatchConfig {
            heartbeat_interval: Duration::from_millis(1000),
            worker_timeout: Duration::from_secs(5),
            eval_deadline: Duration::from_secs(900),
            max_message_bytes: 256 << 20,
            worker_security: ClientSecurity::default(),
            queued_steps: 1,
        }
    }
}

/// Where the pool finds a scene to send to a worker that has not loaded it.
pub type SceneLookup = Arc<dyn Fn(&str) -> Option<Arc<pb::SceneBundle>> + Send + Sync>;

/// One candidate waiting for, or running on, a worker.
struct Ticket {
    id: u64,
    job: String,
    request: Arc<pb::EvaluateRequest>,
    reply: oneshot::Sender<pb::CandidateResult>,
    attempts: u32,
    /// The job's queue slot (`--max-queued`), held while the candidate waits for a worker.
    slot: Option<OwnedSemaphorePermit>,
}

struct WorkerEntry {
    name: String,
    url: String,
    client: WorkerClient<AuthChannel>,
    threads: usize,
    running: HashMap<u64, (Ticket, AbortHandle)>,
    loaded: HashSet<String>,
    /// Ids of the frame-step start states the worker holds, as far as the pool knows: steps
    /// from them go without the state. A worker that evicted one says so and gets it again.
    states: LruCache<String, ()>,
    last_seen: Instant,
}

/// Start-state ids remembered per worker.
const STATES_PER_WORKER: usize = 4096;

impl WorkerEntry {
    /// Candidates it can take now: its free threads, and `queued_steps` more while it runs
    /// only frame steps.
    fn room(&self, queued_steps: usize) -> usize {
        let steps_only = self.running.values().all(|(t, _)| is_step(t));
        let capacity = self.threads + if steps_only { queued_steps } else { 0 };
        capacity.saturating_sub(self.running.len())
    }
}

/// Whether every candidate of the ticket is a frame step.
fn is_step(ticket: &Ticket) -> bool {
    let candidates = &ticket.request.candidates;
    !candidates.is_empty() && candidates.iter().all(|c| c.step.is_some())
}

/// Totals over every candidate a worker answered, for overhead accounting.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct DispatchStats {
    pub answered: u64,
    /// Σ time from sending a candidate to its answer, s.
    pub round_trip_s: f64,
    /// Σ time the workers say they spent evaluating, s.
    pub worker_s: f64,
    /// Candidates sent again: moved off a failed worker, or after the worker reloaded a scene.
    pub resent: u64,
}

#[derive(Default)]
struct State {
    stats: DispatchStats,
    workers: BTreeMap<String, WorkerEntry>,
    queues: BTreeMap<String, VecDeque<Ticket>>,
    /// The job served last, for round-robin.
    last_job: Option<String>,
    next_ticket: u64,
    metrics: DispatchMetrics,
}

/// A snapshot of one worker, for listings and tests.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WorkerInfo {
    pub id: String,
    pub name: String,
    pub url: String,
    pub threads: usize,
    /// Candidates sent and not yet answered, a frame step waiting for a thread among them.
    pub running: usize,
}

/// The worker pool. Cheap to clone; clones share the pool.
#[derive(Clone)]
pub struct Dispatcher {
    state: Arc<Mutex<State>>,
    config: DispatchConfig,
    scenes: SceneLookup,
}

/// A candidate submitted to the pool; dropping it withdraws the candidate.
pub struct Submission {
    receiver: oneshot::Receiver<pb::CandidateResult>,
    withdraw: Option<(Dispatcher, u64)>,
}

impl Submission {
    /// The worker's result; `None` only when the pool shut down.
    pub async fn result(mut self) -> Option<pb::CandidateResult> {
        let result = (&mut self.receiver).await.ok();
        self.withdraw = None;
        result
    }
}

impl Drop for Submission {
    fn drop(&mut self) {
        if let Some((pool, ticket)) = self.withdraw.take() {
            pool.withdraw(ticket);
        }
    }
}

impl Dispatcher {
    /// A pool with no workers yet; starts its reaper on the current tokio runtime.
    pub fn new(config: DispatchConfig, scenes: SceneLookup) -> Dispatcher {
        let pool = Dispatcher {
            state: Arc::new(Mutex::new(State::default())),
            config,
            scenes,
        };
        let reaper = pool.clone();
        let period = (pool.config.heartbeat_interval / 2).max(Duration::from_millis(50));
        tokio::spawn(async move {
            let mut tick = tokio::time::interval(period);
            loop {
                tick.tick().await;
                if Arc::strong_count(&reaper.state) == 1 {
                    return; // Every other handle is gone.
                }
                reaper.drop_silent_workers();
            }
        });
        pool
    }

    pub fn config(&self) -> &DispatchConfig {
        &self.config
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Adds a worker reachable at `url`; returns its id.
    pub fn register(&self, url: &str, name: &str, threads: usize) -> Result<String, String> {
        // The channel would accept any URI and only fail once a candidate is sent.
        let endpoint = self
            .config
            .worker_security
            .endpoint(url)
            .map_err(|e| e.to_string())?
            .connect_timeout(Duration::from_secs(5))
            .tcp_nodelay(true);
        let channel = self
            .config
            .worker_security
            .intercept(endpoint.connect_lazy());
        let client = WorkerClient::new(channel)
            .max_decoding_message_size(self.config.max_message_bytes)
            .max_encoding_message_size(self.config.max_message_bytes);
        let id = format!("w-{:016x}", rand::random::<u64>());
        let mut state = self.lock();
        // A worker that restarted at the same address replaces its old entry.
        let stale: Vec<String> = state
            .workers
            .iter()
            .filter(|(_, w)| w.url == url)
            .map(|(id, _)| id.clone())
            .collect();
        for old in stale {
            remove_worker(&mut state, &old, None, "it registered again");
        }
        info!(worker = %id, %url, %name, threads, "worker registered");
        state.workers.insert(
            id.clone(),
            WorkerEntry {
                name: name.to_string(),
                url: url.to_string(),
                client,
                threads: threads.max(1),
                running: HashMap::new(),
                loaded: HashSet::new(),
                states: LruCache::new(
                    std::num::NonZeroUsize::new(STATES_PER_WORKER)
                        .unwrap_or(std::num::NonZeroUsize::MIN),
                ),
                last_seen: Instant::now(),
            },
        );
        self.pump(&mut state);
        Ok(id)
    }

    /// Records a heartbeat; false when the worker is not (any more) registered.
    pub fn heartbeat(&self, worker: &str) -> bool {
        match self.lock().workers.get_mut(worker) {
            Some(w) => {
                w.last_seen = Instant::now();
                true
            }
            None => false,
        }
    }

    pub fn stats(&self) -> DispatchStats {
        self.lock().stats
    }

    /// The pool's evaluation counters (shared, not a copy).
    pub fn metrics(&self) -> DispatchMetrics {
        self.lock().metrics.clone()
    }

    /// Candidates waiting for a worker, over every job.
    pub fn queued(&self) -> usize {
        self.lock().queues.values().map(VecDeque::len).sum()
    }

    pub fn workers(&self) -> Vec<WorkerInfo> {
        self.lock()
            .workers
            .iter()
            .map(|(id, w)| WorkerInfo {
                id: id.clone(),
                name: w.name.clone(),
                url: w.url.clone(),
                threads: w.threads,
                running: w.running.len(),
            })
            .collect()
    }

    /// Queues one candidate of `job`.
    pub fn submit(&self, job: &str, request: pb::EvaluateRequest) -> Submission {
        self.enqueue(job, request, None)
    }

    /// Queues one candidate of `job` once the job has a free slot in `room`, so that a job
    /// keeps at most `room`'s permits of candidates queued; the slot frees when the candidate
    /// starts on a worker or is withdrawn.
    pub async fn submit_within(
        &self,
        job: &str,
        request: pb::EvaluateRequest,
        room: &Arc<Semaphore>,
    ) -> Submission {
        // Only a closed semaphore fails, and the job's is never closed: queue it anyway.
        let slot = Arc::clone(room).acquire_owned().await.ok();
        self.enqueue(job, request, slot)
    }

    fn enqueue(
        &self,
        job: &str,
        request: pb::EvaluateRequest,
        slot: Option<OwnedSemaphorePermit>,
    ) -> Submission {
        let (reply, receiver) = oneshot::channel();
        let mut state = self.lock();
        state.next_ticket += 1;
        let id = state.next_ticket;
        state
            .queues
            .entry(job.to_string())
            .or_default()
            .push_back(Ticket {
                id,
                job: job.to_string(),
                request: Arc::new(request),
                reply,
                attempts: 0,
                slot,
            });
        self.pump(&mut state);
        Submission {
            receiver,
            withdraw: Some((self.clone(), id)),
        }
    }

    /// Forgets a candidate nobody waits for any more, stopping it where it runs.
    fn withdraw(&self, ticket: u64) {
        let mut state = self.lock();
        let mut found = false;
        for queue in state.queues.values_mut() {
            let before = queue.len();
            queue.retain(|t| t.id != ticket);
            found |= queue.len() != before;
        }
        for w in state.workers.values_mut() {
            if let Some((_, abort)) = w.running.remove(&ticket) {
                abort.abort();
                found = true;
            }
        }
        if found {
            state.metrics.count(Outcome::Withdrawn);
        }
        state.queues.retain(|_, q| !q.is_empty());
        self.pump(&mut state);
    }

    fn drop_silent_workers(&self) {
        let mut state = self.lock();
        let timeout = self.config.worker_timeout;
        let silent: Vec<String> = state
            .workers
            .iter()
            .filter(|(_, w)| w.last_seen.elapsed() > timeout)
            .map(|(id, _)| id.clone())
            .collect();
        if silent.is_empty() {
            return;
        }
        for id in silent {
            remove_worker(&mut state, &id, None, "it missed its heartbeats");
        }
        self.pump(&mut state);
    }

    /// Starts queued candidates on workers with room.
    fn pump(&self, state: &mut State) {
        loop {
            let Some(worker_id) = roomiest(state, self.config.queued_steps) else {
                return;
            };
            let Some(mut ticket) = next_ticket(state) else {
                return;
            };
            // Leaving the queue frees the job's slot for its next candidate.
            ticket.slot = None;
            let Some(worker) = state.workers.get_mut(&worker_id) else {
                return;
            };
            let scene_id = ticket.request.scene_id.clone();
            let load = (!worker.loaded.contains(&scene_id))
                .then(|| (self.scenes)(&scene_id))
                .flatten();
            let request = without_held_states(&ticket.request, &mut worker.states);
            // A root span: pump runs inside the span of the call that just finished, and a
            // child of it would chain every call's span to the one before, without end.
            let span = info_span!(
                parent: None,
                "evaluate",
                job = %ticket.job,
                worker = %worker_id,
                ticket = ticket.id
            );
            let task = tokio::spawn(
                self.clone()
                    .run_ticket(
                        worker_id.clone(),
                        ticket.job.clone(),
                        ticket.id,
                        worker.client.clone(),
                        request,
                        load,
                    )
                    .instrument(span),
            );
            worker
                .running
                .insert(ticket.id, (ticket, task.abort_handle()));
        }
    }

    async fn run_ticket(
        self,
        worker: String,
        job: String,
        ticket: u64,
        mut client: WorkerClient<AuthChannel>,
        request: Arc<pb::EvaluateRequest>,
        load: Option<Arc<pb::SceneBundle>>,
    ) {
        let deadline = self.config.eval_deadline;
        let sent = Instant::now();
        let outcome = async {
            if let Some(scene) = load {
                let mut call = tonic::Request::new(pb::LoadSceneRequest {
                    scene: Some((*scene).clone()),
                });
                call.set_timeout(deadline);
                tag(&mut call, &job, &worker);
                let id = client.load_scene(call).await?.into_inner().scene_id;
                if id != request.scene_id {
                    return Err(tonic::Status::data_loss(format!(
                        "the worker loaded scene {id}, expected {}",
                        request.scene_id
                    )));
                }
                let mut state = self.lock();
                if let Some(w) = state.workers.get_mut(&worker) {
                    w.loaded.insert(id);
                }
            }
            let mut call = tonic::Request::new((*request).clone());
            call.set_timeout(deadline);
            tag(&mut call, &job, &worker);
            client.evaluate(call).await.map(tonic::Response::into_inner)
        };
        // The client enforces the deadline it sends (tonic answers `Cancelled`); the timer is
        // the backstop for a call stuck before it is sent.
        let missed = || {
            tonic::Status::deadline_exceeded(format!("no answer within the {deadline:?} deadline"))
        };
        let outcome = match tokio::time::timeout(deadline + Duration::from_secs(1), outcome).await {
            Ok(Err(status))
                if status.code() == Code::Cancelled && status.message().contains("Timeout") =>
            {
                Err(missed())
            }
            Ok(r) => r,
            Err(_) => Err(missed()),
        };

        let mut state = self.lock();
        let Some(entry) = state.workers.get_mut(&worker) else {
            return; // The worker was dropped and the candidate moved on.
        };
        let Some((ticket, _)) = entry.running.remove(&ticket) else {
            return; // Withdrawn.
        };
        let expected = request.candidates.first().map_or(0, |c| c.id);
        match outcome {
            Ok(response) => match response.results.as_slice() {
                [result] if result.id == expected => {
                    remember_states(&mut entry.states, &request, result);
                    state.metrics.count(Outcome::of(result));
                    state.metrics.round_trip(sent.elapsed());
                    state.stats.answered += 1;
                    state.stats.round_trip_s += sent.elapsed().as_secs_f64();
                    state.stats.worker_s += result.seconds;
                    let _ = ticket.reply.send(result.clone());
                }
                other => {
                    let ids: Vec<u64> = other.iter().map(|r| r.id).collect();
                    let reason =
                        format!("it answered candidates {ids:?} when sent candidate {expected}");
                    remove_worker(&mut state, &worker, Some(ticket), &reason);
                }
            },
            Err(status) if status.code() == Code::FailedPrecondition => {
                // The worker lost the scene or a step's start state (restarted or evicted
                // it): send it again.
                if status.message().contains("state_id") {
                    debug!(worker = %worker, "start state not held by the worker; resending");
                    for step in request.candidates.iter().filter_map(|c| c.step.as_ref()) {
                        entry.states.pop(&step.state_id);
                    }
                } else {
                    debug!(worker = %worker, "scene not loaded on the worker; reloading");
                    entry.loaded.remove(&request.scene_id);
                }
                requeue(&mut state, ticket);
            }
            Err(status) => {
                let reason = format!("{}: {}", code_name(status.code()), status.message());
                remove_worker(&mut state, &worker, Some(ticket), &reason);
            }
        }
        self.pump(&mut state);
    }
}

/// `request` as sent to a worker holding `held`: frame steps from a state it holds go
/// without it.
fn without_held_states(
    request: &Arc<pb::EvaluateRequest>,
    held: &mut LruCache<String, ()>,
) -> Arc<pb::EvaluateRequest> {
    let strip = |c: &pb::Candidate| {
        c.step
            .as_ref()
            .is_some_and(|s| s.state.is_some() && held.contains(&s.state_id))
    };
    if !request.candidates.iter().any(strip) {
        return Arc::clone(request);
    }
    let mut lean = (**request).clone();
    for step in lean.candidates.iter_mut().filter_map(|c| c.step.as_mut()) {
        if held.contains(&step.state_id) {
            held.promote(&step.state_id);
            step.state = None;
        }
    }
    Arc::new(lean)
}

/// Notes the states a worker holds after answering `request`: those it was sent, and the one
/// it kept.
fn remember_states(
    held: &mut LruCache<String, ()>,
    request: &pb::EvaluateRequest,
    result: &pb::CandidateResult,
) {
    for step in request.candidates.iter().filter_map(|c| c.step.as_ref()) {
        if step.state.is_some() {
            held.put(step.state_id.clone(), ());
        }
    }
    if let Some(kept) = result.step.as_ref().filter(|s| !s.state_id.is_empty()) {
        held.put(kept.state_id.clone(), ());
    }
}

/// Metadata keys naming the job and the worker (as the pool knows it) on calls to workers, so
/// that a worker's logs can say whose candidate they are about.
pub const JOB_HEADER: &str = "clothfit-job";
pub const WORKER_HEADER: &str = "clothfit-worker";

fn tag<T>(call: &mut tonic::Request<T>, job: &str, worker: &str) {
    // Job and worker ids are ASCII made here; an id that is not would only lose its tag.
    for (key, value) in [(JOB_HEADER, job), (WORKER_HEADER, worker)] {
        if let Ok(value) = value.parse() {
            call.metadata_mut().insert(key, value);
        }
    }
}

fn code_name(code: Code) -> String {
    format!("{code:?}")
}

/// The worker with the most room, if any has some.
fn roomiest(state: &State, queued_steps: usize) -> Option<String> {
    state
        .workers
        .iter()
        .map(|(id, w)| (id, w.room(queued_steps)))
        .filter(|&(_, room)| room > 0)
        .max_by_key(|&(_, room)| room)
        .map(|(id, _)| id.clone())
}

/// The next candidate, round-robin over the jobs that have one queued.
fn next_ticket(state: &mut State) -> Option<Ticket> {
    use std::ops::Bound::{Excluded, Unbounded};
    loop {
        // The first job after the last one served, wrapping around.
        let after = match &state.last_job {
            Some(last) => state
                .queues
                .range::<String, _>((Excluded(last), Unbounded))
                .next(),
            None => None,
        };
        let job = after.or_else(|| state.queues.iter().next())?.0.clone();
        let queue = state.queues.get_mut(&job)?;
        let ticket = queue.pop_front();
        if queue.is_empty() {
            state.queues.remove(&job);
        }
        match ticket {
            Some(t) if !t.reply.is_closed() => {
                state.last_job = Some(job);
                return Some(t);
            }
            _ => continue, // Nobody waits for it any more: the same job tries again.
        }
    }
}

/// Puts a candidate back at the front of its job's queue.
fn requeue(state: &mut State, mut ticket: Ticket) {
    ticket.attempts += 1;
    state.stats.resent += 1;
    state.metrics.count(Outcome::Resent);
    if ticket.attempts.is_multiple_of(5) {
        warn!(
            job = %ticket.job,
            attempts = ticket.attempts,
            "a candidate has failed on {} workers so far",
            ticket.attempts
        );
    }
    state
        .queues
        .entry(ticket.job.clone())
        .or_default()
        .push_front(ticket);
}

/// Drops a worker, putting its running candidates (and `failed`, the one it just failed, out
/// of its running set already) back in their queues.
fn remove_worker(state: &mut State, id: &str, failed: Option<Ticket>, reason: &str) {
    let Some(worker) = state.workers.remove(id) else {
        return;
    };
    let moved = worker.running.len() + usize::from(failed.is_some());
    warn!(worker = %id, url = %worker.url, moved, "dropping worker: {reason}");
    for (_, (ticket, abort)) in worker.running {
        abort.abort();
        requeue(state, ticket);
    }
    if let Some(ticket) = failed {
        requeue(state, ticket);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ticket(id: u64, job: &str) -> (Ticket, oneshot::Receiver<pb::CandidateResult>) {
        let (reply, receiver) = oneshot::channel();
        let ticket = Ticket {
            id,
            job: job.to_string(),
            request: Arc::new(pb::EvaluateRequest::default()),
            reply,
            attempts: 0,
            slot: None,
        };
        (ticket, receiver)
    }

    #[test]
    fn jobs_take_turns_and_withdrawn_candidates_are_skipped() {
        let mut state = State::default();
        let mut waiting = Vec::new();
        for (id, job) in [(1, "a"), (2, "a"), (3, "a"), (4, "b"), (5, "c"), (6, "c")] {
            let (t, r) = ticket(id, job);
            state
                .queues
                .entry(job.to_string())
                .or_default()
                .push_back(t);
            waiting.push((id, r));
        }
        // Nobody waits for candidate 5 any more.
        waiting.retain(|(id, _)| *id != 5);
        let order: Vec<u64> = std::iter::from_fn(|| next_ticket(&mut state))
            .map(|t| t.id)
            .collect();
        assert_eq!(order, [1, 4, 6, 2, 3]);
        assert!(state.queues.is_empty());
    }

    #[tokio::test]
    async fn a_job_keeps_at_most_its_slots_queued() {
        let none: SceneLookup = Arc::new(|_: &str| None);
        let pool = Dispatcher::new(DispatchConfig::default(), none);
        let room = Arc::new(Semaphore::new(2));
        let request = pb::EvaluateRequest::default;
        let first = pool.submit_within("a", request(), &room).await;
        let _second = pool.submit_within("a", request(), &room).await;
        let third = tokio::spawn({
            let (pool, room) = (pool.clone(), Arc::clone(&room));
            async move { pool.submit_within("a", request(), &room).await }
        });
        tokio::time::sleep(Duration::from_millis(100)).await;
        assert_eq!(pool.queued(), 2, "the third candidate must wait");
        assert!(!third.is_finished());
        // Withdrawing one (its job stopped waiting) makes room for the third.
        drop(first);
        let _third = tokio::time::timeout(Duration::from_secs(5), third)
            .await
            .expect("the third candidate gets the freed slot")
            .expect("joins");
        assert_eq!(pool.queued(), 2);
        assert_eq!(pool.metrics().total(Outcome::Withdrawn), 1);
        // Without a slot, candidates queue unbounded, as before.
        let _free = pool.submit("b", request());
        assert_eq!(pool.queued(), 3);
    }

    /// Records whether each call's span is a root.
    struct CallSpans(Arc<Mutex<Vec<bool>>>);

    impl<S: tracing::Subscriber> tracing_subscriber::Layer<S> for CallSpans {
        fn on_new_span(
            &self,
            attrs: &tracing::span::Attributes<'_>,
            _: &tracing::span::Id,
            _: tracing_subscriber::layer::Context<'_, S>,
        ) {
            if attrs.metadata().name() == "evaluate" {
                self.0
                    .lock()
                    .unwrap_or_else(|p| p.into_inner())
                    .push(attrs.is_root());
            }
        }
    }

    #[tokio::test]
    async fn a_call_span_is_a_root_not_a_child_of_the_span_it_was_started_in() {
        use tracing_subscriber::layer::SubscriberExt;
        // Calls are started from the end of the call before; chained spans closed one inside
        // the other overflowed the stack after some ten thousand calls.
        let seen = Arc::new(Mutex::new(Vec::new()));
        let subscriber = tracing_subscriber::registry().with(CallSpans(Arc::clone(&seen)));
        let _default = tracing::subscriber::set_default(subscriber);
        let none: SceneLookup = Arc::new(|_: &str| None);
        let pool = Dispatcher::new(DispatchConfig::default(), none);
        pool.register("http://127.0.0.1:9", "nowhere", 1)
            .expect("registers");
        let _submission = tracing::info_span!("the call before")
            .in_scope(|| pool.submit("a", pb::EvaluateRequest::default()));
        assert_eq!(*seen.lock().unwrap_or_else(|p| p.into_inner()), [true]);
    }

    /// A registered worker with `threads` threads and nothing running, at no address.
    fn idle_worker(threads: usize) -> WorkerEntry {
        let security = ClientSecurity::default();
        let url = "http://127.0.0.1:9";
        let endpoint = security.endpoint(url).expect("a valid URL");
        WorkerEntry {
            name: "idle".into(),
            url: url.into(),
            client: WorkerClient::new(security.intercept(endpoint.connect_lazy())),
            threads,
            running: HashMap::new(),
            loaded: HashSet::new(),
            states: LruCache::new(std::num::NonZeroUsize::MIN),
            last_seen: Instant::now(),
        }
    }

    /// Places queued candidates until no worker has room, marking each as running; returns
    /// the ids placed.
    fn place_all(state: &mut State, queued_steps: usize) -> Vec<u64> {
        let mut placed = Vec::new();
        while let Some(worker) = roomiest(state, queued_steps) {
            let Some(ticket) = next_ticket(state) else {
                break;
            };
            placed.push(ticket.id);
            let never = tokio::spawn(std::future::pending::<()>()).abort_handle();
            if let Some(w) = state.workers.get_mut(&worker) {
                w.running.insert(ticket.id, (ticket, never));
            }
        }
        placed
    }

    #[tokio::test]
    async fn a_worker_running_frame_steps_takes_one_more_but_nothing_waits_behind_a_whole_trial() {
        let step = || pb::EvaluateRequest {
            candidates: vec![pb::Candidate {
                step: Some(pb::FrameStep::default()),
                ..Default::default()
            }],
            ..Default::default()
        };
        let whole = || pb::EvaluateRequest {
            candidates: vec![pb::Candidate::default()],
            ..Default::default()
        };
        let mut state = State::default();
        state.workers.insert("w".into(), idle_worker(1));
        let mut waiting = Vec::new();
        let mut queue = |state: &mut State, id: u64, request: pb::EvaluateRequest| {
            let (mut t, r) = ticket(id, "a");
            t.request = Arc::new(request);
            state.queues.entry("a".into()).or_default().push_back(t);
            waiting.push(r);
        };
        for id in 1..=3 {
            queue(&mut state, id, step());
        }
        // Its thread takes one step and its own queue the next.
        assert_eq!(place_all(&mut state, 1), [1, 2]);
        let answer = |state: &mut State, id: u64| {
            state
                .workers
                .get_mut("w")
                .and_then(|w| w.running.remove(&id))
        };
        answer(&mut state, 1);
        queue(&mut state, 4, whole());
        queue(&mut state, 5, whole());
        // A whole trial may wait behind a step, but nothing waits behind a whole trial.
        assert_eq!(place_all(&mut state, 1), [3]);
        answer(&mut state, 2);
        assert_eq!(place_all(&mut state, 1), [4]);
        answer(&mut state, 3);
        assert_eq!(place_all(&mut state, 1), Vec::<u64>::new());
        answer(&mut state, 4);
        assert_eq!(place_all(&mut state, 1), [5]);
        // Without queued steps a worker takes only what its threads run.
        let mut state = State::default();
        state.workers.insert("w".into(), idle_worker(2));
        for id in 1..=3 {
            queue(&mut state, id, step());
        }
        assert_eq!(place_all(&mut state, 0), [1, 2]);
        assert_eq!(place_all(&mut state, 1), [3]);
    }

    #[test]
    fn a_requeued_candidate_goes_first_in_its_job() {
        let mut state = State::default();
        let (first, _r1) = ticket(1, "a");
        let (second, _r2) = ticket(2, "a");
        state
            .queues
            .entry("a".into())
            .or_default()
            .push_back(second);
        requeue(&mut state, first);
        assert_eq!(
            next_ticket(&mut state).map(|t| (t.id, t.attempts)),
            Some((1, 1))
        );
        assert_eq!(state.stats.resent, 1);
    }
}
