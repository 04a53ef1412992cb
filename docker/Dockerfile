# tetflow-server in a container. Build from the repository root:
#
#   docker build -f docker/Dockerfile -t tetflow .
#   podman build --format docker -f docker/Dockerfile -t tetflow .   # --format docker keeps HEALTHCHECK
#
# BASE is any Debian 12 image (docker/test-image passes a locally made one). Two stages: the build
# stage has the compilers and -dev packages (the same list as scripts/install-deps' C++ part,
# checked by docker/check-packages), the runtime stage only the shared libraries the binaries load.
# See docker/README.md.
ARG BASE=debian:bookworm-slim

FROM ${BASE} AS build
ENV DEBIAN_FRONTEND=noninteractive
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
      cmake g++ ninja-build pkg-config time \
      libgrpc++-dev libgrpc-dev protobuf-compiler protobuf-compiler-grpc libprotobuf-dev \
      libeigen3-dev libabsl-dev libgtest-dev libgmock-dev \
      libsqlite3-dev zlib1g-dev nlohmann-json3-dev libpq-dev \
      libcpp-httplib-dev prometheus-cpp-dev \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /src
# Only what the C++ build reads (tests run in CI outside the image: TETFLOW_TESTS=OFF). The engine
# (core/) is built in a layer of its own, so a change to the server or the clients alone reuses it.
COPY CMakeLists.txt ./
COPY client/cpp/CMakeLists.txt ./client/cpp/
COPY core ./core
RUN cmake -S . -B /build -G Ninja -DCMAKE_BUILD_TYPE=Release -DTETFLOW_TESTS=OFF \
      -DTETFLOW_CORE_ONLY=ON \
 && cmake --build /build -j"$(nproc)"
COPY proto ./proto
COPY server ./server
COPY client/cpp ./client/cpp
# Just the two programs the image ships (not the benchmarks or other tools).
RUN cmake -S . -B /build -DTETFLOW_CORE_ONLY=OFF \
 && cmake --build /build -j"$(nproc)" --target tetflow-server tetflow \
 && install -d /opt/tetflow/bin \
 && install -s -m 0755 /build/server/tetflow-server /build/client/cpp/tetflow /opt/tetflow/bin/
# The HEALTHCHECK's client: grpc.health.v1.Health/Check, exit 0 when SERVING.
COPY docker/healthcheck.cc ./docker/
RUN g++ -std=c++20 -O2 -Wall -Wextra -s -o /opt/tetflow/bin/tetflow-healthcheck \
      docker/healthcheck.cc $(pkg-config --cflags --libs grpc++)

FROM ${BASE}
ENV DEBIAN_FRONTEND=noninteractive
# Runtime libraries only: the packages owning what `ldd` lists for the three binaries.
# hadolint ignore=DL3008
RUN apt-get update \
 && apt-get install -y --no-install-recommends \
      libgrpc++1.51 libgrpc29 libprotobuf32 libabsl20220623 libsqlite3-0 zlib1g libgomp1 \
      libcpp-httplib0.11 libprometheus-cpp-core1.0 libpq5 \
 && rm -rf /var/lib/apt/lists/* \
 && groupadd --system --gid 10001 tetflow \
 && useradd --system --uid 10001 --gid tetflow --home-dir /var/lib/tetflow --no-create-home \
      --shell /usr/sbin/nologin tetflow \
 && install -d -o tetflow -g tetflow -m 0750 /var/lib/tetflow
COPY --from=build /opt/tetflow/bin/ /usr/local/bin/
USER tetflow:tetflow
WORKDIR /var/lib/tetflow
# The job store (SQLite jobs.db + blobs/): keep it on a volume to keep jobs across containers.
VOLUME ["/var/lib/tetflow"]
EXPOSE 50051
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
  CMD ["/usr/local/bin/tetflow-healthcheck", "127.0.0.1:50051", "--timeout", "4"]
# SIGTERM: the server stops accepting, gives running jobs --grace seconds (30 by default) and
# re-queues what is left; give `docker stop` a longer timeout than that (compose.yaml does).
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/tetflow-server", "--listen=0.0.0.0:50051", "--data=/var/lib/tetflow"]
# More server flags go here, e.g. `--tokens=/run/secrets/tetflow_tokens` (see docker/README.md).
CMD []
