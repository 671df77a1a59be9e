# The one command surface. `make setup && make run` for a newcomer; `make test` is what CI runs.
.PHONY: setup run demo test lint bench fuzz fmt

CARGO ?= cargo
export CARGO_TERM_COLOR ?= never

setup:
	scripts/setup.sh

run:
	scripts/run-demo.sh

demo: run

test:
	$(CARGO) nextest run --workspace --locked --no-fail-fast
	$(CARGO) test --workspace --locked --doc

lint:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --workspace --all-targets --locked -- -D warnings

bench:
	scripts/bench.sh

fuzz:
	scripts/fuzz.sh

fmt:
	$(CARGO) fmt --all
