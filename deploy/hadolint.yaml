# hadolint's settings for deploy/Dockerfile (checked by the deploy tests).
ignored:
  # Debian's package versions are not pinned: bookworm's security updates
  # replace them, and a pinned version that is gone breaks the build.
  - DL3008
failure-threshold: info
