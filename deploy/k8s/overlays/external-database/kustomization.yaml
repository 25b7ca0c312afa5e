# Tandem with a PostgreSQL outside the cluster (a managed database). The lab
# creates the Secret `tandem-datastore`: key `url`
# (postgres://USER:PASSWORD@HOST:5432/DB?sslmode=verify-full&sslrootcert=/etc/tandem/datastore/ca.crt)
# and key `ca.crt`, the database server's CA.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../../base
patches:
  - path: orchestrator-datastore-ca.yaml
    target:
      kind: StatefulSet
      name: orchestrator
