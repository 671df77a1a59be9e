//! Creating the application database and PostGIS in it, through `psql`.

use std::path::Path;

use crate::binaries::Binaries;
use crate::error::ClusterError;
use crate::{SUPERUSER, run};

/// Runs `sql` in `database` as the superuser over TCP on loopback; returns psql's unaligned,
/// tuples-only output.
pub(crate) fn psql(
    psql: &Path,
    port: u16,
    password: &str,
    database: &str,
    sql: &str,
) -> Result<String, ClusterError> {
    let mut cmd = std::process::Command::new(psql);
    crate::runas::scrub(&mut cmd);
    cmd.env("PGPASSWORD", password)
        .env("PGCONNECT_TIMEOUT", "10")
        .args(["-X", "-A", "-t", "-q", "-v", "ON_ERROR_STOP=1"])
        .args(["-h", "127.0.0.1", "-p", &port.to_string()])
        .args(["-U", SUPERUSER, "-d", database, "-c", sql]);
    let out = run(
        cmd,
        &format!("psql `{sql}` in database {database} on port {port}"),
        None,
    )?;
    Ok(String::from_utf8_lossy(&out.stdout).trim().to_string())
}

/// Creates `database` if missing and the postgis extension in it.
pub(crate) fn ensure_database(
    bins: &Binaries,
    port: u16,
    password: &str,
    database: &str,
) -> Result<(), ClusterError> {
    let psql = |db: &str, sql: &str| psql(&bins.psql, port, password, db, sql);
    // `database` was checked to be [A-Za-z0-9_-]+, so it can go into the SQL text.
    let exists = psql(
        "postgres",
        &format!("SELECT 1 FROM pg_database WHERE datname = '{database}'"),
    )?;
    if exists != "1" {
        tracing::info!(database, "creating the database");
        psql("postgres", &format!("CREATE DATABASE \"{database}\""))?;
    }
    let available = psql(
        database,
        "SELECT count(*) FROM pg_available_extensions WHERE name = 'postgis'",
    )?;
    if available == "0" {
        return Err(ClusterError::PostgisMissing {
            bin_dir: bins.dir.clone(),
        });
    }
    psql(database, "CREATE EXTENSION IF NOT EXISTS postgis")?;
    Ok(())
}

/// Checks that `name` is 1–63 ASCII letters, digits, `_` or `-`.
pub(crate) fn check_name(name: &str) -> Result<(), ClusterError> {
    let ok = (1..=63).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if ok {
        Ok(())
    } else {
        Err(ClusterError::InvalidDatabaseName {
            name: name.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::check_name;
    use crate::ClusterError;

    #[test]
    fn database_names_are_plain_identifiers() {
        assert!(check_name("roadtruth").is_ok());
        assert!(check_name("road_truth-2").is_ok());
        for bad in ["", "a'; drop", "x\"y", &"a".repeat(64)] {
            match check_name(bad) {
                Err(ClusterError::InvalidDatabaseName { name }) => assert_eq!(name, bad),
                other => panic!("{bad:?}: {other:?}"),
            }
        }
    }
}
