# The encoder: serves the live cVAE's z1; stateless, autoscaled.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: encoder
  labels:
    app.kubernetes.io/name: encoder
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: encoder
  template:
    metadata:
      labels:
        app.kubernetes.io/name: encoder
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
        - name: encoder
          image: tandem-serve
          args:
            - encoder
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
              containerPort: 50054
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
              cpu: 250m
              memory: 128Mi
            limits:
              cpu: "2"
              memory: 512Mi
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
  name: encoder
spec:
  selector:
    app.kubernetes.io/name: encoder
  ports:
    - name: grpc
      port: 50054
      targetPort: grpc
      appProtocol: grpc
    - name: metrics
      port: 9090
      targetPort: metrics
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: encoder
spec:
  minAvailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: encoder
---
# Stateless: scales with its CPU (each trial's step is one forward pass).
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: encoder
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: encoder
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
