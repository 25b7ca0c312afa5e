# Tandem on Kubernetes: every service but the database. An overlay adds
# PostgreSQL in the cluster (overlays/postgres) or points at one outside it
# (overlays/external-database). The Secrets named here are the lab's to
# create (docs/deployment.md, "Beyond one machine"); none is in this repository.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: tandem
labels:
  - pairs:
      app.kubernetes.io/part-of: tandem
    includeSelectors: false
resources:
  - namespace.yaml
  - config.yaml
  - orchestrator.yaml
  - agent.yaml
  - encoder.yaml
  - gateway.yaml
  - trainer.yaml
  - network-policy.yaml
images:
  - name: tandem-serve
    newTag: "0.1.0"
  - name: tandem-trainer
    newTag: "0.1.0"
