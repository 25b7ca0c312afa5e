# What every service reads besides its Secrets: one Tandem config file
# (TANDEM_CONFIG names it; `tandem --config tandem.toml config print` shows
# what each service makes of it), and the environment for what is not an
# option. The tokens, the certificates and the database URL are Secrets,
# mounted at the paths the file names or set as TANDEM_TOKEN and
# TANDEM_DATASTORE by each workload.
apiVersion: v1
kind: ConfigMap
metadata:
  name: tandem-config
data:
  tandem.toml: |
    # Every service that has the option takes a key at the top.
    metrics = "0.0.0.0:9090"
    tokens = "/etc/tandem/tokens/tokens.json"
    tls-cert = "/etc/tandem/tls/tls.crt"
    tls-key = "/etc/tandem/tls/tls.key"
    tls-ca = "/etc/tandem/tls/ca.crt"
    registry = "https://trainer:50053"
    cache = "/var/lib/tandem/cache"

    [orchestrator]
    listen = "0.0.0.0:50051"
    agent = "https://agent:50052"
    encoder = "https://encoder:50054"
    # Each replica's name and address (TANDEM_REPLICA, TANDEM_ADVERTISE)
    # come from its pod; its lease holds this long unrenewed.
    lease-seconds = 10

    [agent]
    listen = "0.0.0.0:50052"

    [encoder]
    listen = "0.0.0.0:50054"

    [gateway]
    listen = "0.0.0.0:8443"
    orchestrator = "https://orchestrator:50051"
    trainer = "https://trainer:50053"

    [trainer]
    listen = "0.0.0.0:50053"
    registry-dir = "/var/lib/tandem/registry"
---
apiVersion: v1
kind: ConfigMap
metadata:
  name: tandem-env
data:
  TANDEM_CONFIG: /etc/tandem/config/tandem.toml
  TANDEM_LOG_FORMAT: json
  RUST_LOG: info
