# A reference PostgreSQL for the cloud: one instance with a persistent volume. Production
# sites usually run a managed or operator-run PostgreSQL instead; the cloud needs only the
# URL in the hrc-database secret (postgresql+psycopg://hrc:PASSWORD@hrc-postgres:5432/hrc).
# Secret hrc-postgres: password.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: hrc-postgres
  labels: {app.kubernetes.io/name: hrc-postgres, app.kubernetes.io/part-of: hrc}
spec:
  serviceName: hrc-postgres
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: hrc-postgres}
  template:
    metadata:
      labels: {app.kubernetes.io/name: hrc-postgres, app.kubernetes.io/part-of: hrc}
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 999
        fsGroup: 999
      containers:
        - name: postgres
          image: postgres:16.6-bookworm
          ports:
            - {name: postgres, containerPort: 5432}
          env:
            - {name: POSTGRES_USER, value: hrc}
            - {name: POSTGRES_DB, value: hrc}
            - {name: PGDATA, value: /var/lib/postgresql/data/pgdata}
            - name: POSTGRES_PASSWORD
              valueFrom:
                secretKeyRef: {name: hrc-postgres, key: password}
          volumeMounts:
            - {name: data, mountPath: /var/lib/postgresql/data}
          readinessProbe:
            exec: {command: ["pg_isready", "-U", "hrc", "-d", "hrc"]}
            periodSeconds: 5
          resources:
            requests: {cpu: 250m, memory: 256Mi}
  volumeClaimTemplates:
    - metadata: {name: data}
      spec:
        accessModes: [ReadWriteOnce]
        resources:
          requests: {storage: 20Gi}
---
apiVersion: v1
kind: Service
metadata:
  name: hrc-postgres
  labels: {app.kubernetes.io/name: hrc-postgres, app.kubernetes.io/part-of: hrc}
spec:
  selector: {app.kubernetes.io/name: hrc-postgres}
  ports:
    - {name: postgres, port: 5432, targetPort: postgres}
