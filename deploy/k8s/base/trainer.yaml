# The trainer and the model registry: one job at a time, so one replica; the
# registry's versions on a PersistentVolumeClaim.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: trainer
  labels:
    app.kubernetes.io/name: trainer
spec:
  replicas: 1
  # One process owns the registry's directory.
  strategy:
    type: Recreate
  selector:
    matchLabels:
      app.kubernetes.io/name: trainer
  template:
    metadata:
      labels:
        app.kubernetes.io/name: trainer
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
        - name: trainer
          image: tandem-trainer
          args:
            - trainer
          envFrom:
            - configMapRef:
                name: tandem-env
          env:
            - name: TANDEM_TOKEN
              valueFrom:
                secretKeyRef:
                  name: tandem-service-token
                  key: token
          ports:
            - name: grpc
              containerPort: 50053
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
              cpu: "1"
              memory: 1Gi
            limits:
              cpu: "4"
              memory: 8Gi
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
            - name: registry
              mountPath: /var/lib/tandem/registry
            - name: scratch
              mountPath: /tmp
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
        - name: registry
          persistentVolumeClaim:
            claimName: trainer-registry
        - name: scratch
          emptyDir: {}
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: trainer-registry
spec:
  accessModes: [ReadWriteOnce]
  resources:
    requests:
      storage: 10Gi
---
apiVersion: v1
kind: Service
metadata:
  name: trainer
spec:
  selector:
    app.kubernetes.io/name: trainer
  ports:
    - name: grpc
      port: 50053
      targetPort: grpc
      appProtocol: grpc
    - name: metrics
      port: 9090
      targetPort: metrics
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: trainer
spec:
  # One replica: a drain may take it (a running job fails with the reason).
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: trainer
