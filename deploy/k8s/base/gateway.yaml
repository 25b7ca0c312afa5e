# The operator web UI (HTTPS, logins with the tokens); the one service
# the NetworkPolicy lets the outside reach.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: gateway
  labels:
    app.kubernetes.io/name: gateway
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: gateway
  template:
    metadata:
      labels:
        app.kubernetes.io/name: gateway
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
        - name: gateway
          image: tandem-serve
          args:
            - gateway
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
            - name: https
              containerPort: 8443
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
              cpu: 100m
              memory: 64Mi
            limits:
              cpu: "1"
              memory: 256Mi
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
  name: gateway
spec:
  type: LoadBalancer
  selector:
    app.kubernetes.io/name: gateway
  ports:
    - name: https
      port: 443
      targetPort: https
      appProtocol: https
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: gateway
spec:
  minAvailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: gateway
