//! `GET /api/v1/models`.

use axum::Json;
use axum::extract::State;
use roadtruth_store::Model;

use crate::AppState;
use crate::page::Page;
use crate::problem::ApiError;

/// Every model, oldest first, in one page (there are few).
#[utoipa::path(get, path = "/api/v1/models", operation_id = "list_models", tag = "models", responses((status = 200, body = Page<Model>)))]
pub async fn list(State(state): State<AppState>) -> Result<Json<Page<Model>>, ApiError> {
    Ok(Json(Page::all(state.store.models().await?)))
}
