# The orchestrator and datastore services: runs trials, records them in
# PostgreSQL (TANDEM_DATASTORE from the overlay). One replica: a trial
# lives in the orchestrator that started it.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: orchestrator
  labels:
    app.kubernetes.io/name: orchestrator
spec:
  replicas: 1
  # A new orchestrator marks the trials open in the datastore interrupted:
  # the old one stops (its trials end, steps flushed) before it starts.
  strategy:
    type: Recreate
  selector:
    matchLabels:
      app.kubernetes.io/name: orchestrator
  template:
    metadata:
      labels:
        app.kubernetes.io/name: orchestrator
        app.kubernetes.io/part-of: tandem
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9090"
        prometheus.io/path: /metrics
    spec:
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      containers:
        - name: orchestrator
          image: tandem-serve
          args:
            - orchestrator
            - --listen=0.0.0.0:50051
            - --cache=/var/lib/tandem/cache
          envFrom:
            - configMapRef:
                name: tandem-config
          env:
            - name: TANDEM_TOKEN
              valueFrom:
                secretKeyRef:
                  name: tandem-service-token
                  key: token
            # postgres://… (with sslmode=verify-full for a database outside
            # the cluster); the overlays say where it comes from.
            - name: TANDEM_DATASTORE
              valueFrom:
                secretKeyRef:
                  name: tandem-datastore
                  key: url
          ports:
            - name: grpc
              containerPort: 50051
            - name: metrics
              containerPort: 9090
          readinessProbe:
            grpc:
              port: 9090
            periodSeconds: 5
          livenessProbe:
            grpc:
              port: 9090
            initialDelaySeconds: 10
            periodSeconds: 10
          resources:
            requests:
              cpu: 500m
              memory: 256Mi
            limits:
              cpu: "4"
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: [ALL]
          volumeMounts:
            - name: tokens
              mountPath: /etc/tandem/tokens
              readOnly: true
            - name: tls
              mountPath: /etc/tandem/tls
              readOnly: true
            - name: work
              mountPath: /var/lib/tandem
      volumes:
        - name: tokens
          secret:
            secretName: tandem-tokens
        - name: tls
          secret:
            secretName: tandem-tls
        - name: work
          emptyDir: {}
---
apiVersion: v1
kind: Service
metadata:
  name: orchestrator
spec:
  selector:
    app.kubernetes.io/name: orchestrator
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
    - name: metrics
      port: 9090
      targetPort: metrics
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: orchestrator
spec:
  # One replica: an eviction interrupts its running trials; a drain may
  # take it, as a restart would.
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: orchestrator
