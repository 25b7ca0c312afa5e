# Only the gateway faces the outside: every Tandem pod takes traffic from
# Tandem's own pods (gRPC between the services) and from the monitoring
# namespace (Prometheus on the metrics port); the gateway also from anywhere
# on HTTPS.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: tandem-internal
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/part-of: tandem
  policyTypes: [Ingress]
  ingress:
    - from:
        - podSelector:
            matchLabels:
              app.kubernetes.io/part-of: tandem
    - from:
        - namespaceSelector:
            matchLabels:
              kubernetes.io/metadata.name: monitoring
      ports:
        - port: 9090
          protocol: TCP
---
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: gateway-public
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: gateway
  policyTypes: [Ingress]
  ingress:
    - ports:
        - port: 8443
          protocol: TCP
