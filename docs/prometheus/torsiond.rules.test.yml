# promtool test rules docs/prometheus/torsiond.rules.test.yml
rule_files:
  - torsiond.rules.yml
evaluation_interval: 15s
tests:
  # a critical alarm pages at once, and not before it is raised
  - interval: 15s
    input_series:
      - series: 'torsiond_alarm_active{job="torsiond",instance="drive1:8080",alarm="storage_error",severity="critical"}'
        values: '0 0 1 1 0'
      - series: 'torsiond_alarm_active{job="torsiond",instance="drive1:8080",alarm="shaft_in_pp_high",severity="warning"}'
        values: '0 1x30'
    alert_rule_test:
      - eval_time: 15s
        alertname: TorsiondCriticalAlarm
        exp_alerts: []
      - eval_time: 30s
        alertname: TorsiondCriticalAlarm
        exp_alerts:
          - exp_labels:
              severity: page
              job: torsiond
              instance: "drive1:8080"
              alarm: storage_error
            exp_annotations:
              summary: "torsiond drive1:8080: critical alarm storage_error raised"
              description: "See GET /api/v1/alarms on drive1:8080; acknowledge with POST /api/v1/alarms/storage_error/ack."
      - eval_time: 60s
        alertname: TorsiondCriticalAlarm
        exp_alerts: []
      # a warning alarm: a ticket after 5 min, not at 4 min
      - eval_time: 4m
        alertname: TorsiondWarningAlarm
        exp_alerts: []
      - eval_time: 5m15s
        alertname: TorsiondWarningAlarm
        exp_alerts:
          - exp_labels:
              severity: ticket
              job: torsiond
              instance: "drive1:8080"
              alarm: shaft_in_pp_high
            exp_annotations:
              summary: "torsiond drive1:8080: alarm shaft_in_pp_high raised for 5 min"
  # unacknowledged for 30 min
  - interval: 1m
    input_series:
      - series: 'torsiond_alarm_unacknowledged{job="torsiond",instance="drive1:8080",alarm="shaft_in_pp_high",severity="warning"}'
        values: '1x40'
    alert_rule_test:
      - eval_time: 29m
        alertname: TorsiondAlarmUnacknowledged
        exp_alerts: []
      - eval_time: 31m
        alertname: TorsiondAlarmUnacknowledged
        exp_alerts:
          - exp_labels:
              severity: ticket
              job: torsiond
              instance: "drive1:8080"
              alarm: shaft_in_pp_high
            exp_annotations:
              summary: "torsiond drive1:8080: alarm shaft_in_pp_high unacknowledged for 30 min"
  # overruns: 2 a second (600 in 5 min) fire, 0.5 a second (150) do not
  - interval: 1m
    input_series:
      - series: 'torsiond_engine_overruns_total{job="torsiond",instance="drive1:8080",cause="work"}'
        values: '0+120x10'
      - series: 'torsiond_engine_overruns_total{job="torsiond",instance="drive2:8080",cause="work"}'
        values: '0+30x10'
    alert_rule_test:
      - eval_time: 8m
        alertname: TorsiondEngineOverruns
        exp_alerts:
          - exp_labels:
              severity: ticket
              instance: "drive1:8080"
            exp_annotations:
              summary: "torsiond drive1:8080: 600 engine period overruns in 5 min"
              description: "The 1 ms control period is late or its work too long (docs/performance.md)."
  # storage failing for a minute pages; torsiond down for a minute pages
  - interval: 30s
    input_series:
      - series: 'torsiond_storage_state{job="torsiond",instance="drive1:8080",state="disk_full"}'
        values: '0 1 1 1 1'
      - series: 'torsiond_storage_state{job="torsiond",instance="drive1:8080",state="ok"}'
        values: '1 0 0 0 0'
      - series: 'up{job="torsiond",instance="drive1:8080"}'
        values: '1 0 0 0 0'
    alert_rule_test:
      - eval_time: 1m
        alertname: TorsiondStorageFailing
        exp_alerts: []
      - eval_time: 90s
        alertname: TorsiondStorageFailing
        exp_alerts:
          - exp_labels:
              severity: page
              job: torsiond
              instance: "drive1:8080"
              state: disk_full
            exp_annotations:
              summary: "torsiond drive1:8080: storage disk_full, frames are lost"
      - eval_time: 90s
        alertname: TorsiondDown
        exp_alerts:
          - exp_labels:
              severity: page
              job: torsiond
              instance: "drive1:8080"
            exp_annotations:
              summary: "torsiond drive1:8080 is down (scrapes fail)"
