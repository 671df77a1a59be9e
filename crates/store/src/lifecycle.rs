//! Deleting what a client stored: an evaluation (its frames and job go with its row), a
//! recording (its evaluations, their frames and its jobs go with it). One transaction per
//! deletion; the object-store keys it leaves to remove are returned, so the caller removes the
//! files after the rows are gone (a file left behind costs space, never a dangling row).

use uuid::Uuid;

use crate::{Result, Store};

/// Who asks to delete: an admin may delete anything, an uploader what its token stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Deleter<'a> {
    Admin,
    /// The id of the uploader's token (what `owner` columns hold).
    Owner(&'a str),
}

/// What a deletion did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Deletion {
    /// Gone; the object-store prefixes whose files belonged to it.
    Deleted { prefixes: Vec<String> },
    /// Not deleted: it is being worked on (the text says what).
    Busy(String),
    /// Not deleted: the token did not store it.
    NotOwner,
    /// There is no such row.
    Missing,
}

/// The object-store prefix of an evaluation's overlays (`worker::evaluate::overlay_key`).
fn evaluation_prefix(id: Uuid) -> String {
    format!("evaluations/{id}/")
}

fn may(deleter: Deleter<'_>, owner: Option<&str>) -> bool {
    match deleter {
        Deleter::Admin => true,
        Deleter::Owner(token) => owner == Some(token),
    }
}

impl Store {
    /// Notes which token started an evaluation (when it was created by this request).
    pub async fn set_evaluation_owner(&self, id: Uuid, owner: &str) -> Result<()> {
        sqlx::query("UPDATE evaluations SET owner = $2 WHERE id = $1 AND owner IS NULL")
            .bind(id)
            .bind(owner)
            .execute(&self.pool)
            .await?;
        Ok(())
    }

    /// Deletes an evaluation that is not queued or running, with its frames and job.
    pub async fn delete_evaluation(&self, id: Uuid, deleter: Deleter<'_>) -> Result<Deletion> {
        let mut tx = self.pool.begin().await?;
        let row: Option<(String, Option<String>)> =
            sqlx::query_as("SELECT status, owner FROM evaluations WHERE id = $1 FOR UPDATE")
                .bind(id)
                .fetch_optional(&mut *tx)
                .await?;
        let Some((status, owner)) = row else {
            return Ok(Deletion::Missing);
        };
        if !may(deleter, owner.as_deref()) {
            return Ok(Deletion::NotOwner);
        }
        if status == "queued" || status == "running" {
            return Ok(Deletion::Busy(format!(
                "evaluation {id} is {status}; cancel it first"
            )));
        }
        sqlx::query("DELETE FROM evaluations WHERE id = $1")
            .bind(id)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(Deletion::Deleted {
            prefixes: vec![evaluation_prefix(id)],
        })
    }

    /// Deletes a recording that is not being indexed and has no queued or running
    /// evaluation, with every evaluation of it (their frames and jobs) and its jobs.
    pub async fn delete_recording(&self, id: Uuid, deleter: Deleter<'_>) -> Result<Deletion> {
        let mut tx = self.pool.begin().await?;
        let row: Option<(String, bool, String, Option<String>)> = sqlx::query_as(
            "SELECT object_key, is_folder, status, owner FROM recordings WHERE id = $1 FOR UPDATE",
        )
        .bind(id)
        .fetch_optional(&mut *tx)
        .await?;
        let Some((object_key, is_folder, status, owner)) = row else {
            return Ok(Deletion::Missing);
        };
        if !may(deleter, owner.as_deref()) {
            return Ok(Deletion::NotOwner);
        }
        // Pending: its index job is not claimed and goes with the row.
        if status == "indexing" {
            return Ok(Deletion::Busy(format!(
                "recording {id} is being indexed; delete it once that is done"
            )));
        }
        let evaluations: Vec<(Uuid, String)> = sqlx::query_as(
            "SELECT id, status FROM evaluations WHERE recording_id = $1 ORDER BY id FOR UPDATE",
        )
        .bind(id)
        .fetch_all(&mut *tx)
        .await?;
        let live = evaluations
            .iter()
            .filter(|(_, s)| s == "queued" || s == "running")
            .count();
        if live > 0 {
            return Ok(Deletion::Busy(format!(
                "recording {id} has {live} queued or running evaluation(s); cancel them first"
            )));
        }
        sqlx::query("DELETE FROM recordings WHERE id = $1")
            .bind(id)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        let recording = if is_folder {
            format!("{}/", object_key.trim_end_matches('/'))
        } else {
            object_key
        };
        let mut prefixes = vec![recording];
        prefixes.extend(evaluations.iter().map(|(e, _)| evaluation_prefix(*e)));
        Ok(Deletion::Deleted { prefixes })
    }
}
