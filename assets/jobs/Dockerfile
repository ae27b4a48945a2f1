# The image of the Kubernetes job in this folder (k8s_animate.yaml): raypack on the Vulkan
# loader. Build it from the repository root and push it where the cluster pulls from:
#
#   docker build -f assets/jobs/Dockerfile -t raypack:latest .
#
# On a GPU node the NVIDIA container toolkit mounts the driver, and with the `graphics`
# capability its Vulkan ICD, into the container; without a GPU raypack renders on the CPU.
FROM rust:1.95-trixie AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked -p raypack-cli

FROM debian:trixie-slim
RUN apt-get update \
    && apt-get install -y --no-install-recommends libvulkan1 \
    && rm -rf /var/lib/apt/lists/*
ENV NVIDIA_VISIBLE_DEVICES=all
ENV NVIDIA_DRIVER_CAPABILITIES=compute,utility,graphics
COPY --from=build /src/target/release/raypack /usr/local/bin/raypack
ENTRYPOINT ["raypack"]
