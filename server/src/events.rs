//! `GET /api/v1/evaluations/{id}/events`: live progress as server-sent events.
//!
//! The stream polls the store (every [`POLL`]) and sends a `progress` event whenever the
//! evaluation's status or counts change, the first one at once; when the evaluation is
//! finished (succeeded, failed or cancelled) it sends one `end` event with the final state and
//! closes. Each event's data is the evaluation as the list returns it (with `progress`). A
//! store failure ends the stream with an `error` event (its detail logged, not sent).

use std::convert::Infallible;
use std::time::Duration;

use axum::extract::State;
use axum::response::sse::{Event, KeepAlive, Sse};
use futures::Stream;
use roadtruth_store::{Evaluation, Store};
use uuid::Uuid;

use crate::AppState;
use crate::evaluations::EvaluationItem;
use crate::extract::ApiPath;
use crate::problem::{ApiError, Problem};

/// How often the stream looks at the evaluation.
pub const POLL: Duration = Duration::from_millis(500);

/// Statuses after which nothing changes any more.
pub const FINAL: &[&str] = &["succeeded", "failed", "cancelled"];

/// Live progress of one evaluation, until it is finished.
#[utoipa::path(get, path = "/api/v1/evaluations/{id}/events", operation_id = "evaluation_events", tag = "evaluations",
    params(("id" = Uuid, Path, description = "The evaluation's id")),
    responses(
        (status = 200, content_type = "text/event-stream", body = String,
         description = "Server-sent events: `progress` (data: the evaluation with its progress, sent on every change, the first at once), then one `end` (the final state) when it succeeded, failed or was cancelled; `error` if the server lost its database. Comments keep the connection alive."),
        (status = 404, body = Problem, content_type = "application/problem+json")))]
pub async fn events(
    State(state): State<AppState>,
    ApiPath(id): ApiPath<Uuid>,
) -> Result<Sse<impl Stream<Item = Result<Event, Infallible>>>, ApiError> {
    let Some(first) = state.store.evaluation(id).await? else {
        return Err(ApiError::not_found("evaluation", id));
    };
    Ok(Sse::new(progress(state.store, first)).keep_alive(KeepAlive::default()))
}

enum Step {
    /// Send this state first.
    First(Evaluation),
    /// Look again after a pause until the state differs from the last one sent.
    Poll {
        id: Uuid,
        last: (String, i64, i64),
    },
    Done,
}

fn key(e: &Evaluation) -> (String, i64, i64) {
    (e.status.clone(), e.frames_done, e.frames_scored)
}

fn named(name: &str, data: String) -> Event {
    Event::default().event(name).data(data)
}

/// The event for state `e` and what follows it: `end` and nothing for a final state, else
/// `progress` and another poll.
fn emit(e: Evaluation) -> (Result<Event, Infallible>, Step) {
    let (id, last) = (e.id, key(&e));
    let finished = FINAL.contains(&e.status.as_str());
    let data =
        serde_json::to_string(&EvaluationItem::from(e)).unwrap_or_else(|_| String::from("{}"));
    if finished {
        (Ok(named("end", data)), Step::Done)
    } else {
        (Ok(named("progress", data)), Step::Poll { id, last })
    }
}

fn progress(store: Store, first: Evaluation) -> impl Stream<Item = Result<Event, Infallible>> {
    futures::stream::unfold(Step::First(first), move |step| {
        let store = store.clone();
        async move {
            let (id, last) = match step {
                Step::Done => return None,
                Step::First(e) => return Some(emit(e)),
                Step::Poll { id, last } => (id, last),
            };
            loop {
                tokio::time::sleep(POLL).await;
                match store.evaluation(id).await {
                    Ok(Some(e)) if key(&e) != last => return Some(emit(e)),
                    Ok(Some(_)) => {}
                    Ok(None) => {
                        let gone = r#"{"detail":"the evaluation no longer exists"}"#;
                        return Some((Ok(named("error", gone.into())), Step::Done));
                    }
                    Err(e) => {
                        tracing::error!(evaluation = %id, error = %e, "evaluation events broke off");
                        let broke = r#"{"detail":"the server lost its database; reconnect"}"#;
                        return Some((Ok(named("error", broke.into())), Step::Done));
                    }
                }
            }
        }
    })
}
