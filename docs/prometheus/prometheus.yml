# Prometheus scraping a fleet of torsiond instances, one per drive (docs/fleet.md).
# Each target is one torsiond (systemd: torsiond@DRIVE, its own port); the `drive`
# label names the drive in every series, queries and alerts. Checked by
# tests/cli/test_fleet.sh with `promtool check config`.
global:
  scrape_interval: 5s       # the figures of /metrics are 1 s windows: 5 s keeps every fifth
  evaluation_interval: 5s

rule_files:
  - torsiond.rules.yml      # the alerting rules (docs/prometheus/torsiond.rules.yml)

scrape_configs:
  - job_name: torsiond
    metrics_path: /metrics
    scrape_timeout: 2s
    # with protect_reads on, a `ro` token:
    # authorization: {type: Bearer, credentials_file: /etc/prometheus/torsiond.token}
    static_configs:
      - targets: ["mill-a.plant.example:8081"]
        labels: {drive: mill-a}
      - targets: ["mill-b.plant.example:8082"]
        labels: {drive: mill-b}
      - targets: ["mill-c.plant.example:8083"]
        labels: {drive: mill-c}
