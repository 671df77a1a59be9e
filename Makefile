# The one command surface. `make setup && make run` for a newcomer; `make test` is what CI runs.
.PHONY: setup run demo test lint bench fuzz fmt

CARGO ?= cargo
export CARGO_TERM_COLOR ?= never

setup:
	scripts/setup.sh

run:
	scripts/run-demo.sh

demo: run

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

fuzz:
	scripts/fuzz.sh

fmt:
	$(CARGO) fmt --all
