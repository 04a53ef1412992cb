# tetflow-server replicas on one PostgreSQL job store: stateless pods (no volume), one shared
# queue, any pod answers about any job; a pod that dies loses nothing (its jobs are re-queued by
# the others after --lease). Probes use grpc.health.v1 (Kubernetes >= 1.24 gRPC probes): a
# server that is shutting down reports NOT_SERVING and leaves the Service's endpoints.
apiVersion: v1
kind: Service
metadata:
  name: tetflow
  labels: {app.kubernetes.io/name: tetflow, app.kubernetes.io/part-of: tetflow}
spec:
  selector: {app.kubernetes.io/name: tetflow}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc, appProtocol: kubernetes.io/h2c}
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: tetflow
  labels: {app.kubernetes.io/name: tetflow, app.kubernetes.io/part-of: tetflow}
spec:
  replicas: 3
  selector:
    matchLabels: {app.kubernetes.io/name: tetflow}
  template:
    metadata:
      labels: {app.kubernetes.io/name: tetflow, app.kubernetes.io/part-of: tetflow}
    spec:
      # > --grace (30 s): running jobs get to finish, the rest is re-queued for the other pods.
      terminationGracePeriodSeconds: 40
      securityContext: {runAsNonRoot: true, runAsUser: 10001, runAsGroup: 10001}
      containers:
        - name: tetflow-server
          image: tetflow:latest     # built from docker/Dockerfile; push it to your registry
          args:
            - --store=postgresql://tetflow@tetflow-postgres:5432/tetflow?connect_timeout=10
            - --tokens=/run/secrets/tetflow/tokens
            - --lease=10s
            - --max_running=1       # jobs per pod; scale with replicas
          env:
            - name: PGPASSWORD      # read by libpq; never on the command line
              valueFrom: {secretKeyRef: {name: tetflow-postgres, key: password}}
          ports:
            - {name: grpc, containerPort: 50051}
          readinessProbe:
            grpc: {port: 50051, service: tetflow.v1.Tetflow}
            periodSeconds: 5
          livenessProbe:
            grpc: {port: 50051}
            periodSeconds: 20
            failureThreshold: 3
          startupProbe:
            grpc: {port: 50051}
            periodSeconds: 2
            failureThreshold: 30
          volumeMounts:
            - {name: tokens, mountPath: /run/secrets/tetflow, readOnly: true}
          resources:
            requests: {cpu: "1", memory: 2Gi}
      volumes:
        - name: tokens
          secret: {secretName: tetflow-tokens, defaultMode: 0444}
