//! Models: the segmentation sources an evaluation scores (SPEC §2).

use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use uuid::Uuid;

use crate::{Result, Store, StoreError};

/// The three kinds of segmentation source.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelKind {
    /// Label images inside the recording, on a topic.
    LabelTopic,
    /// One label PNG per frame, in a folder stored in the object store.
    LabelDir,
    /// An ONNX model with its manifest, stored in the object store.
    Onnx,
}

impl ModelKind {
    /// The name stored in the database.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            ModelKind::LabelTopic => "label_topic",
            ModelKind::LabelDir => "label_dir",
            ModelKind::Onnx => "onnx",
        }
    }

    /// Parses a stored name.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "label_topic" => Ok(ModelKind::LabelTopic),
            "label_dir" => Ok(ModelKind::LabelDir),
            "onnx" => Ok(ModelKind::Onnx),
            other => Err(StoreError::Invalid(format!("unknown model kind {other:?}"))),
        }
    }
}

/// A model to store.
#[derive(Debug, Clone)]
pub struct NewModel {
    pub name: String,
    pub kind: ModelKind,
    /// The topic name (label topic) or the content sha256 (label folder, ONNX).
    pub identity: String,
    /// The ONNX manifest (TOML as JSON); `null` for label sources.
    pub manifest: Option<serde_json::Value>,
    /// Where the model's files are (label folder prefix, or the prefix holding manifest + weights).
    pub object_key: Option<String>,
    pub sha256: Option<String>,
}

/// A stored model.
#[derive(Debug, Clone, Serialize, sqlx::FromRow, utoipa::ToSchema)]
pub struct Model {
    pub id: Uuid,
    pub name: String,
    pub kind: String,
    pub identity: String,
    /// The ONNX manifest (TOML as JSON); `null` for label sources.
    #[schema(value_type = Option<Object>)]
    pub manifest: Option<serde_json::Value>,
    #[serde(skip)]
    pub object_key: Option<String>,
    pub sha256: Option<String>,
    pub created_at: DateTime<Utc>,
}

/// What [`Store::delete_model`] did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ModelDeletion {
    /// Deleted; its files (if any) are under this object key prefix.
    Deleted { object_key: Option<String> },
    /// Not deleted: this many evaluations use it.
    InUse { evaluations: i64 },
    /// There is no such model.
    Missing,
}

impl Model {
    /// The kind, parsed.
    pub fn kind(&self) -> Result<ModelKind> {
        ModelKind::parse(&self.kind)
    }
}

impl Store {
    /// Stores a model, or returns the one already stored with the same kind and identity
    /// (and `false`).
    pub async fn add_model(&self, new: &NewModel) -> Result<(Model, bool)> {
        let id = Uuid::now_v7();
        let model = sqlx::query_as::<_, Model>(
            "INSERT INTO models (id, name, kind, identity, manifest, object_key, sha256)
             VALUES ($1, $2, $3, $4, $5, $6, $7)
             ON CONFLICT (kind, identity) DO UPDATE SET name = models.name
             RETURNING id, name, kind, identity, manifest, object_key, sha256, created_at",
        )
        .bind(id)
        .bind(&new.name)
        .bind(new.kind.as_str())
        .bind(&new.identity)
        .bind(&new.manifest)
        .bind(&new.object_key)
        .bind(&new.sha256)
        .fetch_one(&self.pool)
        .await?;
        // The fresh id comes back only from an insert.
        let inserted = model.id == id;
        Ok((model, inserted))
    }

    /// Deletes a model no evaluation uses. The caller removes its files
    /// ([`ModelDeletion::Deleted`] names them).
    pub async fn delete_model(&self, id: Uuid) -> Result<ModelDeletion> {
        let mut tx = self.pool.begin().await?;
        let key: Option<Option<String>> =
            sqlx::query_scalar("SELECT object_key FROM models WHERE id = $1 FOR UPDATE")
                .bind(id)
                .fetch_optional(&mut *tx)
                .await?;
        let Some(object_key) = key else {
            return Ok(ModelDeletion::Missing);
        };
        let evaluations: i64 =
            sqlx::query_scalar("SELECT count(*) FROM evaluations WHERE model_id = $1")
                .bind(id)
                .fetch_one(&mut *tx)
                .await?;
        if evaluations > 0 {
            return Ok(ModelDeletion::InUse { evaluations });
        }
        sqlx::query("DELETE FROM models WHERE id = $1")
            .bind(id)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(ModelDeletion::Deleted { object_key })
    }

    /// The model with this id.
    pub async fn model(&self, id: Uuid) -> Result<Option<Model>> {
        Ok(sqlx::query_as::<_, Model>(
            "SELECT id, name, kind, identity, manifest, object_key, sha256, created_at
             FROM models WHERE id = $1",
        )
        .bind(id)
        .fetch_optional(&self.pool)
        .await?)
    }

    /// Every model, oldest first.
    pub async fn models(&self) -> Result<Vec<Model>> {
        Ok(sqlx::query_as::<_, Model>(
            "SELECT id, name, kind, identity, manifest, object_key, sha256, created_at
             FROM models ORDER BY created_at, id",
        )
        .fetch_all(&self.pool)
        .await?)
    }
}
