# Prometheus for deploy/compose: every Tandem service's /metrics (the
# --metrics port, 9090 in each container).
global:
  scrape_interval: 10s
  evaluation_interval: 10s
scrape_configs:
  - job_name: tandem
    static_configs:
      - targets: ["orchestrator:9090", "agent:9090", "encoder:9090", "gateway:9090", "trainer:9090"]
