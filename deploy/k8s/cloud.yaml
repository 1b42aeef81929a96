# The cloud decision service on Kubernetes: replicas on one PostgreSQL (postgres.yaml),
# any number of them (docs/scaling.md, "Replicas"). Each replica owns some cells through a
# per-cell lease (PostgreSQL advisory locks); instructions reach long-polls on every replica
# (LISTEN/NOTIFY); predictions for another replica's cells are forwarded to it at its pod IP
# (HRC_CLOUD_ADVERTISE_URL), its certificate checked against the Service's name. A rolling
# update never runs two engines for one cell: the new pod takes a cell only when the old
# one's lease ends, with a higher owner epoch (seq keeps growing for every robot).
# Secrets (made from deploy/make-secrets' output, docs/deploy.md "Kubernetes"):
#   hrc-cloud-tls (tls.crt, tls.key: a certificate for the name hrc-cloud, and ca.crt),
#   hrc-tokens (tokens.json), hrc-database (url).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: hrc-cloud
  labels: {app.kubernetes.io/name: hrc-cloud, app.kubernetes.io/part-of: hrc}
spec:
  replicas: 2
  strategy:
    type: RollingUpdate
    rollingUpdate: {maxSurge: 1, maxUnavailable: 0}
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
            - name: POD_IP
              valueFrom:
                fieldRef: {fieldPath: status.podIP}
            # where the other replicas forward predictions for this one's cells
            - {name: HRC_CLOUD_ADVERTISE_URL, value: "https://$(POD_IP):8443"}
            - {name: HRC_CLOUD_REPLICA_CA_FILE, value: /run/secrets/tls/ca.crt}
            - {name: HRC_CLOUD_REPLICA_TLS_NAME, value: hrc-cloud}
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
# One address for the robots and edges: any replica answers any request (no session
# affinity needed).
apiVersion: v1
kind: Service
metadata:
  name: hrc-cloud
  labels: {app.kubernetes.io/name: hrc-cloud, app.kubernetes.io/part-of: hrc}
spec:
  selector: {app.kubernetes.io/name: hrc-cloud}
  ports:
    - {name: https, port: 443, targetPort: https}
---
# A node drain or a cluster upgrade keeps one replica serving; the other's cells move to it
# within stale_after (robots read stops meanwhile, never a stale go).
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: hrc-cloud
  labels: {app.kubernetes.io/name: hrc-cloud, app.kubernetes.io/part-of: hrc}
spec:
  minAvailable: 1
  selector:
    matchLabels: {app.kubernetes.io/name: hrc-cloud}
