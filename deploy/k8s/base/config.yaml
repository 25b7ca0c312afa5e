# What every service reads besides its Secrets.
apiVersion: v1
kind: ConfigMap
metadata:
  name: tandem-config
data:
  TANDEM_METRICS: "0.0.0.0:9090"
  TANDEM_LOG_FORMAT: json
  RUST_LOG: info
  TANDEM_TOKENS: /etc/tandem/tokens/tokens.json
  TANDEM_TLS_CERT: /etc/tandem/tls/tls.crt
  TANDEM_TLS_KEY: /etc/tandem/tls/tls.key
  TANDEM_TLS_CA: /etc/tandem/tls/ca.crt
  TANDEM_REGISTRY: https://trainer:50053
  TANDEM_AGENT: https://agent:50052
  TANDEM_ENCODER: https://encoder:50054
  TANDEM_ORCHESTRATOR: https://orchestrator:50051
  TANDEM_TRAINER: https://trainer:50053
