//! Prometheus metrics of the coordinator, served over HTTP at `GET /metrics` (OpenMetrics text):
//!
//! - `clothfit_evaluations_total{outcome}`: candidates by what became of them: `completed`,
//!   `abandoned` (stopped early, past the job's best), `failed` (the simulation could not go
//!   on), `resent` (moved off a failed worker, or sent again after a scene reload) and
//!   `withdrawn` (the job stopped waiting: cancelled or finished).
//! - `clothfit_evaluation_seconds`: histogram of a candidate's round trip, from sending it to a
//!   worker to its answer.
//! - `clothfit_queued_candidates`: candidates waiting for a worker.
//! - `clothfit_workers_alive`: registered workers.
//! - `clothfit_jobs{state}`: jobs by state.
//!
//! The dispatcher counts evaluations as they happen; the gauges are read at each scrape.

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::Router;
use clothfit_proto as pb;
use prometheus_client::encoding::text::encode;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::{exponential_buckets, Histogram};
use prometheus_client::registry::{Registry, Unit};
use tokio::net::TcpListener;
use tracing::warn;

use super::jobs::state_name;
use super::server::CoordinatorService;

/// One label, e.g. `outcome="completed"`.
type Label = [(&'static str, &'static str); 1];

/// What became of a candidate the dispatcher handled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Outcome {
    Completed,
    Abandoned,
    Failed,
    Resent,
    Withdrawn,
}

impl Outcome {
    const ALL: [Outcome; 5] = [
        Outcome::Completed,
        Outcome::Abandoned,
        Outcome::Failed,
        Outcome::Resent,
        Outcome::Withdrawn,
    ];

    fn label(self) -> Label {
        let name = match self {
            Outcome::Completed => "completed",
            Outcome::Abandoned => "abandoned",
            Outcome::Failed => "failed",
            Outcome::Resent => "resent",
            Outcome::Withdrawn => "withdrawn",
        };
        [("outcome", name)]
    }

    /// How a worker's answer ended.
    pub fn of(result: &pb::CandidateResult) -> Outcome {
        match pb::CandidateStatus::try_from(result.status) {
            Ok(pb::CandidateStatus::Complete) => Outcome::Completed,
            Ok(pb::CandidateStatus::Abandoned) => Outcome::Abandoned,
            _ => Outcome::Failed,
        }
    }
}

/// The counters the dispatcher updates. Clones share their values.
#[derive(Clone, Debug)]
pub struct DispatchMetrics {
    evaluations: Family<Label, Counter>,
    round_trip: Histogram,
}

impl Default for DispatchMetrics {
    fn default() -> Self {
        let evaluations = Family::<Label, Counter>::default();
        // Every outcome shows from the start, at zero, so rates need no special case.
        for outcome in Outcome::ALL {
            drop(evaluations.get_or_create(&outcome.label()));
        }
        DispatchMetrics {
            evaluations,
            // 10 ms to about 11 min: a candidate is one inner fit, from a few frames to a clip.
            round_trip: Histogram::new(exponential_buckets(0.01, 2.0, 17)),
        }
    }
}

impl DispatchMetrics {
    pub fn count(&self, outcome: Outcome) {
        self.evaluations.get_or_create(&outcome.label()).inc();
    }

    pub fn round_trip(&self, took: Duration) {
        self.round_trip.observe(took.as_secs_f64());
    }

    /// How many candidates ended with `outcome` so far.
    pub fn total(&self, outcome: Outcome) -> u64 {
        self.evaluations.get_or_create(&outcome.label()).get()
    }
}

/// The registry behind `/metrics`, over one coordinator.
pub struct Metrics {
    service: CoordinatorService,
    registry: Registry,
    queued: Gauge,
    workers: Gauge,
    jobs: Family<Label, Gauge>,
}

/// Job states as their label values.
const STATES: [pb::JobState; 5] = [
    pb::JobState::Queued,
    pb::JobState::Running,
    pb::JobState::Succeeded,
    pb::JobState::Failed,
    pb::JobState::Cancelled,
];

impl Metrics {
    pub fn new(service: CoordinatorService) -> Metrics {
        let mut registry = Registry::with_prefix("clothfit");
        let dispatch = service.pool().metrics();
        registry.register(
            "evaluations",
            "Candidates by what became of them",
            dispatch.evaluations,
        );
        registry.register_with_unit(
            "evaluation",
            "Round trip of one candidate, from sending it to a worker to its answer",
            Unit::Seconds,
            dispatch.round_trip,
        );
        let (queued, workers) = (Gauge::default(), Gauge::default());
        let jobs = Family::<Label, Gauge>::default();
        registry.register(
            "queued_candidates",
            "Candidates waiting for a worker",
            queued.clone(),
        );
        registry.register("workers_alive", "Registered workers", workers.clone());
        registry.register("jobs", "Jobs by state", jobs.clone());
        Metrics {
            service,
            registry,
            queued,
            workers,
            jobs,
        }
    }

    /// The metrics in the OpenMetrics text format. Reads the job store: call it off the
    /// async threads.
    pub fn render(&self) -> Result<String, String> {
        let pool = self.service.pool();
        self.queued.set(pool.queued() as i64);
        self.workers.set(pool.workers().len() as i64);
        let jobs = self
            .service
            .jobs()
            .list()
            .map_err(|s| s.message().to_string())?;
        for state in STATES {
            let count = jobs.iter().filter(|j| j.state == state as i32).count();
            self.jobs
                .get_or_create(&[("state", state_name(state as i32))])
                .set(count as i64);
        }
        let mut text = String::new();
        encode(&mut text, &self.registry).map_err(|e| e.to_string())?;
        Ok(text)
    }
}

const CONTENT_TYPE: &str = "application/openmetrics-text; version=1.0.0; charset=utf-8";

/// Serves `GET /metrics` for `service` on `listener` until `shutdown`.
pub async fn serve_metrics(
    service: CoordinatorService,
    listener: TcpListener,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let metrics = Arc::new(Metrics::new(service));
    let app = Router::new().route(
        "/metrics",
        get(move || {
            let metrics = Arc::clone(&metrics);
            async move { scrape(metrics).await }
        }),
    );
    axum::serve(listener, app)
        .with_graceful_shutdown(shutdown)
        .await
}

async fn scrape(metrics: Arc<Metrics>) -> Response {
    let text = tokio::task::spawn_blocking(move || metrics.render())
        .await
        .map_err(|e| e.to_string())
        .and_then(|r| r);
    match text {
        Ok(text) => ([(header::CONTENT_TYPE, CONTENT_TYPE)], text).into_response(),
        Err(e) => {
            warn!("cannot render the metrics: {e}");
            (StatusCode::INTERNAL_SERVER_ERROR, e).into_response()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::service::{CoordinatorOptions, DispatchConfig};

    #[tokio::test]
    async fn every_family_is_rendered_with_its_values() {
        let service = CoordinatorService::start(&CoordinatorOptions {
            data: None,
            dispatch: DispatchConfig::default(),
            limits: Default::default(),
            security: Default::default(),
        })
        .expect("starts");
        let dispatch = service.pool().metrics();
        dispatch.count(Outcome::Completed);
        dispatch.count(Outcome::Completed);
        dispatch.count(Outcome::Resent);
        dispatch.round_trip(Duration::from_millis(30));
        let metrics = Metrics::new(service);
        let text = tokio::task::spawn_blocking(move || metrics.render())
            .await
            .expect("joins")
            .expect("renders");
        for line in [
            "clothfit_evaluations_total{outcome=\"completed\"} 2",
            "clothfit_evaluations_total{outcome=\"resent\"} 1",
            "clothfit_evaluations_total{outcome=\"withdrawn\"} 0",
            "clothfit_evaluation_seconds_count 1",
            "clothfit_evaluation_seconds_bucket{le=\"0.04\"} 1",
            "clothfit_evaluation_seconds_bucket{le=\"0.02\"} 0",
            "clothfit_queued_candidates 0",
            "clothfit_workers_alive 0",
            "clothfit_jobs{state=\"running\"} 0",
        ] {
            assert!(text.contains(line), "no `{line}` in\n{text}");
        }
    }
}
