//! [`Objects`]: one handle on the configured object store, whatever backend it is.

use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use bytes::Bytes;
use futures::{StreamExt, TryStreamExt};
use object_store::aws::{AmazonS3Builder, AmazonS3ConfigKey};
use object_store::local::LocalFileSystem;
use object_store::memory::InMemory;
use object_store::prefix::PrefixStore;
use object_store::{ObjectStore, ObjectStoreExt};
use url::Url;

use crate::error::ObjectsError;
use crate::key::ObjectKey;

/// The object store of the service: recordings, models and overlays.
///
/// Built from a URL ([`Objects::from_url`]): a local directory by default, S3-compatible
/// storage for `s3://` URLs, memory for tests. Every operation goes through the same
/// `object_store` code path, so what works on a directory works on S3. Cloning is cheap.
#[derive(Debug, Clone)]
pub struct Objects {
    inner: Arc<Inner>,
}

#[derive(Debug)]
struct Inner {
    store: Arc<dyn ObjectStore>,
    /// Set for the local filesystem backend, whose objects can be read in place.
    local: Option<Arc<LocalFileSystem>>,
    /// The store's URL without credentials, for messages.
    url: String,
}

/// Where a store URL points.
enum Location {
    Local(PathBuf),
    S3 {
        bucket: String,
        prefix: Option<ObjectKey>,
    },
    Memory,
}

impl Objects {
    /// Opens the store at `url`.
    ///
    /// - `file:///abs/dir`, or a plain filesystem path (relative paths are made absolute): a
    ///   local directory, created if missing. Writes are fsynced.
    /// - `s3://bucket` or `s3://bucket/prefix`: S3 or an S3-compatible server, configured from
    ///   the environment (`AWS_ACCESS_KEY_ID`, `AWS_SECRET_ACCESS_KEY`, `AWS_REGION`,
    ///   `AWS_ENDPOINT_URL` or `AWS_ENDPOINT`, `AWS_ALLOW_HTTP`, and the other `AWS_*`
    ///   variables object_store knows). Credentials never belong in the URL.
    /// - `memory://`: a store in memory, for tests.
    pub fn from_url(url: &str) -> Result<Self, ObjectsError> {
        Self::open(url, &[], true)
    }

    /// Opens the store at `url` with explicit S3 options (`endpoint`, `access_key_id`,
    /// `secret_access_key`, `region`, `allow_http`, or any other object_store S3 key), without
    /// reading the environment. Options are refused for other backends.
    pub fn from_url_with(url: &str, options: &[(&str, &str)]) -> Result<Self, ObjectsError> {
        Self::open(url, options, false)
    }

    fn open(url: &str, options: &[(&str, &str)], from_env: bool) -> Result<Self, ObjectsError> {
        let location = parse_location(url)?;
        if !options.is_empty() && !matches!(location, Location::S3 { .. }) {
            return Err(ObjectsError::InvalidUrl {
                url: redact_input(url),
                reason: format!(
                    "options ({}) apply to s3:// stores only",
                    options
                        .iter()
                        .map(|(k, _)| *k)
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            });
        }
        match location {
            Location::Memory => Ok(Self::new(
                Arc::new(InMemory::new()),
                None,
                "memory://".into(),
            )),
            Location::Local(dir) => Self::open_local(url, &dir),
            Location::S3 { bucket, prefix } => {
                let redacted = match &prefix {
                    Some(prefix) => format!("s3://{bucket}/{prefix}"),
                    None => format!("s3://{bucket}"),
                };
                let mut builder = if from_env {
                    AmazonS3Builder::from_env()
                } else {
                    AmazonS3Builder::new()
                };
                builder = builder.with_bucket_name(&bucket);
                for (key, value) in options {
                    let config_key: AmazonS3ConfigKey =
                        key.parse().map_err(|_| ObjectsError::InvalidUrl {
                            url: redacted.clone(),
                            reason: format!(
                                "unknown S3 option `{key}` (known: endpoint, region, \
                                 access_key_id, secret_access_key, allow_http, …)"
                            ),
                        })?;
                    builder = builder.with_config(config_key, *value);
                }
                let s3 = builder.build().map_err(|source| ObjectsError::Open {
                    url: redacted.clone(),
                    source,
                })?;
                let store: Arc<dyn ObjectStore> = match &prefix {
                    Some(prefix) => Arc::new(PrefixStore::new(s3, prefix.to_path())),
                    None => Arc::new(s3),
                };
                Ok(Self::new(store, None, redacted))
            }
        }
    }

    fn open_local(url: &str, dir: &Path) -> Result<Self, ObjectsError> {
        let invalid = |reason: String| ObjectsError::InvalidUrl {
            url: redact_input(url),
            reason,
        };
        let dir = std::path::absolute(dir)
            .map_err(|e| invalid(format!("cannot make {} absolute: {e}", dir.display())))?;
        std::fs::create_dir_all(&dir)
            .map_err(|e| invalid(format!("cannot create {}: {e}", dir.display())))?;
        let dir = std::fs::canonicalize(&dir)
            .map_err(|e| invalid(format!("cannot resolve {}: {e}", dir.display())))?;
        let redacted = Url::from_directory_path(&dir)
            .map_or_else(|()| format!("file://{}", dir.display()), String::from);
        let local = LocalFileSystem::new_with_prefix(&dir)
            .map_err(|source| ObjectsError::Open {
                url: redacted.clone(),
                source,
            })?
            .with_automatic_cleanup(true)
            .with_fsync(true);
        let local = Arc::new(local);
        Ok(Self::new(local.clone(), Some(local), redacted))
    }

    fn new(store: Arc<dyn ObjectStore>, local: Option<Arc<LocalFileSystem>>, url: String) -> Self {
        Self {
            inner: Arc::new(Inner { store, local, url }),
        }
    }

    /// The store's URL without credentials (`file:///srv/roadtruth/`, `s3://bucket/prefix`).
    #[must_use]
    pub fn redacted_url(&self) -> String {
        self.inner.url.clone()
    }

    /// Where the object `key` lives on disk, for the local filesystem backend (so readers can
    /// memory-map it in place instead of downloading it); `None` for other backends. The path
    /// is returned whether or not the object exists.
    #[must_use]
    pub fn local_path(&self, key: &ObjectKey) -> Option<PathBuf> {
        let local = self.inner.local.as_ref()?;
        local.path_to_filesystem(&key.to_path()).ok()
    }

    /// Stores `bytes` under `key`, replacing any object there, in one request.
    pub async fn put_bytes(&self, key: &ObjectKey, bytes: Bytes) -> Result<(), ObjectsError> {
        self.store()
            .put(&key.to_path(), bytes.into())
            .await
            .map_err(|e| self.error("put", key, e))?;
        Ok(())
    }

    /// The whole object `key`, in memory. For large objects use [`Objects::download`].
    pub async fn get_bytes(&self, key: &ObjectKey) -> Result<Bytes, ObjectsError> {
        let result = self
            .store()
            .get(&key.to_path())
            .await
            .map_err(|e| self.error("get", key, e))?;
        result.bytes().await.map_err(|e| self.error("get", key, e))
    }

    /// Bytes `range` of the object `key` (e.g. an MCAP summary at the end of a file).
    pub async fn get_range(
        &self,
        key: &ObjectKey,
        range: Range<u64>,
    ) -> Result<Bytes, ObjectsError> {
        self.store()
            .get_range(&key.to_path(), range)
            .await
            .map_err(|e| self.error("get a range of", key, e))
    }

    /// The size in bytes of the object `key`.
    pub async fn size(&self, key: &ObjectKey) -> Result<u64, ObjectsError> {
        let meta = self
            .store()
            .head(&key.to_path())
            .await
            .map_err(|e| self.error("head", key, e))?;
        Ok(meta.size)
    }

    /// Whether an object is stored under exactly `key` (not whether objects lie below it).
    pub async fn exists(&self, key: &ObjectKey) -> Result<bool, ObjectsError> {
        match self.size(key).await {
            Ok(_) => Ok(true),
            Err(ObjectsError::NotFound { .. }) => Ok(false),
            Err(e) => Err(e),
        }
    }

    /// Every object below `prefix` (`prefix/...`, whole segments only: `rec/ab` does not list
    /// `rec/abc/x`) with its size in bytes, sorted by key.
    pub async fn list(&self, prefix: &ObjectKey) -> Result<Vec<(ObjectKey, u64)>, ObjectsError> {
        let metas: Vec<_> = self
            .store()
            .list(Some(&prefix.to_path()))
            .try_collect()
            .await
            .map_err(|e| self.error("list", prefix, e))?;
        let mut objects = Vec::with_capacity(metas.len());
        for meta in metas {
            let key = ObjectKey::new(meta.location.as_ref())?;
            if key.strip_prefix(prefix).is_some() {
                objects.push((key, meta.size));
            }
        }
        objects.sort();
        Ok(objects)
    }

    /// Deletes the object `key`; deleting a missing object succeeds.
    pub async fn delete(&self, key: &ObjectKey) -> Result<(), ObjectsError> {
        match self.store().delete(&key.to_path()).await {
            Ok(()) | Err(object_store::Error::NotFound { .. }) => Ok(()),
            Err(e) => Err(self.error("delete", key, e)),
        }
    }

    /// Deletes every object below `prefix` and the object named `prefix` itself, so a
    /// recording is removed the same way whether it was stored as one file or as a folder.
    /// Objects that vanish meanwhile are not an error.
    pub async fn delete_prefix(&self, prefix: &ObjectKey) -> Result<(), ObjectsError> {
        let mut paths: Vec<_> = self
            .list(prefix)
            .await?
            .into_iter()
            .map(|(key, _)| key.to_path())
            .collect();
        // Only when it is an object: on the local filesystem `prefix` is usually a directory.
        if self.exists(prefix).await? {
            paths.push(prefix.to_path());
        }
        let mut deleted = self
            .store()
            .delete_stream(futures::stream::iter(paths.into_iter().map(Ok)).boxed());
        while let Some(result) = deleted.next().await {
            match result {
                Ok(_) | Err(object_store::Error::NotFound { .. }) => {}
                Err(e) => return Err(self.error("delete", prefix, e)),
            }
        }
        Ok(())
    }

    pub(crate) fn store(&self) -> &Arc<dyn ObjectStore> {
        &self.inner.store
    }

    /// The error of operation `op` on `key`: [`ObjectsError::NotFound`] when the store says
    /// so, [`ObjectsError::Store`] otherwise.
    pub(crate) fn error(
        &self,
        op: &'static str,
        key: &ObjectKey,
        source: object_store::Error,
    ) -> ObjectsError {
        match source {
            object_store::Error::NotFound { .. } => ObjectsError::NotFound {
                key: key.clone(),
                store: self.redacted_url(),
            },
            source => ObjectsError::Store {
                op,
                key: key.clone(),
                store: self.redacted_url(),
                source,
            },
        }
    }

    pub(crate) fn local_error(
        &self,
        op: &'static str,
        path: &Path,
        key: &ObjectKey,
        source: std::io::Error,
    ) -> ObjectsError {
        ObjectsError::Local {
            op,
            path: path.to_path_buf(),
            key: key.clone(),
            store: self.redacted_url(),
            source,
        }
    }
}

/// Which backend `url` names.
fn parse_location(url: &str) -> Result<Location, ObjectsError> {
    let invalid = |reason: &str| ObjectsError::InvalidUrl {
        url: redact_input(url),
        reason: reason.to_string(),
    };
    if url.is_empty() {
        return Err(invalid("it is empty"));
    }
    let parsed = match Url::parse(url) {
        Ok(parsed) => parsed,
        // No scheme at all: a plain path.
        Err(url::ParseError::RelativeUrlWithoutBase) => return Ok(Location::Local(url.into())),
        Err(_) if !url.contains("://") => return Ok(Location::Local(url.into())),
        Err(e) => return Err(invalid(&e.to_string())),
    };
    if !parsed.username().is_empty() || parsed.password().is_some() {
        return Err(invalid(
            "credentials do not belong in the URL; set AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY",
        ));
    }
    if parsed.query().is_some() || parsed.fragment().is_some() {
        return Err(invalid("a query or fragment is not supported"));
    }
    match parsed.scheme() {
        "memory" => {
            if parsed.host_str().is_some_and(|h| !h.is_empty())
                || !matches!(parsed.path(), "" | "/")
            {
                return Err(invalid("a memory store takes no name: use memory://"));
            }
            Ok(Location::Memory)
        }
        "file" => {
            if parsed
                .host_str()
                .is_some_and(|h| !h.is_empty() && h != "localhost")
            {
                return Err(invalid("only local file URLs (file:///dir) are supported"));
            }
            let path = parsed
                .to_file_path()
                .map_err(|()| invalid("not a local directory"))?;
            Ok(Location::Local(path))
        }
        "s3" | "s3a" => {
            let bucket = parsed
                .host_str()
                .filter(|b| !b.is_empty())
                .ok_or_else(|| invalid("no bucket: use s3://bucket or s3://bucket/prefix"))?
                .to_string();
            // The prefix as written, not as URL parsing normalised it (`/../x` would become `/x`).
            let after_scheme = url.split_once("://").map_or("", |(_, rest)| rest);
            let raw_path = after_scheme.find('/').map_or("", |i| &after_scheme[i..]);
            let prefix = raw_path.strip_prefix('/').unwrap_or(raw_path);
            let prefix = prefix.strip_suffix('/').unwrap_or(prefix);
            let prefix = if prefix.is_empty() {
                None
            } else {
                Some(ObjectKey::new(prefix).map_err(|e| invalid(&format!("bad prefix: {e}")))?)
            };
            Ok(Location::S3 { bucket, prefix })
        }
        // A single-letter or other scheme without "//" is more likely a relative path with a
        // colon in it than a URL.
        _ if !url.contains("://") => Ok(Location::Local(url.into())),
        other => Err(invalid(&format!(
            "unsupported scheme {other:?} (use a path, file://, s3:// or memory://)"
        ))),
    }
}

/// `url` with any password, user name and query removed, for error messages.
fn redact_input(url: &str) -> String {
    match Url::parse(url) {
        Ok(mut parsed) => {
            if !parsed.username().is_empty() || parsed.password().is_some() {
                // Cannot fail for URLs that had credentials: they have a host.
                let _ = parsed.set_username("REDACTED");
                let _ = parsed.set_password(None);
            }
            if parsed.query().is_some() {
                parsed.set_query(Some("REDACTED"));
            }
            parsed.to_string()
        }
        Err(_) => url.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn urls_name_their_backend() {
        assert!(matches!(parse_location("memory://"), Ok(Location::Memory)));
        assert!(
            matches!(parse_location("data/objects"), Ok(Location::Local(p)) if p == Path::new("data/objects"))
        );
        assert!(
            matches!(parse_location("/srv/x"), Ok(Location::Local(p)) if p == Path::new("/srv/x"))
        );
        assert!(
            matches!(parse_location("file:///srv/x"), Ok(Location::Local(p)) if p == Path::new("/srv/x"))
        );
        match parse_location("s3://bucket/a/b/") {
            Ok(Location::S3 { bucket, prefix }) => {
                assert_eq!(bucket, "bucket");
                assert_eq!(prefix.map(|p| p.to_string()).as_deref(), Some("a/b"));
            }
            _ => panic!("s3 URL not parsed"),
        }
        assert!(matches!(
            parse_location("s3://bucket"),
            Ok(Location::S3 { prefix: None, .. })
        ));
    }

    #[test]
    fn bad_urls_are_refused_without_echoing_secrets() {
        for (url, why) in [
            ("", "it is empty"),
            (
                "gs://bucket",
                "unsupported scheme \"gs\" (use a path, file://, s3:// or memory://)",
            ),
            ("s3://", "no bucket: use s3://bucket or s3://bucket/prefix"),
            (
                "s3://b/a//c",
                "bad prefix: invalid object key \"a//c\": it contains '//'",
            ),
            ("memory://x", "a memory store takes no name: use memory://"),
            ("s3://b/x?sig=1", "a query or fragment is not supported"),
        ] {
            match parse_location(url) {
                Err(ObjectsError::InvalidUrl { reason, .. }) => assert_eq!(reason, why, "{url}"),
                Err(other) => panic!("{url} gave {other}, not an invalid URL"),
                Ok(_) => panic!("{url} accepted"),
            }
        }
        match parse_location("s3://AKIA:topsecret@bucket/x") {
            Err(e) => {
                let message = e.to_string();
                assert!(!message.contains("topsecret"), "{message}");
                assert!(!message.contains("AKIA"), "{message}");
            }
            Ok(_) => panic!("credentials in the URL accepted"),
        }
    }
}
