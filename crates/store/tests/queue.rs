//! The job queue against a real PostgreSQL (SPEC §6): exactly-once claims, leases, retries,
//! cancellation and wake-ups.

mod common;

use std::collections::HashSet;
use std::time::Duration;

use roadtruth_store::{Heartbeat, JobKind, JobStatus, QueueConfig, Store};
use sqlx::PgPool;

fn fast() -> QueueConfig {
    QueueConfig {
        lease: Duration::from_secs(30),
        backoff: Duration::from_millis(100),
        max_backoff: Duration::from_secs(1),
    }
}

/// Moves a job's lease (or its retry time) into the past, as if time had passed.
async fn expire(store: &Store, job: i64) {
    sqlx::query(
        "UPDATE jobs SET lease_expires_at = now() - interval '1 s',
             run_after = now() - interval '1 s' WHERE id = $1",
    )
    .bind(job)
    .execute(store.pool())
    .await
    .expect("job expired");
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn forty_jobs_claimed_by_eight_workers_at_once_go_out_exactly_once(pool: PgPool) {
    let store = Store::from_pool(pool);
    for i in 0..40 {
        common::recording(&store, &format!("drive-{i}")).await;
    }
    let mut tasks = Vec::new();
    for w in 0..8 {
        let store = store.clone();
        tasks.push(tokio::spawn(async move {
            let mut got = Vec::new();
            while let Some(job) = store.claim(&format!("w{w}"), &fast()).await.expect("claim") {
                assert_eq!(job.kind, JobKind::Index);
                assert_eq!(job.attempt, 1);
                assert!(store.succeed(&job).await.expect("succeed"));
                got.push(job.id);
            }
            got
        }));
    }
    let mut all = Vec::new();
    for t in tasks {
        all.extend(t.await.expect("task"));
    }
    let unique: HashSet<i64> = all.iter().copied().collect();
    assert_eq!(all.len(), 40, "every job claimed once");
    assert_eq!(unique.len(), 40, "no job claimed twice");
    assert_eq!(
        store.job_counts().await.expect("counts"),
        vec![("succeeded".to_owned(), 40)]
    );
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn an_expired_lease_hands_the_job_to_another_worker_and_the_first_can_no_longer_finish(
    pool: PgPool,
) {
    let store = Store::from_pool(pool);
    let evaluation = common::evaluation(&store, "drive").await;
    common::drop_index_jobs(&store).await;
    let first = store
        .claim("a", &fast())
        .await
        .expect("claim")
        .expect("a job");
    assert_eq!(first.evaluation_id, Some(evaluation));
    assert!(
        store.claim("b", &fast()).await.expect("claim").is_none(),
        "leased"
    );
    expire(&store, first.id).await;
    let second = store
        .claim("b", &fast())
        .await
        .expect("claim")
        .expect("reclaimed");
    assert_eq!(second.id, first.id);
    assert_eq!(second.attempt, 2);
    assert_eq!(
        store.heartbeat(&first, &fast()).await.expect("hb"),
        Heartbeat::Lost
    );
    assert!(
        !store.succeed(&first).await.expect("succeed"),
        "stale token refused"
    );
    assert_eq!(
        store
            .fail(&first, "late", true, &fast())
            .await
            .expect("fail"),
        None
    );
    assert_eq!(
        store.heartbeat(&second, &fast()).await.expect("hb"),
        Heartbeat::Held
    );
    assert!(store.succeed(&second).await.expect("succeed"));
    let job = store.job(first.id).await.expect("job").expect("exists");
    assert_eq!(job.status, JobStatus::Succeeded);
    let error = job.last_error.expect("the lost lease is recorded");
    assert!(
        error.contains("attempt 1: the worker stopped renewing its lease"),
        "{error}"
    );
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_job_failing_three_times_is_retried_with_backoff_then_failed_with_its_error(
    pool: PgPool,
) {
    let store = Store::from_pool(pool);
    let evaluation = common::evaluation(&store, "drive").await;
    common::drop_index_jobs(&store).await;
    let config = fast();
    for attempt in 1..=3 {
        let job = store
            .claim("w", &config)
            .await
            .expect("claim")
            .expect("due");
        assert_eq!(job.attempt, attempt);
        let status = store
            .fail(
                &job,
                &format!("object store unreachable ({attempt})"),
                true,
                &config,
            )
            .await
            .expect("fail");
        if attempt < 3 {
            assert_eq!(status, Some(JobStatus::Queued));
            // Not due before its backoff.
            assert!(store.claim("w", &config).await.expect("claim").is_none());
            let row = store.job(job.id).await.expect("job").expect("exists");
            let wait = (row.run_after - chrono::Utc::now()).num_milliseconds();
            let expected = config.backoff_after(attempt).as_millis() as i64;
            assert!(
                wait > expected - 80 && wait <= expected,
                "waits {wait} ms, backoff {expected}"
            );
            expire(&store, job.id).await;
        } else {
            assert_eq!(status, Some(JobStatus::Failed));
        }
    }
    assert!(store.claim("w", &config).await.expect("claim").is_none());
    let e = store
        .evaluation(evaluation)
        .await
        .expect("get")
        .expect("exists");
    assert_eq!(e.status, "failed");
    assert_eq!(e.error.as_deref(), Some("object store unreachable (3)"));
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_permanent_error_fails_at_once_and_a_dead_worker_on_the_last_attempt_fails_the_job(
    pool: PgPool,
) {
    let store = Store::from_pool(pool);
    let recording = common::recording(&store, "bad.bag").await;
    let job = store
        .claim("w", &fast())
        .await
        .expect("claim")
        .expect("index job");
    assert_eq!(job.recording_id, Some(recording));
    let status = store
        .fail(&job, "bad.bag: not a ROS bag (magic)", false, &fast())
        .await
        .expect("fail");
    assert_eq!(status, Some(JobStatus::Failed));
    let r = store
        .recording(recording)
        .await
        .expect("get")
        .expect("exists");
    assert_eq!(r.status, "failed");
    assert_eq!(r.error.as_deref(), Some("bad.bag: not a ROS bag (magic)"));

    let evaluation = common::evaluation(&store, "drive").await;
    common::drop_index_jobs(&store).await;
    sqlx::query("UPDATE jobs SET max_attempts = 1 WHERE evaluation_id = $1")
        .bind(evaluation)
        .execute(store.pool())
        .await
        .expect("one attempt");
    let job = store
        .claim("w", &fast())
        .await
        .expect("claim")
        .expect("eval job");
    expire(&store, job.id).await;
    assert!(store.claim("w2", &fast()).await.expect("claim").is_none());
    let e = store
        .evaluation(evaluation)
        .await
        .expect("get")
        .expect("exists");
    assert_eq!(e.status, "failed");
    assert!(
        e.error
            .expect("error")
            .contains("stopped renewing its lease")
    );
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn cancel_stops_a_queued_job_at_once_and_a_running_one_at_its_heartbeat(pool: PgPool) {
    let store = Store::from_pool(pool);
    let queued = common::evaluation(&store, "one").await;
    common::drop_index_jobs(&store).await;
    assert!(store.cancel_evaluation(queued).await.expect("cancel"));
    assert_eq!(
        store
            .evaluation(queued)
            .await
            .expect("get")
            .expect("e")
            .status,
        "cancelled"
    );
    assert!(store.claim("w", &fast()).await.expect("claim").is_none());
    assert!(!store.cancel_evaluation(queued).await.expect("cancel twice"));

    let running = common::evaluation(&store, "two").await;
    common::drop_index_jobs(&store).await;
    let job = store
        .claim("w", &fast())
        .await
        .expect("claim")
        .expect("job");
    store
        .start_evaluation(running, Some(10))
        .await
        .expect("start");
    assert!(store.cancel_evaluation(running).await.expect("cancel"));
    assert_eq!(
        store
            .evaluation(running)
            .await
            .expect("get")
            .expect("e")
            .status,
        "running"
    );
    assert_eq!(
        store.heartbeat(&job, &fast()).await.expect("hb"),
        Heartbeat::CancelRequested
    );
    assert!(store.cancelled(&job).await.expect("cancelled"));
    assert_eq!(
        store
            .evaluation(running)
            .await
            .expect("get")
            .expect("e")
            .status,
        "cancelled"
    );
}

#[sqlx::test(migrator = "roadtruth_store::MIGRATOR")]
async fn a_new_job_wakes_a_listening_worker(pool: PgPool) {
    let store = Store::from_pool(pool);
    let mut listener = store.listen().await.expect("listen");
    common::recording(&store, "drive").await;
    let note = tokio::time::timeout(Duration::from_secs(10), listener.recv())
        .await
        .expect("woken within 10 s")
        .expect("notification");
    assert_eq!(note.channel(), roadtruth_store::queue::CHANNEL);
    assert_eq!(note.payload(), "index");
    assert_eq!(store.next_due().await.expect("due"), Some(Duration::ZERO));
}
