# Tandem on one host with Docker Compose: each service its own container,
# PostgreSQL for the datastore, Prometheus scraping every service, Grafana
# with Tandem's dashboard. From the repository's root:
#   deploy/compose/secrets.sh          # tokens, certificates, the database password
#   docker compose -p tandem -f deploy/compose/compose.yaml up -d
# The web UI is then on https://localhost:8443 (log in with a token of
# deploy/compose/secrets/tokens.json; `tandem token add` makes more).

x-serve: &serve
  image: tandem-serve:${TANDEM_VERSION:-latest}
  build:
    context: ../..
    dockerfile: deploy/Dockerfile
    target: serve
  restart: unless-stopped
  read_only: true
  user: "10001"
  environment: &env
    TANDEM_TOKENS: /run/secrets/tandem-tokens
    TANDEM_TLS_CERT: /run/secrets/tandem-tls-cert
    TANDEM_TLS_KEY: /run/secrets/tandem-tls-key
    TANDEM_TLS_CA: /run/secrets/tandem-tls-ca
    TANDEM_METRICS: 0.0.0.0:9090
    TANDEM_LOG_FORMAT: json
    RUST_LOG: info
  secrets: &tls-secrets
    - tandem-tokens
    - tandem-service-token
    - tandem-tls-cert
    - tandem-tls-key
    - tandem-tls-ca
  tmpfs:
    - /var/lib/tandem

services:
  postgres:
    image: postgres:17-bookworm
    restart: unless-stopped
    environment:
      POSTGRES_USER: tandem
      POSTGRES_DB: tandem
      POSTGRES_PASSWORD_FILE: /run/secrets/postgres-password
    secrets:
      - postgres-password
    volumes:
      - postgres:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD", "pg_isready", "-U", "tandem", "-d", "tandem"]
      interval: 5s
      timeout: 3s
      retries: 20

  trainer:
    image: tandem-trainer:${TANDEM_VERSION:-latest}
    build:
      context: ../..
      dockerfile: deploy/Dockerfile
      target: trainer
    restart: unless-stopped
    user: "10001"
    entrypoint: ["/bin/sh", "-c", "TANDEM_TOKEN=$$(cat /run/secrets/tandem-service-token) exec /usr/local/bin/tandem \"$$@\"", "tandem"]
    command:
      - trainer
      - --listen=0.0.0.0:50053
      - --registry-dir=/var/lib/tandem/registry
      - --orchestrator=https://orchestrator:50051
    environment: *env
    secrets: *tls-secrets
    volumes:
      - registry:/var/lib/tandem/registry

  agent:
    <<: *serve
    entrypoint: &with-token ["/bin/sh", "-c", "TANDEM_TOKEN=$$(cat /run/secrets/tandem-service-token) exec /usr/local/bin/tandem-serve \"$$@\"", "tandem-serve"]
    command: [agent, --listen=0.0.0.0:50052, --registry=https://trainer:50053, --cache=/var/lib/tandem/cache]
    depends_on: [trainer]

  encoder:
    <<: *serve
    entrypoint: *with-token
    command: [encoder, --listen=0.0.0.0:50054, --registry=https://trainer:50053, --cache=/var/lib/tandem/cache]
    depends_on: [trainer]

  orchestrator:
    <<: *serve
    entrypoint: ["/bin/sh", "-c", "TANDEM_TOKEN=$$(cat /run/secrets/tandem-service-token) TANDEM_DATASTORE=\"postgres://tandem:$$(cat /run/secrets/postgres-password)@postgres:5432/tandem\" exec /usr/local/bin/tandem-serve \"$$@\"", "tandem-serve"]
    command:
      - orchestrator
      - --listen=0.0.0.0:50051
      - --agent=https://agent:50052
      - --encoder=https://encoder:50054
      - --registry=https://trainer:50053
      - --cache=/var/lib/tandem/cache
    secrets:
      - tandem-tokens
      - tandem-service-token
      - tandem-tls-cert
      - tandem-tls-key
      - tandem-tls-ca
      - postgres-password
    depends_on:
      postgres:
        condition: service_healthy
      agent:
        condition: service_started
      encoder:
        condition: service_started

  gateway:
    <<: *serve
    entrypoint: *with-token
    command:
      - gateway
      - --listen=0.0.0.0:8443
      - --orchestrator=https://orchestrator:50051
      - --trainer=https://trainer:50053
    ports:
      - "8443:8443"
    depends_on: [orchestrator]

  prometheus:
    image: prom/prometheus:v3.5.0
    restart: unless-stopped
    command: [--config.file=/etc/prometheus/prometheus.yml, --storage.tsdb.path=/prometheus]
    volumes:
      - ../observability/prometheus.yml:/etc/prometheus/prometheus.yml:ro
      - prometheus:/prometheus
    ports:
      - "127.0.0.1:9090:9090"

  grafana:
    image: grafana/grafana:12.1.0
    restart: unless-stopped
    environment:
      GF_SECURITY_ADMIN_PASSWORD__FILE: /run/secrets/grafana-admin-password
    secrets:
      - grafana-admin-password
    volumes:
      - ../observability/grafana/provisioning:/etc/grafana/provisioning:ro
      - ../observability/grafana/dashboards:/var/lib/grafana/dashboards:ro
    ports:
      - "127.0.0.1:3000:3000"
    depends_on: [prometheus]

volumes:
  postgres:
  registry:
  prometheus:

# Made by deploy/compose/secrets.sh; never committed.
secrets:
  tandem-tokens:
    file: ./secrets/tokens.json
  tandem-service-token:
    file: ./secrets/service-token
  tandem-tls-cert:
    file: ./secrets/tls.crt
  tandem-tls-key:
    file: ./secrets/tls.key
  tandem-tls-ca:
    file: ./secrets/ca.crt
  postgres-password:
    file: ./secrets/postgres-password
  grafana-admin-password:
    file: ./secrets/grafana-admin-password
