//! API tokens (SPEC §7, §11): random, shown once, stored as their sha256 only.

use chrono::{DateTime, Utc};
use serde::{Deserialize, Serialize};
use uuid::Uuid;

use crate::{Result, Store, StoreError};

/// What a token may do; each role may do what the ones before it may.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Role {
    /// Reads.
    Viewer,
    /// Reads, uploads, evaluations.
    Uploader,
    /// Everything, tokens and deletion included.
    Admin,
}

impl Role {
    /// The stored name.
    #[must_use]
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Viewer => "viewer",
            Role::Uploader => "uploader",
            Role::Admin => "admin",
        }
    }

    /// Parses `viewer`, `uploader` or `admin`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "viewer" => Ok(Role::Viewer),
            "uploader" => Ok(Role::Uploader),
            "admin" => Ok(Role::Admin),
            other => Err(StoreError::Invalid(format!(
                "unknown role {other:?} (viewer, uploader or admin)"
            ))),
        }
    }
}

/// What is stored of a token.
#[derive(Debug, Clone, Serialize, sqlx::FromRow)]
pub struct TokenInfo {
    pub id: Uuid,
    pub role: String,
    pub name: String,
    pub created_at: DateTime<Utc>,
    /// The last request with the token, to within [`LAST_USED_RESOLUTION_S`].
    pub last_used_at: Option<DateTime<Utc>>,
    pub revoked_at: Option<DateTime<Utc>>,
}

/// How stale a token's `last_used_at` may be, in seconds: it is rewritten at most this often.
pub const LAST_USED_RESOLUTION_S: f64 = 60.0;

/// The digits of a token's hex text.
const HEX: &[u8; 16] = b"0123456789abcdef";

/// The prefix of every token, so a leaked one is recognisable in logs and scanners.
pub const TOKEN_PREFIX: &str = "rt_";

impl Store {
    /// Creates a token with `role`; the token itself is returned once and never stored.
    pub async fn create_token(&self, role: Role, name: &str) -> Result<(Uuid, String)> {
        // 256 random bits from the operating system's generator, as 64 hex digits.
        let mut secret = [0u8; 32];
        getrandom::fill(&mut secret)
            .map_err(|e| StoreError::Invalid(format!("no random bytes for a token: {e}")))?;
        let mut token = String::with_capacity(TOKEN_PREFIX.len() + 64);
        token.push_str(TOKEN_PREFIX);
        for byte in secret {
            token.push(char::from(HEX[usize::from(byte >> 4)]));
            token.push(char::from(HEX[usize::from(byte & 0x0f)]));
        }
        let id = Uuid::now_v7();
        sqlx::query(
            "INSERT INTO api_tokens (id, token_sha256, role, name) VALUES ($1, $2, $3, $4)",
        )
        .bind(id)
        .bind(crate::sha256_hex(token.as_bytes()))
        .bind(role.as_str())
        .bind(name)
        .execute(&self.pool)
        .await?;
        Ok((id, token))
    }

    /// The role of a valid, unrevoked token, or `None`. Its use is noted in `last_used_at`
    /// when that is more than [`LAST_USED_RESOLUTION_S`] old, so a busy client does not make
    /// every request a write (and a commit) on one row.
    pub async fn authenticate(&self, token: &str) -> Result<Option<Role>> {
        Ok(self.authenticate_token(token).await?.map(|(_, role)| role))
    }

    /// The id and role of a valid, unrevoked token (its last use noted as `authenticate`
    /// does); the id is what `owner` columns hold.
    pub async fn authenticate_token(&self, token: &str) -> Result<Option<(Uuid, Role)>> {
        if !token.starts_with(TOKEN_PREFIX) || token.len() > 128 {
            return Ok(None);
        }
        let row: Option<(Uuid, String)> = sqlx::query_as(
            "WITH t AS (
                 SELECT id, role, last_used_at FROM api_tokens
                 WHERE token_sha256 = $1 AND revoked_at IS NULL
             ), noted AS (
                 UPDATE api_tokens a SET last_used_at = now() FROM t
                 WHERE a.id = t.id AND a.revoked_at IS NULL
                   AND (t.last_used_at IS NULL
                        OR t.last_used_at < now() - make_interval(secs => $2))
             )
             SELECT id, role FROM t",
        )
        .bind(crate::sha256_hex(token.as_bytes()))
        .bind(LAST_USED_RESOLUTION_S)
        .fetch_optional(&self.pool)
        .await?;
        row.map(|(id, role)| Ok((id, Role::parse(&role)?)))
            .transpose()
    }

    /// Every token (never the token itself: it is not stored), oldest first.
    pub async fn tokens(&self) -> Result<Vec<TokenInfo>> {
        Ok(sqlx::query_as::<_, TokenInfo>(
            "SELECT id, role, name, created_at, last_used_at, revoked_at
             FROM api_tokens ORDER BY created_at, id",
        )
        .fetch_all(&self.pool)
        .await?)
    }

    /// Revokes a token by id; `false` when there was none to revoke.
    pub async fn revoke_token(&self, id: Uuid) -> Result<bool> {
        let done = sqlx::query(
            "UPDATE api_tokens SET revoked_at = now() WHERE id = $1 AND revoked_at IS NULL",
        )
        .bind(id)
        .execute(&self.pool)
        .await?;
        Ok(done.rows_affected() == 1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roles_are_ordered_by_what_they_may_do() {
        assert!(Role::Viewer < Role::Uploader && Role::Uploader < Role::Admin);
        assert_eq!(Role::parse("uploader").ok(), Some(Role::Uploader));
        match Role::parse("root") {
            Err(StoreError::Invalid(message)) => {
                assert_eq!(message, "unknown role \"root\" (viewer, uploader or admin)");
            }
            other => panic!("the role \"root\" gave {other:?}, not StoreError::Invalid"),
        }
    }
}
