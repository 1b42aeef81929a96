# Prometheus scrape jobs for one site (docs/deploy.md, "Metrics"): merge into prometheus.yml.
# The cloud's /metrics names edges, cells and clock offsets: it takes a bearer token of role
# metrics (deploy/make-secrets writes metrics.token; or `hrc tokens new --role metrics`) or
# admin. The edge's /metrics has no token: keep its port (HRC_EDGE_HTTP_PORT) on a trusted
# network. Paths are where the secrets are mounted into the Prometheus container.
scrape_configs:
  # The compose stack (deploy/docker-compose.yml): the cloud's HTTPS port on HRC_HOST.
  - job_name: hrc-cloud
    scheme: https
    metrics_path: /metrics
    authorization:
      type: Bearer
      credentials_file: /etc/prometheus/hrc/metrics.token
    tls_config:
      ca_file: /etc/prometheus/hrc/ca.crt
    static_configs:
      - targets: ["localhost:8443"]  # HRC_HOST:HRC_CLOUD_PORT

  - job_name: hrc-edge
    metrics_path: /metrics
    static_configs:
      - targets: ["localhost:9107"]  # the edge box: HRC_EDGE_HTTP_PORT

  # Kubernetes (deploy/k8s/cloud.yaml): every replica by its pod, the certificate checked
  # against the Service's name (the pods are reached by IP). The token from a Secret
  # mounted into Prometheus' pod, e.g. kubectl create secret generic hrc-metrics-token
  # --from-file=metrics.token=deploy/secrets/metrics.token
  - job_name: hrc-cloud-pods
    scheme: https
    metrics_path: /metrics
    authorization:
      type: Bearer
      credentials_file: /etc/prometheus/hrc/metrics.token
    tls_config:
      ca_file: /etc/prometheus/hrc/ca.crt
      server_name: hrc-cloud
    kubernetes_sd_configs:
      - role: pod
    relabel_configs:
      - source_labels: [__meta_kubernetes_pod_label_app_kubernetes_io_name]
        regex: hrc-cloud
        action: keep
      - source_labels: [__meta_kubernetes_pod_container_port_name]
        regex: https
        action: keep
