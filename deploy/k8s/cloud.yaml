# The cloud decision service on Kubernetes: one replica on PostgreSQL (postgres.yaml).
# One replica on purpose: until the per-cell lease lands (one engine per cell across
# replicas, docs/scaling.md), a second replica would answer for the same cells. Recreate,
# not RollingUpdate, for the same reason: an update never runs two engines at once.
# Secrets (made from deploy/make-secrets' output, docs/deploy.md "Kubernetes"):
#   hrc-cloud-tls (tls.crt, tls.key), hrc-tokens (tokens.json), hrc-database (url).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: hrc-cloud
  labels: {app.kubernetes.io/name: hrc-cloud, app.kubernetes.io/part-of: hrc}
spec:
  replicas: 1
  strategy: {type: Recreate}
  selector:
    matchLabels: {app.kubernetes.io/name: hrc-cloud}
  template:
    metadata:
      labels: {app.kubernetes.io/name: hrc-cloud, app.kubernetes.io/part-of: hrc}
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: cloud
          image: registry.example.com/hrc/hrc-cloud:0.1.0  # your registry: docs/deploy.md
          args: ["hrc", "cloud"]
          ports:
            - {name: https, containerPort: 8443}
          env:
            - {name: HRC_CLOUD_PORT, value: "8443"}
            - {name: HRC_CLOUD_TLS_CERTFILE, value: /run/secrets/tls/tls.crt}
            - {name: HRC_CLOUD_TLS_KEYFILE, value: /run/secrets/tls/tls.key}
            - {name: HRC_CLOUD_TOKENS_FILE, value: /run/secrets/tokens/tokens.json}
            - name: HRC_DATABASE_URL
              valueFrom:
                secretKeyRef: {name: hrc-database, key: url}
          volumeMounts:
            - {name: tls, mountPath: /run/secrets/tls, readOnly: true}
            - {name: tokens, mountPath: /run/secrets/tokens, readOnly: true}
            - {name: tmp, mountPath: /tmp}
          readinessProbe:
            httpGet: {path: /readyz, port: https, scheme: HTTPS}
            periodSeconds: 5
            failureThreshold: 2
          livenessProbe:
            httpGet: {path: /healthz, port: https, scheme: HTTPS}
            periodSeconds: 10
            failureThreshold: 3
          resources:
            requests: {cpu: 500m, memory: 256Mi}
            limits: {memory: 1Gi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
      volumes:
        - name: tls
          secret: {secretName: hrc-cloud-tls, defaultMode: 0440}
        - name: tokens
          secret: {secretName: hrc-tokens, defaultMode: 0440}
        - name: tmp
          emptyDir: {}
---
# One address for the robots and edges. With more replicas (after the lease work) the same
# Service spreads requests; any replica must then be able to answer for any cell.
apiVersion: v1
kind: Service
metadata:
  name: hrc-cloud
  labels: {app.kubernetes.io/name: hrc-cloud, app.kubernetes.io/part-of: hrc}
spec:
  selector: {app.kubernetes.io/name: hrc-cloud}
  ports:
    - {name: https, port: 443, targetPort: https}
