# syntax=docker/dockerfile:1
# The roadtruth image: the one binary plus the ONNX Runtime library it loads at run time.
# docker-compose.yml builds it (`docker compose build`); alone: `docker build -t roadtruth .`.
# tests/compose.rs checks the ROADTRUTH_* names below against `roadtruth serve --help` and the
# onnxruntime pin against scripts/requirements.txt.

# ---- build ------------------------------------------------------------------------------------
FROM rust:1.95-bookworm AS builder

# ONNX Runtime: Debian has no package for it, and `ort` is built with `load-dynamic`, so the
# library comes from the same PyPI wheel `make setup` installs (scripts/requirements.txt).
# --no-deps: only the wheel's shared library is wanted, not numpy and the Python bindings' needs.
RUN apt-get update \
 && apt-get install -y --no-install-recommends python3-venv \
 && rm -rf /var/lib/apt/lists/*
RUN python3 -m venv /opt/ort-venv \
 && /opt/ort-venv/bin/pip install --no-cache-dir --no-deps onnxruntime==1.31.1 \
 && mkdir -p /opt/onnxruntime \
 && cp /opt/ort-venv/lib/python3*/site-packages/onnxruntime/capi/libonnxruntime.so* /opt/onnxruntime/

WORKDIR /src
COPY . .
# The caches keep the registry and incremental artefacts between builds; the binary is copied
# out of the cached target directory because cache mounts are not part of the image.
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    cargo build --release --locked --bin roadtruth \
 && cp target/release/roadtruth /usr/local/bin/roadtruth

# ---- GPU variant: `docker build --target gpu -t roadtruth:gpu .` ------------------------------
# The same binary with the onnxruntime-gpu wheel's library (CUDA and TensorRT execution
# providers) on NVIDIA's CUDA 12 + cuDNN 9 runtime image; run it with `docker run --gpus all`
# (NVIDIA Container Toolkit). Ubuntu 24.04, because the binary is built against bookworm's
# glibc 2.36. Not built by `docker compose build` (the default target is the last stage).
# The tag and the wheel's CUDA needs were not checked on a GPU machine here: see README, "GPU".
FROM python:3.11-slim-bookworm AS ort-gpu
RUN pip install --no-cache-dir --no-deps onnxruntime-gpu==1.31.1 \
 && mkdir -p /opt/onnxruntime \
 && cp /usr/local/lib/python3.11/site-packages/onnxruntime/capi/libonnxruntime*.so* /opt/onnxruntime/

FROM nvidia/cuda:12.8.1-cudnn-runtime-ubuntu24.04 AS gpu
RUN apt-get update \
 && apt-get install -y --no-install-recommends ca-certificates libstdc++6 \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --home-dir /var/lib/roadtruth roadtruth \
 && mkdir -p /var/lib/roadtruth \
 && chown roadtruth:roadtruth /var/lib/roadtruth
COPY --from=ort-gpu /opt/onnxruntime/ /usr/local/lib/onnxruntime/
COPY --from=builder /usr/local/bin/roadtruth /usr/local/bin/roadtruth
# The providers' own libraries (libonnxruntime_providers_cuda.so, …) sit beside the main one.
ENV ROADTRUTH_ORT_LIBRARY=/usr/local/lib/onnxruntime/libonnxruntime.so.1.31.1 \
    ROADTRUTH_DEVICE=cuda \
    ROADTRUTH_DATA_DIR=/var/lib/roadtruth \
    RUST_LOG=info
USER roadtruth
WORKDIR /var/lib/roadtruth
EXPOSE 8080
ENTRYPOINT ["roadtruth"]
CMD ["--help"]

# ---- run --------------------------------------------------------------------------------------
FROM debian:bookworm-slim

# ca-certificates: TLS to S3 and PostgreSQL; libstdc++6: libonnxruntime.so links it.
RUN apt-get update \
 && apt-get install -y --no-install-recommends ca-certificates libstdc++6 \
 && rm -rf /var/lib/apt/lists/* \
 && useradd --system --uid 10001 --home-dir /var/lib/roadtruth roadtruth \
 && mkdir -p /var/lib/roadtruth \
 && chown roadtruth:roadtruth /var/lib/roadtruth

COPY --from=builder /opt/onnxruntime/ /usr/local/lib/onnxruntime/
COPY --from=builder /usr/local/bin/roadtruth /usr/local/bin/roadtruth

# The data directory is scratch space here: the database and the objects live elsewhere
# (DATABASE_URL, ROADTRUTH_OBJECT_STORE), so nothing in it needs to outlive the container.
ENV ROADTRUTH_ORT_LIBRARY=/usr/local/lib/onnxruntime/libonnxruntime.so.1.31.1 \
    ROADTRUTH_DATA_DIR=/var/lib/roadtruth \
    RUST_LOG=info

USER roadtruth
WORKDIR /var/lib/roadtruth
EXPOSE 8080
ENTRYPOINT ["roadtruth"]
CMD ["--help"]
