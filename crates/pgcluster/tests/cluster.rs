//! The embedded cluster against the system's PostgreSQL 15 + PostGIS: init, attach, restart,
//! stale pid recovery and the errors a user sees when something is missing.

use std::fs;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::Command;

use roadtruth_pgcluster::{Cluster, ClusterError, ClusterOptions, DEBIAN_BIN_DIR};

#[path = "../../../tests/support/skip.rs"]
mod skip;
use skip::skip_or_fail;

/// Whether the PostgreSQL 15 binaries are here; `skip_or_fail` when not.
fn postgres_present() -> bool {
    let initdb = Path::new(DEBIAN_BIN_DIR).join("initdb");
    if initdb.exists() {
        true
    } else {
        skip_or_fail(format_args!(
            "{} is absent (apt-get install -y postgresql-15)",
            initdb.display()
        ));
        false
    }
}

/// A temp dir that the `postgres` user can enter (the server runs as it when we are root).
fn open_tempdir() -> tempfile::TempDir {
    let dir = tempfile::Builder::new()
        .prefix("pgcluster-test-")
        .tempdir_in("/tmp")
        .expect("temp dir in /tmp");
    fs::set_permissions(dir.path(), fs::Permissions::from_mode(0o755)).expect("chmod 0755");
    dir
}

fn options(dir: &Path) -> ClusterOptions {
    ClusterOptions {
        bin_dir: Some(PathBuf::from(DEBIAN_BIN_DIR)),
        ..ClusterOptions::new(dir.join("postgres"))
    }
}

/// Runs `sql` through psql against `url`; returns the unaligned, tuples-only output.
fn psql(url: &str, sql: &str) -> String {
    let out = Command::new(Path::new(DEBIAN_BIN_DIR).join("psql"))
        .args([
            "-X",
            "-A",
            "-t",
            "-q",
            "-v",
            "ON_ERROR_STOP=1",
            "-d",
            url,
            "-c",
            sql,
        ])
        .output()
        .expect("psql runs");
    assert!(
        out.status.success(),
        "psql `{sql}` failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).trim().to_string()
}

fn postmaster_pid(cluster_dir: &Path) -> u32 {
    let text = fs::read_to_string(cluster_dir.join("data/postmaster.pid")).expect("pid file");
    text.lines()
        .next()
        .and_then(|l| l.trim().parse().ok())
        .expect("pid on line 1")
}

#[test]
fn a_fresh_cluster_starts_with_postgis_on_loopback() {
    if !postgres_present() {
        return;
    }
    let tmp = open_tempdir();
    let cluster = Cluster::start(&options(tmp.path())).expect("cluster starts");
    assert!(cluster.owned());
    let port = cluster.port();
    assert!(
        cluster.url().starts_with("postgres://roadtruth:")
            && cluster
                .url()
                .ends_with(&format!("@127.0.0.1:{port}/roadtruth")),
        "{}",
        cluster.redacted_url()
    );
    assert_eq!(
        cluster.redacted_url(),
        format!("postgres://roadtruth:***@127.0.0.1:{port}/roadtruth")
    );
    let password = cluster
        .url()
        .split_once("roadtruth:")
        .and_then(|(_, rest)| rest.split_once('@'))
        .map(|(password, _)| password)
        .expect("password in the URL");
    assert_eq!(password.len(), 48);
    assert!(!format!("{cluster:?}").contains(password));
    let version = psql(cluster.url(), "select postgis_version()");
    assert!(version.starts_with('3'), "postgis_version() = {version:?}");
    assert_eq!(psql(cluster.url(), "show listen_addresses"), "127.0.0.1");
    assert_eq!(psql(cluster.url(), "show server_encoding"), "UTF8");

    let dir = tmp.path().join("postgres");
    let dir_mode = fs::metadata(&dir).expect("dir").permissions().mode();
    assert_eq!(dir_mode & 0o777, 0o700);
    let pw_mode = fs::metadata(dir.join("password"))
        .expect("password file")
        .permissions()
        .mode();
    assert_eq!(pw_mode & 0o777, 0o600);
    assert!(cluster.log_path().exists());

    // A wrong password is refused: host connections use scram-sha-256.
    let wrong = format!("postgres://roadtruth:wrong@127.0.0.1:{port}/roadtruth");
    let out = Command::new(Path::new(DEBIAN_BIN_DIR).join("psql"))
        .args(["-X", "-d", &wrong, "-c", "select 1"])
        .output()
        .expect("psql runs");
    assert!(!out.status.success());

    cluster.stop().expect("stops");
    assert!(!dir.join("data/postmaster.pid").exists());
}

#[test]
fn a_second_start_attaches_to_the_running_server() {
    if !postgres_present() {
        return;
    }
    let tmp = open_tempdir();
    let first = Cluster::start(&options(tmp.path())).expect("first start");
    let second = Cluster::start(&options(tmp.path())).expect("second start attaches");
    assert!(first.owned());
    assert!(!second.owned());
    assert_eq!(second.port(), first.port());
    assert_eq!(second.url(), first.url());
    drop(second);
    // Dropping the attached handle left the server running.
    assert_eq!(psql(first.url(), "select 1"), "1");
    first.stop().expect("stops");
}

#[test]
fn data_survives_a_stop_and_a_new_start() {
    if !postgres_present() {
        return;
    }
    let tmp = open_tempdir();
    let cluster = Cluster::start(&options(tmp.path())).expect("first start");
    psql(
        cluster.url(),
        "create table kept (n int); insert into kept values (42)",
    );
    cluster.stop().expect("stops");

    let cluster = Cluster::start(&options(tmp.path())).expect("second start");
    assert!(cluster.owned());
    assert_eq!(psql(cluster.url(), "select n from kept"), "42");
}

#[test]
fn a_killed_postmaster_leaves_a_stale_pid_file_that_the_next_start_replaces() {
    if !postgres_present() {
        return;
    }
    let tmp = open_tempdir();
    let dir = tmp.path().join("postgres");
    let cluster = Cluster::start(&options(tmp.path())).expect("first start");
    psql(
        cluster.url(),
        "create table kept (n int); insert into kept values (7)",
    );
    let pid = postmaster_pid(&dir);
    let killed = Command::new("kill")
        .args(["-9", &pid.to_string()])
        .status()
        .expect("kill runs");
    assert!(killed.success());
    // The handle finds its server gone and does not fail on drop.
    drop(cluster);
    assert!(
        dir.join("data/postmaster.pid").exists(),
        "kill -9 leaves the pid file"
    );

    let cluster = Cluster::start(&options(tmp.path())).expect("start after kill -9");
    assert!(cluster.owned());
    assert_ne!(postmaster_pid(&dir), pid);
    assert_eq!(psql(cluster.url(), "select n from kept"), "7");
}

#[test]
fn a_pid_file_naming_another_process_is_stale() {
    if !postgres_present() {
        return;
    }
    let tmp = open_tempdir();
    let dir = tmp.path().join("postgres");
    let cluster = Cluster::start(&options(tmp.path())).expect("first start");
    cluster.stop().expect("stops");
    // Our own pid is alive but not a postgres.
    let pid_file = dir.join("data/postmaster.pid");
    fs::write(&pid_file, format!("{}\n/elsewhere\n", std::process::id())).expect("fake pid file");
    let cluster = Cluster::start(&options(tmp.path())).expect("start over a foreign pid");
    assert!(cluster.owned());
    assert_eq!(psql(cluster.url(), "select 1"), "1");
}

#[test]
fn a_taken_port_fails_with_the_end_of_the_server_log() {
    if !postgres_present() {
        return;
    }
    let tmp = open_tempdir();
    let taken = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let port = taken.local_addr().expect("addr").port();
    let err = Cluster::start(&ClusterOptions {
        port: Some(port),
        ..options(tmp.path())
    })
    .expect_err("port in use");
    let message = err.to_string();
    assert!(matches!(err, ClusterError::CommandFailed { .. }), "{err:?}");
    assert!(message.contains(&format!("port {port}")), "{message}");
    assert!(message.contains("could not bind"), "{message}");
    assert!(!tmp.path().join("postgres/data/postmaster.pid").exists());
}

#[test]
fn a_missing_bin_dir_names_the_binary_and_the_install_command() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let nowhere = tmp.path().join("no-such-bin");
    let options = ClusterOptions {
        bin_dir: Some(nowhere.clone()),
        ..ClusterOptions::new(tmp.path().join("postgres"))
    };
    let err = Cluster::start(&options).expect_err("no binaries");
    assert!(
        matches!(
            err,
            ClusterError::BinaryMissing {
                binary: "initdb",
                ..
            }
        ),
        "{err:?}"
    );
    let message = err.to_string();
    assert!(message.contains("`initdb`"), "{message}");
    assert!(
        message.contains(&nowhere.display().to_string()),
        "{message}"
    );
    assert!(
        message.contains("apt-get install -y postgresql-15"),
        "{message}"
    );
    assert!(
        !tmp.path().join("postgres").exists(),
        "nothing created before the check"
    );
}

#[test]
fn a_bad_database_name_is_refused() {
    let tmp = tempfile::tempdir().expect("temp dir");
    let options = ClusterOptions {
        database: "x'; drop".into(),
        ..ClusterOptions::new(tmp.path().join("postgres"))
    };
    let err = Cluster::start(&options).expect_err("bad name");
    assert!(
        matches!(err, ClusterError::InvalidDatabaseName { .. }),
        "{err:?}"
    );
}

#[test]
fn as_root_a_dir_postgres_cannot_enter_is_named_in_the_error() {
    if !postgres_present() {
        return;
    }
    let uid_line = fs::read_to_string("/proc/self/status")
        .expect("status")
        .lines()
        .find(|l| l.starts_with("Uid:"))
        .map(str::to_string)
        .expect("Uid line");
    if uid_line.split_whitespace().nth(2) != Some("0") {
        skip_or_fail("not root, so the server runs as us and no traversal check applies");
        return;
    }
    let tmp = open_tempdir();
    let closed = tmp.path().join("closed");
    fs::create_dir(&closed).expect("mkdir");
    fs::set_permissions(&closed, fs::Permissions::from_mode(0o700)).expect("chmod 0700");
    let err = Cluster::start(&options(&closed)).expect_err("postgres cannot enter");
    assert!(
        !closed.join("postgres").exists(),
        "nothing created in a refused directory"
    );
    let message = err.to_string();
    assert!(
        matches!(err, ClusterError::NotTraversable { .. }),
        "{err:?}"
    );
    assert!(message.contains(&closed.display().to_string()), "{message}");
    assert!(message.contains("chmod o+x"), "{message}");
}
