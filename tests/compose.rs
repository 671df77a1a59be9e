//! The deployment files (`docker-compose.yml`, `Dockerfile`, `.env.example`) against the binary.
//!
//! No container engine runs these files in CI, so this is what keeps them true: every roadtruth
//! service's subcommand, flags and `ROADTRUTH_*` variables are looked up in the built binary's
//! `--help`. Renaming a flag or an environment variable in `src/cli.rs` without updating the
//! deployment files makes these tests fail, which is the point: fix the files, not the test.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_yaml_ng::Value;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn read(rel: &str) -> String {
    let path = root().join(rel);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()))
}

/// `docker-compose.yml` with its `<<` merge keys applied, as compose applies them.
fn compose() -> Value {
    let mut value: Value =
        serde_yaml_ng::from_str(&read("docker-compose.yml")).expect("docker-compose.yml is YAML");
    value
        .apply_merge()
        .expect("docker-compose.yml's merge keys apply");
    value
}

/// One service of the compose file, as far as these tests look at it.
#[derive(Debug)]
struct Service {
    name: String,
    image: Option<String>,
    built_here: bool,
    /// The arguments after the image's entrypoint.
    command: Vec<String>,
    /// Values as written, `${...}` not yet substituted.
    environment: BTreeMap<String, String>,
    depends_on: BTreeSet<String>,
}

impl Service {
    /// The services that run the roadtruth image: built from the Dockerfile here, or named so.
    fn runs_roadtruth(&self) -> bool {
        self.built_here
            || self
                .image
                .as_deref()
                .is_some_and(|image| image.starts_with("roadtruth"))
    }

    /// The subcommand words (`serve`, `token create`): the arguments before the first flag.
    fn subcommand(&self) -> Vec<String> {
        self.command
            .iter()
            .take_while(|arg| !arg.starts_with('-'))
            .cloned()
            .collect()
    }

    /// The long flags of the command, without their `=value`.
    fn flags(&self) -> Vec<String> {
        self.command
            .iter()
            .filter(|arg| arg.starts_with("--"))
            .map(|arg| arg.split('=').next().unwrap_or(arg).to_owned())
            .collect()
    }
}

fn scalar(value: &Value, what: &str) -> String {
    match value {
        Value::String(s) => s.clone(),
        Value::Bool(b) => b.to_string(),
        Value::Number(n) => n.to_string(),
        other => panic!("{what}: expected a scalar, got {other:?}"),
    }
}

fn services() -> Vec<Service> {
    let compose = compose();
    let services = compose
        .get("services")
        .and_then(Value::as_mapping)
        .expect("docker-compose.yml has a services mapping");
    let mut out = Vec::new();
    for (name, service) in services {
        let name = scalar(name, "a service name");
        let command = match service.get("command") {
            None => Vec::new(),
            Some(Value::String(s)) => s.split_whitespace().map(str::to_owned).collect(),
            Some(Value::Sequence(args)) => args
                .iter()
                .map(|a| scalar(a, &format!("{name}'s command")))
                .collect(),
            Some(other) => panic!("{name}: command is neither a string nor a list: {other:?}"),
        };
        let environment = match service.get("environment") {
            None => BTreeMap::new(),
            Some(Value::Mapping(vars)) => vars
                .iter()
                .map(|(k, v)| {
                    let key = scalar(k, &format!("{name}'s environment"));
                    let value = if v.is_null() {
                        String::new()
                    } else {
                        scalar(v, &format!("{name}'s {key}"))
                    };
                    (key, value)
                })
                .collect(),
            Some(Value::Sequence(vars)) => vars
                .iter()
                .map(|v| {
                    let line = scalar(v, &format!("{name}'s environment"));
                    let (k, v) = line.split_once('=').unwrap_or((&line, ""));
                    (k.to_owned(), v.to_owned())
                })
                .collect(),
            Some(other) => panic!("{name}: environment is neither a mapping nor a list: {other:?}"),
        };
        let depends_on = match service.get("depends_on") {
            None => BTreeSet::new(),
            Some(Value::Mapping(deps)) => deps
                .keys()
                .map(|k| scalar(k, &format!("{name}'s depends_on")))
                .collect(),
            Some(Value::Sequence(deps)) => deps
                .iter()
                .map(|k| scalar(k, &format!("{name}'s depends_on")))
                .collect(),
            Some(other) => panic!("{name}: depends_on is neither a mapping nor a list: {other:?}"),
        };
        out.push(Service {
            image: service.get("image").map(|i| scalar(i, "image")),
            built_here: service.get("build").is_some(),
            name,
            command,
            environment,
            depends_on,
        });
    }
    out
}

fn roadtruth_services() -> Vec<Service> {
    let services: Vec<Service> = services()
        .into_iter()
        .filter(Service::runs_roadtruth)
        .collect();
    assert!(
        !services.is_empty(),
        "docker-compose.yml has no roadtruth service (none with `build:` or a roadtruth image)"
    );
    services
}

/// `roadtruth <sub> --help`, with runs of whitespace made single spaces so that a wrapped line
/// cannot hide a name. The environment is cleared so clap shows `[env: NAME=]` for every
/// variable, whatever the caller's environment holds.
fn help(sub: &[String]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_roadtruth"))
        .args(sub)
        .arg("--help")
        .env_clear()
        .output()
        .expect("the roadtruth binary runs");
    assert!(
        out.status.success(),
        "`roadtruth {} --help` exited with {}: the subcommand does not exist\n{}",
        sub.join(" "),
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

/// `needle` in `haystack`, not followed by a character that would make it a longer name
/// (`--listen` is not found in `--listen-backlog`).
fn contains_name(haystack: &str, needle: &str) -> bool {
    haystack.match_indices(needle).any(|(at, _)| {
        haystack[at + needle.len()..]
            .chars()
            .next()
            .is_none_or(|c| !(c.is_ascii_alphanumeric() || c == '-' || c == '_'))
    })
}

/// The `${NAME}`, `${NAME:-default}` and `${NAME:?message}` references of a compose file (`$$`
/// escapes, which reach the container's shell, are not references).
fn compose_references(text: &str) -> BTreeSet<String> {
    let bytes = text.as_bytes();
    let mut names = BTreeSet::new();
    let mut i = 0;
    while i + 1 < bytes.len() {
        if bytes[i] == b'$' && bytes[i + 1] == b'$' {
            i += 2;
        } else if bytes[i] == b'$' && bytes[i + 1] == b'{' {
            let name: String = text[i + 2..]
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
                .collect();
            names.insert(name);
            i += 2;
        } else {
            i += 1;
        }
    }
    names
}

/// `.env.example` as `KEY → value`.
fn env_example() -> BTreeMap<String, String> {
    read(".env.example")
        .lines()
        .map(str::trim)
        .filter(|line| !line.is_empty() && !line.starts_with('#'))
        .map(|line| {
            let (k, v) = line
                .split_once('=')
                .unwrap_or_else(|| panic!(".env.example: `{line}` is not KEY=VALUE"));
            (k.trim().to_owned(), v.trim().to_owned())
        })
        .collect()
}

/// `value` with its `${NAME...}` references replaced by `.env.example`'s values, as compose does
/// with a `.env` copied from it.
fn interpolate(value: &str, vars: &BTreeMap<String, String>) -> String {
    let mut out = String::new();
    let mut rest = value;
    while let Some(at) = rest.find("${") {
        out.push_str(&rest[..at]);
        let end = rest[at..]
            .find('}')
            .unwrap_or_else(|| panic!("unclosed `${{` in `{value}`"));
        let inner = &rest[at + 2..at + end];
        let name: String = inner
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        let replacement = vars
            .get(&name)
            .unwrap_or_else(|| panic!("`{value}` uses ${{{name}}}, which .env.example lacks"));
        out.push_str(replacement);
        rest = &rest[at + end + 1..];
    }
    out.push_str(rest);
    out
}

/// The Dockerfile's instructions, continuation lines joined and comments dropped.
fn dockerfile() -> Vec<String> {
    let mut instructions = Vec::new();
    let mut current = String::new();
    for line in read("Dockerfile").lines() {
        let trimmed = line.trim();
        if trimmed.starts_with('#') || (trimmed.is_empty() && current.is_empty()) {
            continue;
        }
        if let Some(head) = trimmed.strip_suffix('\\') {
            current.push_str(head);
            current.push(' ');
        } else {
            current.push_str(trimmed);
            if !current.trim().is_empty() {
                instructions.push(current.trim().to_owned());
            }
            current.clear();
        }
    }
    instructions
}

/// The `KEY=value` pairs of the Dockerfile's `ENV` instructions.
fn dockerfile_env() -> BTreeMap<String, String> {
    let mut vars = BTreeMap::new();
    for instruction in dockerfile() {
        let Some(args) = instruction.strip_prefix("ENV ") else {
            continue;
        };
        for pair in args.split_whitespace() {
            let (k, v) = pair
                .split_once('=')
                .unwrap_or_else(|| panic!("Dockerfile: write ENV as KEY=value, not `{pair}`"));
            vars.insert(k.to_owned(), v.to_owned());
        }
    }
    vars
}

/// The version `name==X` pins in `text`.
fn pin(text: &str, name: &str, what: &str) -> String {
    let needle = format!("{name}==");
    let at = text
        .find(&needle)
        .unwrap_or_else(|| panic!("{what} does not pin {name}"));
    text[at + needle.len()..]
        .chars()
        .take_while(|c| c.is_ascii_alphanumeric() || *c == '.')
        .collect()
}

#[test]
fn the_compose_file_runs_migrate_a_server_and_several_workers_beside_postgis_and_minio() {
    let services = services();
    let names: BTreeSet<&str> = services.iter().map(|s| s.name.as_str()).collect();
    for wanted in [
        "postgis",
        "minio",
        "minio-init",
        "migrate",
        "server",
        "worker",
    ] {
        assert!(names.contains(wanted), "no `{wanted}` service in {names:?}");
    }
    let roadtruth: BTreeSet<String> = roadtruth_services().into_iter().map(|s| s.name).collect();
    assert_eq!(
        roadtruth,
        BTreeSet::from(["migrate".into(), "server".into(), "worker".into()])
    );

    let by_name = |name: &str| {
        services
            .iter()
            .find(|s| s.name == name)
            .expect("listed above")
    };
    assert_eq!(by_name("migrate").subcommand(), ["migrate"]);
    assert_eq!(by_name("server").subcommand(), ["serve"]);
    assert_eq!(by_name("worker").subcommand(), ["work"]);
    // In a container the server must listen on every interface, not the default loopback.
    let server = &by_name("server").command;
    let listen = server
        .iter()
        .position(|a| a == "--listen")
        .and_then(|i| server.get(i + 1));
    assert_eq!(listen.map(String::as_str), Some("0.0.0.0:8080"));

    let compose = compose();
    let replicas = compose["services"]["worker"]["deploy"]["replicas"].as_u64();
    assert!(
        replicas.is_some_and(|n| n >= 2),
        "the worker service should run several replicas, has {replicas:?}"
    );
    let ports = compose["services"]["server"]["ports"]
        .as_sequence()
        .expect("the server publishes ports");
    assert!(
        ports.iter().any(|p| scalar(p, "a port").ends_with(":8080")),
        "the server does not publish port 8080: {ports:?}"
    );
}

#[test]
fn every_roadtruth_service_runs_a_subcommand_that_exists() {
    let entrypoint: Vec<String> = dockerfile()
        .into_iter()
        .filter_map(|i| i.strip_prefix("ENTRYPOINT ").map(str::to_owned))
        .collect();
    // The services' commands are the binary's arguments only because the image's entrypoint is
    // the binary: in the default image and in the GPU variant's stage alike.
    assert!(!entrypoint.is_empty(), "the Dockerfile has no ENTRYPOINT");
    assert!(
        entrypoint.iter().all(|e| e == r#"["roadtruth"]"#),
        "every stage's entrypoint is the binary: {entrypoint:?}"
    );
    for service in roadtruth_services() {
        let sub = service.subcommand();
        assert!(
            !sub.is_empty(),
            "{}: no subcommand in its command",
            service.name
        );
        help(&sub);
    }
}

// Renaming a flag in src/cli.rs (say `--concurrency` to `--jobs`) makes this fail until
// docker-compose.yml follows.
#[test]
fn every_flag_in_a_roadtruth_service_command_is_in_its_subcommands_help() {
    for service in roadtruth_services() {
        let sub = service.subcommand();
        let help = help(&sub);
        for flag in service.flags() {
            assert!(
                contains_name(&help, &flag),
                "{}: `roadtruth {}` has no {flag} (see its --help)",
                service.name,
                sub.join(" ")
            );
        }
    }
}

// Renaming an `env = "ROADTRUTH_..."` in src/cli.rs makes this fail: the service would set a
// variable nothing reads, and silently run with the default.
#[test]
fn every_roadtruth_variable_in_a_service_environment_is_read_by_its_subcommand() {
    for service in roadtruth_services() {
        let sub = service.subcommand();
        let help = help(&sub);
        for name in service
            .environment
            .keys()
            .filter(|k| k.starts_with("ROADTRUTH_"))
        {
            assert!(
                contains_name(&help, &format!("env: {name}")),
                "{}: `roadtruth {}` does not read {name} (no `env: {name}` in its --help)",
                service.name,
                sub.join(" ")
            );
        }
    }
}

#[test]
fn every_roadtruth_service_has_a_database_url_and_waits_for_postgis() {
    let vars = env_example();
    for service in roadtruth_services() {
        let url = service.environment.get("DATABASE_URL").unwrap_or_else(|| {
            panic!(
                "{}: no DATABASE_URL, so it would start a private database in its container",
                service.name
            )
        });
        assert_eq!(
            interpolate(url, &vars),
            "postgres://roadtruth:roadtruth@postgis:5432/roadtruth",
            "{}: DATABASE_URL with .env.example's values",
            service.name
        );
        assert!(
            contains_name(&help(&service.subcommand()), "env: DATABASE_URL"),
            "{}: its subcommand does not read DATABASE_URL",
            service.name
        );
        assert!(
            service.depends_on.contains("postgis"),
            "{}: does not depend on postgis ({:?})",
            service.name,
            service.depends_on
        );
    }
}

#[test]
fn the_services_object_store_is_the_bucket_minio_init_creates_and_its_aws_variables_configure_it() {
    let compose = compose();
    let init = scalar(
        &compose["services"]["minio-init"]["command"][0],
        "minio-init's command",
    );
    let vars = env_example();
    for service in roadtruth_services() {
        let url = service
            .environment
            .get("ROADTRUTH_OBJECT_STORE")
            .unwrap_or_else(|| panic!("{}: no ROADTRUTH_OBJECT_STORE", service.name));
        let bucket = url
            .strip_prefix("s3://")
            .and_then(|rest| rest.split('/').next())
            .unwrap_or_else(|| panic!("{}: {url} is not an s3:// URL", service.name));
        assert!(
            contains_name(&init, &format!("mb --ignore-existing store/{bucket}")),
            "minio-init does not create the bucket {bucket}: {init}"
        );
        // At run time object_store reads every AWS_* variable and silently skips a name it
        // does not know (AmazonS3Builder::from_env), so a misspelt one would go unnoticed there;
        // here each is passed as an explicit option, which refuses unknown names.
        let options: Vec<(String, String)> = service
            .environment
            .iter()
            .filter(|(k, _)| k.starts_with("AWS_"))
            .map(|(k, v)| (k.to_ascii_lowercase(), interpolate(v, &vars)))
            .collect();
        for wanted in [
            "aws_access_key_id",
            "aws_secret_access_key",
            "aws_endpoint_url",
        ] {
            assert!(
                options.iter().any(|(k, _)| k == wanted),
                "{}: no {} for the object store",
                service.name,
                wanted.to_ascii_uppercase()
            );
        }
        let options: Vec<(&str, &str)> = options
            .iter()
            .map(|(k, v)| (k.as_str(), v.as_str()))
            .collect();
        if let Err(e) = roadtruth_objects::Objects::from_url_with(url, &options) {
            panic!(
                "{}: the object store does not open with its AWS_* variables: {e}",
                service.name
            );
        }
    }
}

// The image's defaults must be variables `serve` reads, or they do nothing.
#[test]
fn every_roadtruth_variable_the_dockerfile_sets_is_read_by_serve() {
    let help = help(&["serve".to_owned()]);
    let vars = dockerfile_env();
    assert!(
        vars.contains_key("ROADTRUTH_ORT_LIBRARY"),
        "the Dockerfile does not point ROADTRUTH_ORT_LIBRARY at the ONNX Runtime it ships"
    );
    for name in vars.keys().filter(|k| k.starts_with("ROADTRUTH_")) {
        assert!(
            contains_name(&help, &format!("env: {name}")),
            "the Dockerfile sets {name}, which `roadtruth serve` does not read"
        );
    }
}

#[test]
fn the_dockerfile_ships_the_onnxruntime_version_the_venv_pins() {
    let pinned = pin(
        &read("scripts/requirements.txt"),
        "onnxruntime",
        "scripts/requirements.txt",
    );
    let installed = pin(&read("Dockerfile"), "onnxruntime", "the Dockerfile");
    assert_eq!(installed, pinned, "the Dockerfile's onnxruntime wheel");
    let library = PathBuf::from(&dockerfile_env()["ROADTRUTH_ORT_LIBRARY"]);
    assert_eq!(
        library.file_name().and_then(|n| n.to_str()),
        Some(format!("libonnxruntime.so.{pinned}").as_str())
    );
    // The library's directory is where the runtime stage copies the wheel's libraries to.
    let dir = library
        .parent()
        .map(Path::to_path_buf)
        .expect("an absolute path");
    let copied = dockerfile().into_iter().any(|i| {
        i.starts_with("COPY --from=builder ")
            && i.split_whitespace()
                .last()
                .is_some_and(|dest| Path::new(dest) == dir)
    });
    assert!(copied, "nothing is copied to {}", dir.display());
}

#[test]
fn every_key_of_env_example_is_used_by_the_compose_file_and_every_variable_it_uses_is_there() {
    let keys: BTreeSet<String> = env_example().into_keys().collect();
    let used = compose_references(&read("docker-compose.yml"));
    assert!(!used.is_empty(), "docker-compose.yml uses no ${{...}}");
    assert_eq!(
        keys, used,
        ".env.example's keys (left) against the ${{...}} of docker-compose.yml (right)"
    );
}

#[test]
fn the_helpers_find_names_and_references_the_way_compose_and_clap_write_them() {
    assert!(contains_name("--listen <LISTEN> x", "--listen"));
    assert!(!contains_name("--listen-backlog <N>", "--listen"));
    assert!(contains_name(
        "[env: ROADTRUTH_LISTEN=]",
        "env: ROADTRUTH_LISTEN"
    ));
    assert!(!contains_name(
        "[env: ROADTRUTH_LISTEN_X=]",
        "env: ROADTRUTH_LISTEN"
    ));
    assert_eq!(
        compose_references("a ${A:?x} b $${B} ${C:-d} $$D"),
        BTreeSet::from(["A".to_owned(), "C".to_owned()])
    );
    let vars = BTreeMap::from([("P".to_owned(), "pw".to_owned())]);
    assert_eq!(interpolate("u:${P:?set it}@h", &vars), "u:pw@h");
    let service = Service {
        name: "s".into(),
        image: None,
        built_here: true,
        command: ["token", "create", "--role=admin", "--name", "x"]
            .map(String::from)
            .to_vec(),
        environment: BTreeMap::new(),
        depends_on: BTreeSet::new(),
    };
    assert_eq!(service.subcommand(), ["token", "create"]);
    assert_eq!(service.flags(), ["--role", "--name"]);
}
