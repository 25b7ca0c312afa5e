# The datastore URL from the in-cluster database's password (the Secret
# `tandem-datastore` is not needed with this overlay).
- op: replace
  path: /spec/template/spec/containers/0/env/1
  value:
    name: POSTGRES_PASSWORD
    valueFrom:
      secretKeyRef:
        name: tandem-postgres
        key: password
- op: add
  path: /spec/template/spec/containers/0/env/-
  value:
    name: TANDEM_DATASTORE
    value: postgres://tandem:$(POSTGRES_PASSWORD)@postgres:5432/tandem
