# The one command surface. `make setup && make demo` for a newcomer; `make test` is what CI runs.
.PHONY: setup run demo tour test lint bench fuzz fmt

CARGO ?= cargo
export CARGO_TERM_COLOR ?= never

setup:
	scripts/setup.sh

# The service on this machine: embedded PostgreSQL + PostGIS, server, workers, a simulated drive
# evaluated with two models; prints the URL and a token. Ctrl-C stops it.
demo run:
	$(CARGO) build --release --locked --bin roadtruth
	target/release/roadtruth demo

# The offline tour: inspect the real recordings, simulate, `roadtruth eval` (no database).
tour:
	scripts/run-demo.sh

# nextest runs every unit, integration and end-to-end test against a throwaway PostgreSQL +
# PostGIS cluster on 127.0.0.1 (scripts/with-test-db.sh) (there are no doctests; a doctest
# run's "0 passed" line would be the last word CI reads).
test:
	scripts/with-test-db.sh $(CARGO) nextest run --workspace --locked --no-fail-fast

lint:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --workspace --all-targets --locked -- -D warnings

bench:
	scripts/bench.sh
	scripts/bench_pipeline.sh
	scripts/bench_service.sh

fuzz:
	scripts/fuzz.sh

fmt:
	$(CARGO) fmt --all
