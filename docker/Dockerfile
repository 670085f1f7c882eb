# avatard image: builds the project on Debian 12 with the same set-up script as a developer
# machine, then ships the binaries with their runtime libraries.
#   docker build -f docker/Dockerfile -t avatard .
#   docker run -p 50051:50051 -v avatar-data:/data avatard --mode=all --listen=0.0.0.0:50051
FROM debian:12 AS build
WORKDIR /src
COPY . .
RUN scripts/setup && scripts/build -DAVATAR_BUILD_TESTS=OFF -DAVATAR_BUILD_BENCHMARKS=OFF

FROM debian:12
WORKDIR /opt/avatar
COPY --from=build /src/scripts /opt/avatar/scripts
# The fetched assets first: setup's fetch_assets checks them (and fetches nothing again).
COPY --from=build /src/third_party /opt/avatar/third_party
# Runtime needs the same shared libraries (gRPC, OpenCV, libtorch, OIIO, dlib + its model,
# libpq, libcurl).
RUN scripts/setup
COPY --from=build /src/build/services/avatard/avatard /usr/local/bin/avatard
# avatarctl runs remote commands with gRPC only and hands embedded ones to avatarctl-embedded,
# which it finds in its own folder.
COPY --from=build /src/build/clients/avatarctl/avatarctl /usr/local/bin/avatarctl
COPY --from=build /src/build/clients/avatarctl/avatarctl-embedded /usr/local/bin/avatarctl-embedded
VOLUME /data
EXPOSE 50051
ENTRYPOINT ["/usr/local/bin/avatard", "--data_dir=/data"]
CMD ["--mode=all", "--listen=0.0.0.0:50051"]
