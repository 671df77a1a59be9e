//! Bearer tokens (SPEC §7, §11): every `/api/v1` route sits behind a [`RequireRole`] gate.
//!
//! A gate wraps a group of routes, so a route cannot be added to the group and forgotten:
//! `RequireRole(Role::Uploader).guard(uploads, &state)`. Handlers that need to know who called
//! take the [`Caller`] the gate leaves in the request.

use axum::Router;
use axum::extract::{FromRequestParts, Request, State};
use axum::http::request::Parts;
use axum::http::{HeaderMap, header};
use axum::middleware::{self, Next};
use axum::response::Response;
use roadtruth_store::Store;
pub use roadtruth_store::tokens::Role;

use crate::AppState;
use crate::problem::ApiError;

/// The least role a group of routes needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RequireRole(pub Role);

/// Who called: the role of the request's token (at least the gate's).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Caller {
    pub role: Role,
    /// The id of the token (what `owner` columns hold).
    pub token: uuid::Uuid,
}

#[derive(Debug, Clone)]
struct Gate {
    store: Store,
    needed: Role,
}

impl RequireRole {
    /// `routes`, each answering 401 without a valid token and 403 when its role is below this.
    pub fn guard(self, routes: Router<AppState>, state: &AppState) -> Router<AppState> {
        let gate = Gate {
            store: state.store.clone(),
            needed: self.0,
        };
        routes.route_layer(middleware::from_fn_with_state(gate, check))
    }
}

async fn check(
    State(gate): State<Gate>,
    mut request: Request,
    next: Next,
) -> Result<Response, ApiError> {
    let token = bearer(request.headers())?;
    let (id, role) = gate
        .store
        .authenticate_token(token)
        .await?
        .ok_or(ApiError::InvalidToken)?;
    if role < gate.needed {
        return Err(ApiError::Forbidden {
            needed: gate.needed,
            has: role,
        });
    }
    request.extensions_mut().insert(Caller { role, token: id });
    Ok(next.run(request).await)
}

/// The token of an `Authorization: Bearer <token>` header (the scheme is case-insensitive,
/// RFC 9110 §11.1).
fn bearer(headers: &HeaderMap) -> Result<&str, ApiError> {
    let value = headers
        .get(header::AUTHORIZATION)
        .ok_or(ApiError::MissingToken)?;
    let value = value.to_str().map_err(|_| ApiError::InvalidToken)?;
    let (scheme, token) = value.split_once(' ').ok_or(ApiError::InvalidToken)?;
    if !scheme.eq_ignore_ascii_case("bearer") {
        return Err(ApiError::MissingToken);
    }
    let token = token.trim();
    if token.is_empty() {
        return Err(ApiError::InvalidToken);
    }
    Ok(token)
}

/// The caller's token as a page needs it.
#[derive(Debug, serde::Serialize, utoipa::ToSchema)]
pub struct Session {
    /// `viewer`, `uploader` or `admin`: what the token may do (viewer < uploader < admin).
    pub role: &'static str,
}

/// The role of the request's token, so that a page can hide what the role cannot do.
#[utoipa::path(get, path = "/api/v1/session", operation_id = "get_session", tag = "meta",
    responses((status = 200, body = Session)))]
pub async fn session(caller: Caller) -> axum::Json<Session> {
    axum::Json(Session {
        role: caller.role.as_str(),
    })
}

impl<S: Send + Sync> FromRequestParts<S> for Caller {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut Parts, _state: &S) -> Result<Self, Self::Rejection> {
        parts.extensions.get::<Caller>().copied().ok_or_else(|| {
            ApiError::Internal("a handler takes a Caller but has no RequireRole gate".to_owned())
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use axum::http::HeaderValue;

    fn with(value: &'static str) -> HeaderMap {
        let mut h = HeaderMap::new();
        h.insert(header::AUTHORIZATION, HeaderValue::from_static(value));
        h
    }

    #[test]
    fn the_bearer_scheme_is_case_insensitive_and_others_count_as_no_token() {
        assert_eq!(bearer(&with("Bearer rt_abc")).ok(), Some("rt_abc"));
        assert_eq!(bearer(&with("bearer  rt_abc ")).ok(), Some("rt_abc"));
        assert!(matches!(
            bearer(&with("Basic dXNlcjpwdw==")),
            Err(ApiError::MissingToken)
        ));
        assert!(matches!(
            bearer(&with("Bearer ")),
            Err(ApiError::InvalidToken)
        ));
        assert!(matches!(
            bearer(&HeaderMap::new()),
            Err(ApiError::MissingToken)
        ));
    }
}
