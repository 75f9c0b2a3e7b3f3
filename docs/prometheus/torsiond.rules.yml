# Alerting rules for torsiond (docs/operations.md, "Alarms" and "Prometheus").
# Load them in prometheus.yml under rule_files; the scrape job must be named
# "torsiond" for TorsiondDown. Tested by torsiond.rules.test.yml
# (promtool test rules docs/prometheus/torsiond.rules.test.yml; make check
# runs it).
groups:
  - name: torsiond
    rules:
      # The drive's own alarms (GET /api/v1/alarms): a critical one pages at
      # once, a warning one opens a ticket when it lasts.
      - alert: TorsiondCriticalAlarm
        expr: torsiond_alarm_active{severity="critical"} > 0
        for: 0s
        labels:
          severity: page
        annotations:
          summary: "torsiond {{ $labels.instance }}: critical alarm {{ $labels.alarm }} raised"
          description: "See GET /api/v1/alarms on {{ $labels.instance }}; acknowledge with POST /api/v1/alarms/{{ $labels.alarm }}/ack."
      - alert: TorsiondWarningAlarm
        expr: torsiond_alarm_active{severity="warning"} > 0
        for: 5m
        labels:
          severity: ticket
        annotations:
          summary: "torsiond {{ $labels.instance }}: alarm {{ $labels.alarm }} raised for 5 min"
      - alert: TorsiondAlarmUnacknowledged
        expr: torsiond_alarm_unacknowledged > 0
        for: 30m
        labels:
          severity: ticket
        annotations:
          summary: "torsiond {{ $labels.instance }}: alarm {{ $labels.alarm }} unacknowledged for 30 min"
      # The daemon itself.
      - alert: TorsiondEngineOverruns
        expr: sum by (instance) (increase(torsiond_engine_overruns_total[5m])) > 300
        for: 0s
        labels:
          severity: ticket
        annotations:
          summary: "torsiond {{ $labels.instance }}: {{ $value }} engine period overruns in 5 min"
          description: "The 1 ms control period is late or its work too long (docs/performance.md)."
      - alert: TorsiondStorageFailing
        expr: torsiond_storage_state{state!="ok"} == 1
        for: 1m
        labels:
          severity: page
        annotations:
          summary: "torsiond {{ $labels.instance }}: storage {{ $labels.state }}, frames are lost"
      - alert: TorsiondDown
        expr: up{job="torsiond"} == 0
        for: 1m
        labels:
          severity: page
        annotations:
          summary: "torsiond {{ $labels.instance }} is down (scrapes fail)"
