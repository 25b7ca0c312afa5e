# The database server's CA, for sslmode=verify-full.
- op: add
  path: /spec/template/spec/volumes/-
  value:
    name: datastore
    secret:
      secretName: tandem-datastore
      items:
        - key: ca.crt
          path: ca.crt
- op: add
  path: /spec/template/spec/containers/0/volumeMounts/-
  value:
    name: datastore
    mountPath: /etc/tandem/datastore
    readOnly: true
