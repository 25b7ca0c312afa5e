"""Checks deploy/ with the field's own tools; run by services/tandem/tests/deploy.rs.

usage: python check.py REPO_ROOT TANDEM   (the python of ./dev's deployment-checker
venv; TANDEM: the tandem binary, which reads the ConfigMap's config file)

- the Dockerfile passes hadolint;
- each overlay renders with kustomize (kubectl's) and every rendered manifest,
  and the base, validates against the Kubernetes schemas offline (strict);
- the compose file validates against the Compose specification's schema;
- what the issue asks of them holds (probes, limits, Secrets referenced never
  inlined, the autoscaled services, the policy, the volume), and a broken
  manifest and a broken compose file are refused (so a checker that passes
  anything fails here).
"""

import json
import os
import subprocess
import sys
import tempfile
import tomllib

import yaml

ROOT = sys.argv[1]
TANDEM = sys.argv[2]
TOOLS = os.path.dirname(sys.executable)
VENV = os.path.dirname(TOOLS)
DEPLOY = os.path.join(ROOT, "deploy")
K8S_VERSION = "1.37.0"


def tool(name, *args, ok=True):
    out = subprocess.run([os.path.join(TOOLS, name), *args], capture_output=True, text=True, timeout=120)
    if ok and out.returncode != 0:
        raise SystemExit(f"{name} {' '.join(args)} failed:\n{out.stdout}\n{out.stderr}")
    return out


def validate(path, ok=True):
    out = tool("kubernetes-validate", "--strict", "--quiet", "--kubernetes-version", K8S_VERSION, path, ok=False)
    if ok and out.returncode != 0:
        raise SystemExit(f"{path} does not validate:\n{out.stdout}\n{out.stderr}")
    return out.returncode == 0


def render(directory):
    text = tool("kubectl", "kustomize", directory).stdout
    docs = [d for d in yaml.safe_load_all(text) if d]
    return text, docs


def by_kind(docs, kind):
    return {d["metadata"]["name"]: d for d in docs if d["kind"] == kind}


def secrets_named(doc):
    """Every Secret a workload reads: volumes and env."""
    spec = doc["spec"]["template"]["spec"]
    names = {v["secret"]["secretName"] for v in spec.get("volumes", []) if "secret" in v}
    for c in spec["containers"]:
        for e in c.get("env", []):
            ref = e.get("valueFrom", {}).get("secretKeyRef")
            if ref:
                names.add(ref["name"])
    return names


# The images.
tool("hadolint", "--config", os.path.join(DEPLOY, "hadolint.yaml"), os.path.join(DEPLOY, "Dockerfile"))
dockerfile = open(os.path.join(DEPLOY, "Dockerfile")).read()
# The image is built by the commands the README and CI run.
assert "./dev env" in dockerfile and "cargo build --release --locked -p tandem-serve -p tandem" in dockerfile
assert "AS serve" in dockerfile and "AS trainer" in dockerfile and "USER 10001" in dockerfile

# Kubernetes.
rendered = {}
with tempfile.TemporaryDirectory() as tmp:
    for name in ["base", "overlays/postgres", "overlays/external-database"]:
        text, docs = render(os.path.join(DEPLOY, "k8s", name))
        path = os.path.join(tmp, name.replace("/", "-") + ".yaml")
        open(path, "w").write(text)
        validate(path)
        rendered[name] = docs
    # A checker that passes anything would pass this.
    broken = open(os.path.join(tmp, "base.yaml")).read().replace("containerPort:", "containerPortt:", 1)
    open(os.path.join(tmp, "broken.yaml"), "w").write(broken)
    assert not validate(os.path.join(tmp, "broken.yaml"), ok=False), "a broken manifest validated"

def workloads(docs):
    """Tandem's Deployments and StatefulSets (not the in-cluster database)."""
    found = {**by_kind(docs, "Deployment"), **by_kind(docs, "StatefulSet")}
    found.pop("postgres", None)
    return found


def container(doc):
    return doc["spec"]["template"]["spec"]["containers"][0]


with tempfile.TemporaryDirectory() as tmp:
    for name, docs in rendered.items():
        kinds = {d["kind"] for d in docs}
        assert "Secret" not in kinds, f"{name} inlines a Secret"
        work = workloads(docs)
        assert set(work) == {"orchestrator", "agent", "encoder", "gateway", "trainer"}, work.keys()
        assert set(by_kind(docs, "Deployment")) == {"agent", "encoder", "gateway", "trainer"}
        for d in work.values():
            c = container(d)
            for probe in ("readinessProbe", "livenessProbe"):
                assert "grpc" in c[probe], f"{d['metadata']['name']}: {probe} is not gRPC health"
            assert c["resources"]["requests"] and c["resources"]["limits"], d["metadata"]["name"]
            assert d["spec"]["template"]["spec"]["securityContext"]["runAsNonRoot"] is True
            # The trust issue's tokens and certificates, from Secrets.
            assert {"tandem-tokens", "tandem-tls", "tandem-service-token"} <= secrets_named(d), d["metadata"]["name"]
            # Every service reads the one config file.
            assert c["args"] == [d["metadata"]["name"]], c["args"]
            mounts = {m["name"]: m["mountPath"] for m in c["volumeMounts"]}
            assert mounts["config"] == "/etc/tandem/config", d["metadata"]["name"]
            assert [e["configMapRef"]["name"] for e in c["envFrom"]] == ["tandem-env"]
        maps = by_kind(docs, "ConfigMap")
        assert maps["tandem-env"]["data"]["TANDEM_CONFIG"] == "/etc/tandem/config/tandem.toml"
        text = maps["tandem-config"]["data"]["tandem.toml"]
        config = tomllib.loads(text)
        assert config["tls-cert"].startswith("/etc/tandem/tls/") and config["tokens"].startswith("/etc/tandem/tokens/")
        # Tandem itself reads the file: every key names an option, and each
        # service gets what the manifests expect of it.
        path = os.path.join(tmp, "tandem.toml")
        open(path, "w").write(text)
        out = subprocess.run([TANDEM, "--config", path, "config", "print"], capture_output=True, text=True, timeout=60)
        assert out.returncode == 0, f"tandem refuses the ConfigMap's tandem.toml:\n{out.stderr}"
        printed = tomllib.loads(out.stdout)
        for service, port in [("orchestrator", 50051), ("agent", 50052), ("encoder", 50054), ("gateway", 8443), ("trainer", 50053)]:
            assert printed[service]["listen"] == f"0.0.0.0:{port}", (service, printed[service])
            assert printed[service]["metrics"] == "0.0.0.0:9090", service
            ports = {p["name"]: p["containerPort"] for p in container(work[service])["ports"]}
            assert port in ports.values() and ports["metrics"] == 9090, (service, ports)
        assert printed["gateway"]["orchestrator"] == "https://orchestrator:50051"
        assert set(by_kind(docs, "HorizontalPodAutoscaler")) == {"agent", "encoder"}
        assert {"orchestrator", "agent", "encoder", "gateway", "trainer"} <= set(by_kind(docs, "PodDisruptionBudget"))
        assert set(by_kind(docs, "Service")) >= {"orchestrator", "agent", "encoder", "gateway", "trainer"}
        assert by_kind(docs, "Service")["gateway"]["spec"].get("type") == "LoadBalancer"
        for s, svc in by_kind(docs, "Service").items():
            if s != "gateway":
                assert svc["spec"].get("type", "ClusterIP") == "ClusterIP", f"{s} faces the outside"
        policies = by_kind(docs, "NetworkPolicy")
        open_to_all = [p for p in policies.values() if any("from" not in rule for rule in p["spec"].get("ingress", []))]
        assert [p["spec"]["podSelector"]["matchLabels"] for p in open_to_all] == [{"app.kubernetes.io/name": "gateway"}]
        assert "trainer-registry" in by_kind(docs, "PersistentVolumeClaim")
        # Several orchestrators: each named by its pod, reached by the others
        # on the headless Service.
        orchestrator = work["orchestrator"]
        assert orchestrator["kind"] == "StatefulSet" and orchestrator["spec"]["replicas"] >= 2
        peers = by_kind(docs, "Service")[orchestrator["spec"]["serviceName"]]
        assert peers["spec"]["clusterIP"] == "None"
        env = {e["name"]: e for e in container(orchestrator)["env"]}
        assert "TANDEM_DATASTORE" in env
        assert env["TANDEM_REPLICA"]["valueFrom"]["fieldRef"]["fieldPath"] == "metadata.name"
        assert env["TANDEM_ADVERTISE"]["value"] == f"https://$(TANDEM_REPLICA).{peers['metadata']['name']}:50051"

postgres = rendered["overlays/postgres"]
assert "postgres" in by_kind(postgres, "StatefulSet")
env = container(by_kind(postgres, "StatefulSet")["orchestrator"])["env"]
names = [e["name"] for e in env]
assert names.index("POSTGRES_PASSWORD") < names.index("TANDEM_DATASTORE"), names
assert "@postgres:5432/" in env[names.index("TANDEM_DATASTORE")]["value"]
external = rendered["overlays/external-database"]
assert "postgres" not in by_kind(external, "StatefulSet")
orchestrator = by_kind(external, "StatefulSet")["orchestrator"]
assert "tandem-datastore" in secrets_named(orchestrator)
assert container(orchestrator)["env"][1]["valueFrom"]["secretKeyRef"]["name"] == "tandem-datastore"
assert "/etc/tandem/datastore" in {m["mountPath"] for m in container(orchestrator)["volumeMounts"]}

# Compose.
schema = os.path.join(VENV, "compose_spec.json")
compose_path = os.path.join(DEPLOY, "compose", "compose.yaml")
tool("check-jsonschema", "--schemafile", schema, compose_path)
with tempfile.TemporaryDirectory() as tmp:
    broken = open(compose_path).read().replace("restart: unless-stopped", "restart: 3", 1)
    open(os.path.join(tmp, "compose.yaml"), "w").write(broken)
    assert tool("check-jsonschema", "--schemafile", schema, os.path.join(tmp, "compose.yaml"), ok=False).returncode != 0
compose = yaml.safe_load(open(compose_path))
services = compose["services"]
assert {"postgres", "orchestrator", "agent", "encoder", "gateway", "trainer", "prometheus", "grafana"} <= set(services)
for name in ["orchestrator", "agent", "encoder", "gateway", "trainer"]:
    s = services[name]
    assert {"tandem-tokens", "tandem-tls-cert", "tandem-tls-key", "tandem-tls-ca", "tandem-service-token"} <= set(s["secrets"]), name
    assert s["environment"]["TANDEM_TLS_CERT"] == "/run/secrets/tandem-tls-cert", name
    assert s["environment"]["TANDEM_METRICS"] == "0.0.0.0:9090", name
for secret in compose["secrets"].values():
    assert set(secret) == {"file"} and secret["file"].startswith("./secrets/"), secret
assert "postgres-password" in services["orchestrator"]["secrets"]

# Prometheus scrapes every service; the dashboard is provisioned from the repo.
prometheus = yaml.safe_load(open(os.path.join(DEPLOY, "observability", "prometheus.yml")))
targets = {t for c in prometheus["scrape_configs"] for s in c["static_configs"] for t in s["targets"]}
assert targets == {f"{s}:9090" for s in ["orchestrator", "agent", "encoder", "gateway", "trainer"]}, targets
dashboard = json.load(open(os.path.join(DEPLOY, "observability", "grafana", "dashboards", "tandem.json")))
exprs = " ".join(t["expr"] for p in dashboard["panels"] for t in p["targets"])
print(json.dumps({"metrics_in_dashboard": sorted({w.split("[")[0].split(")")[0] for w in exprs.replace("(", " ").split() if w.startswith("tandem_")})}))
print("deploy: ok")
