# PostgreSQL 15 (Debian 12 image) as a one-replica StatefulSet with its own volume: the whole
# state of tetflow (jobs, events, meshes). To use a managed or external database instead, skip
# this file and point --store in tetflow.yaml at it.
apiVersion: v1
kind: Service
metadata:
  name: tetflow-postgres
  labels: {app.kubernetes.io/name: tetflow-postgres, app.kubernetes.io/part-of: tetflow}
spec:
  clusterIP: None          # headless: the StatefulSet's stable name tetflow-postgres-0
  selector: {app.kubernetes.io/name: tetflow-postgres}
  ports:
    - {name: postgres, port: 5432, targetPort: 5432}
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: tetflow-postgres
  labels: {app.kubernetes.io/name: tetflow-postgres, app.kubernetes.io/part-of: tetflow}
spec:
  serviceName: tetflow-postgres
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: tetflow-postgres}
  template:
    metadata:
      labels: {app.kubernetes.io/name: tetflow-postgres, app.kubernetes.io/part-of: tetflow}
    spec:
      containers:
        - name: postgres
          image: postgres:15-bookworm
          ports:
            - {name: postgres, containerPort: 5432}
          env:
            - {name: POSTGRES_USER, value: tetflow}
            - {name: POSTGRES_DB, value: tetflow}
            - name: POSTGRES_PASSWORD
              valueFrom: {secretKeyRef: {name: tetflow-postgres, key: password}}
            - {name: PGDATA, value: /var/lib/postgresql/data/pgdata}
          readinessProbe:
            exec: {command: ["pg_isready", "-U", "tetflow", "-d", "tetflow"]}
            periodSeconds: 5
          livenessProbe:
            exec: {command: ["pg_isready", "-U", "tetflow", "-d", "tetflow"]}
            periodSeconds: 20
            failureThreshold: 6
          volumeMounts:
            - {name: data, mountPath: /var/lib/postgresql/data}
          resources:
            requests: {cpu: 250m, memory: 512Mi}
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests: {storage: 20Gi}   # meshes (inputs while queued, results) live here
