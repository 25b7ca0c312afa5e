# Tandem with PostgreSQL in the cluster (a StatefulSet). The lab creates the
# Secret `tandem-postgres` (key `password`) besides the base's; the
# orchestrator's datastore URL is made from it here.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../../base
  - postgres.yaml
patches:
  - path: orchestrator-datastore.yaml
    target:
      kind: StatefulSet
      name: orchestrator
