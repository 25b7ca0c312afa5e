# The orchestrator and datastore services: runs trials, records them in
# PostgreSQL (TANDEM_DATASTORE from the overlay). Three replicas on one
# database: each trial runs in one of them and its id begins with that
# replica's name (its pod's, stable in a StatefulSet); any replica answers
# for any trial behind the Service `orchestrator`, forwarding to the owner
# at its address on the headless Service `orchestrator-peers`; a replica
# that stops renewing its lease has its open trials marked interrupted by
# the others. The certificate must name `*.orchestrator-peers` (and
# `*.orchestrator-peers.tandem.svc`) besides `orchestrator`.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: orchestrator
  labels:
    app.kubernetes.io/name: orchestrator
spec:
  replicas: 3
  serviceName: orchestrator-peers
  # Replicas start together; the migrations take a lock and run once.
  podManagementPolicy: Parallel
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
          envFrom:
            - configMapRef:
                name: tandem-env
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
            # orchestrator-0, orchestrator-1, …: the replica's name.
            - name: TANDEM_REPLICA
              valueFrom:
                fieldRef:
                  fieldPath: metadata.name
            - name: TANDEM_ADVERTISE
              value: https://$(TANDEM_REPLICA).orchestrator-peers:50051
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
            - name: config
              mountPath: /etc/tandem/config
              readOnly: true
            - name: tokens
              mountPath: /etc/tandem/tokens
              readOnly: true
            - name: tls
              mountPath: /etc/tandem/tls
              readOnly: true
            - name: work
              mountPath: /var/lib/tandem
      volumes:
        - name: config
          configMap:
            name: tandem-config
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
# Each replica by name, for the others' forwarded calls.
apiVersion: v1
kind: Service
metadata:
  name: orchestrator-peers
spec:
  clusterIP: None
  publishNotReadyAddresses: true
  selector:
    app.kubernetes.io/name: orchestrator
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: orchestrator
spec:
  # An evicted replica's running trials are interrupted; one at a time.
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: orchestrator
