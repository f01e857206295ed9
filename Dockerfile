# slurry serve in a container: docker build -t slurry . && docker run -p 8080:8080 -v slurry-data:/data slurry
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock ./
COPY .cargo .cargo
COPY src src
COPY scenarios scenarios
COPY api api
# A portable binary: the repository's native-CPU flag is for a machine that builds and runs.
RUN cargo build --release --locked --config 'build.rustflags=[]' \
 && cp target/release/slurry /usr/local/bin/slurry

FROM debian:bookworm-slim
RUN useradd --system --uid 10001 --home-dir /data --shell /usr/sbin/nologin slurry \
 && mkdir -p /data && chown slurry /data
COPY --from=build /usr/local/bin/slurry /usr/local/bin/slurry
USER slurry
WORKDIR /data
VOLUME ["/data"]
EXPOSE 8080
HEALTHCHECK --interval=30s --timeout=5s --start-period=5s --retries=3 \
  CMD ["slurry", "health", "--server", "http://127.0.0.1:8080"]
STOPSIGNAL SIGTERM
ENTRYPOINT ["slurry"]
# docker stop sends SIGTERM and waits 10 s: cancel running jobs so their recordings end cleanly
# (give `docker stop -t` more time and drop the flag to let them finish instead).
CMD ["serve", "--addr", "0.0.0.0:8080", "--data-dir", "/data", "--cancel-on-shutdown"]
