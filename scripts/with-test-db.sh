#!/usr/bin/env bash
# Runs a command against a throwaway PostgreSQL 15 + PostGIS cluster on 127.0.0.1, then removes it.
#   scripts/with-test-db.sh cargo nextest run --workspace
# The command sees DATABASE_URL (a superuser, as #[sqlx::test] needs) and ROADTRUTH_TEST_PG_DIR.
# initdb refuses to run as root: as root the cluster runs as the unprivileged `postgres` user.
# Without PostgreSQL or PostGIS the command still runs, without DATABASE_URL: tests that need the
# database print SKIP (under CI, `CI` set, it fails instead).
set -euo pipefail

BIN="${ROADTRUTH_PG_BIN:-/usr/lib/postgresql/15/bin}"
if [ -n "${DATABASE_URL:-}" ]; then
  echo "== test db: using the given DATABASE_URL" >&2
  exec "$@"
fi
if [ ! -x "$BIN/initdb" ] || [ ! -f /usr/share/postgresql/15/extension/postgis.control ]; then
  case "${CI:-}" in
    "" | 0 | false | FALSE | False) ;;
    *)
      echo "== test db: FAILED: no PostgreSQL 15 + PostGIS here (apt-get install -y postgresql-15-postgis-3); CI requires them" >&2
      exit 3
      ;;
  esac
  echo "== test db: SKIP: no PostgreSQL 15 + PostGIS here (apt-get install -y postgresql-15-postgis-3); database tests will skip" >&2
  exec "$@"
fi

dir="$(mktemp -d /tmp/roadtruth-test-pg.XXXXXX)"
chmod 0755 "$dir"
as_pg=()
if [ "$(id -u)" -eq 0 ]; then
  chown postgres: "$dir"
  as_pg=(runuser -u postgres --)
fi
cleanup() {
  "${as_pg[@]}" "$BIN/pg_ctl" -D "$dir/data" -m immediate stop >/dev/null 2>&1 || true
  rm -rf "$dir"
}
trap cleanup EXIT

port="$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')"
password="$(head -c 18 /dev/urandom | base64 | tr -d '/+=')"
printf '%s\n' "$password" > "$dir/pw"
[ "${#as_pg[@]}" -eq 0 ] || chown postgres: "$dir/pw"
"${as_pg[@]}" "$BIN/initdb" -D "$dir/data" -U roadtruth --pwfile="$dir/pw" --auth-host=scram-sha-256 \
  --auth-local=trust -E UTF8 --locale=C >"$dir/initdb.log" 2>&1 || { cat "$dir/initdb.log" >&2; exit 3; }
# Many tests create databases at once (#[sqlx::test]): allow plenty of connections; durability is
# not needed for a throwaway cluster.
"${as_pg[@]}" "$BIN/pg_ctl" -D "$dir/data" -w -t 60 -l "$dir/postgres.log" \
  -o "-c listen_addresses=127.0.0.1 -p $port -k $dir -c max_connections=300 -c fsync=off -c synchronous_commit=off -c full_page_writes=off" \
  start >/dev/null || { cat "$dir/postgres.log" >&2; exit 3; }
export DATABASE_URL="postgres://roadtruth:${password}@127.0.0.1:${port}/postgres"
export ROADTRUTH_TEST_PG_DIR="$dir"
echo "== test db: PostgreSQL on 127.0.0.1:$port (cluster in $dir)" >&2
set +e
"$@"
rc=$?
set -e
exit $rc
