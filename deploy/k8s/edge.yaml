# The edge on every node labelled as an edge box of cell-1 (kubectl label node NAME
# hrc.example.com/edge=true hrc.example.com/cell=cell-1): one edge process per box. Another
# cell is this DaemonSet with its name, the cell label and HRC_CELLS changed (a kustomize
# overlay patching those three fields).
# hostNetwork: the cameras and robots reach the site's zenoh router on the factory network,
# not through the cluster's overlay. The spool is a hostPath directory, so predictions
# waiting for the cloud survive a pod being replaced on the same box.
# Secrets: hrc-edge (edge.token, zenoh.json5, ca.crt), from deploy/make-secrets' output.
apiVersion: apps/v1
kind: DaemonSet
metadata:
  name: hrc-edge
  labels: {app.kubernetes.io/name: hrc-edge, app.kubernetes.io/part-of: hrc}
spec:
  selector:
    matchLabels: {app.kubernetes.io/name: hrc-edge}
  updateStrategy:
    type: RollingUpdate
    rollingUpdate: {maxUnavailable: 1}
  template:
    metadata:
      labels: {app.kubernetes.io/name: hrc-edge, app.kubernetes.io/part-of: hrc}
    spec:
      nodeSelector:
        hrc.example.com/edge: "true"
        hrc.example.com/cell: cell-1
      hostNetwork: true
      dnsPolicy: ClusterFirstWithHostNet
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001  # the secret files are group-readable by the service user
        seccompProfile: {type: RuntimeDefault}
      initContainers:
        # A new hostPath directory belongs to root: hand it to the service user once.
        - name: spool-owner
          image: registry.example.com/hrc/hrc-edge:0.1.0
          command: ["chown", "10001:10001", "/var/lib/hrc/spool"]
          securityContext:
            runAsNonRoot: false
            runAsUser: 0
            capabilities: {drop: [ALL], add: [CHOWN]}
          volumeMounts:
            - {name: spool, mountPath: /var/lib/hrc/spool}
      containers:
        - name: edge
          image: registry.example.com/hrc/hrc-edge:0.1.0  # models baked in at /models
          args: ["hrc", "edge"]
          env:
            - name: HRC_EDGE_ID
              valueFrom:
                fieldRef: {fieldPath: spec.nodeName}
            - {name: HRC_CELLS, value: cell-1}
            - {name: HRC_CLOUD_URL, value: "https://hrc-cloud.hrc.svc.cluster.local"}
            - {name: HRC_CLOUD_TOKEN_FILE, value: /run/secrets/hrc/edge.token}
            - {name: SSL_CERT_FILE, value: /run/secrets/hrc/ca.crt}
            - {name: HRC_ZENOH_MODE, value: client}
            - {name: HRC_ZENOH_CONNECT, value: "tls/zenoh-router.site.example.com:7447"}
            - {name: HRC_ZENOH_CONFIG, value: /run/secrets/hrc/zenoh.json5}
            - {name: HRC_HTTP_HOST, value: "127.0.0.1"}
            - {name: HRC_HTTP_PORT, value: "9107"}
          volumeMounts:
            - {name: spool, mountPath: /var/lib/hrc/spool}
            - {name: secrets, mountPath: /run/secrets/hrc, readOnly: true}
            - {name: tmp, mountPath: /tmp}
          readinessProbe:
            exec: {command: ["python", "/opt/hrc/healthcheck.py", "edge"]}
            periodSeconds: 10
          livenessProbe:
            exec: {command: ["python", "/opt/hrc/healthcheck.py", "edge"]}
            periodSeconds: 20
            failureThreshold: 3
            initialDelaySeconds: 60
          resources:
            requests: {cpu: "1500m", memory: 1Gi}
            limits: {memory: 3Gi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
      volumes:
        - name: spool
          hostPath: {path: /var/lib/hrc/spool, type: DirectoryOrCreate}
        - name: secrets
          secret: {secretName: hrc-edge, defaultMode: 0440}
        - name: tmp
          emptyDir: {}
