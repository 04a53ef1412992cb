# The two secrets, as an example: make real ones with kubectl instead of committing values, e.g.
#   kubectl create secret generic tetflow-tokens --from-file=tokens=docker/secrets/tokens
#   kubectl create secret generic tetflow-postgres --from-literal=password="$(openssl rand -hex 24)"
apiVersion: v1
kind: Secret
metadata:
  name: tetflow-tokens
  labels: {app.kubernetes.io/part-of: tetflow}
type: Opaque
stringData:
  tokens: |
    CHANGE-ME-TOKEN tenant-a
---
apiVersion: v1
kind: Secret
metadata:
  name: tetflow-postgres
  labels: {app.kubernetes.io/part-of: tetflow}
type: Opaque
stringData:
  password: CHANGE-ME-PASSWORD
