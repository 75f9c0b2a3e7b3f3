openapi: 3.0.3
info:
  title: torsiond HTTP API
  version: "1"
  description: |
    Real-time drive-train simulation of a coal-pulverizer drive with MR damping:
    status, setpoints, history, events, audit, model modes, a 10 Hz event stream,
    Prometheus metrics and probes. Prose reference: docs/api.md.

    Every error, on every route (unknown paths and wrong methods included), is
    `{"error": {"code": "...", "message": "..."}}` with the matching HTTP status.
    Every response carries `X-Content-Type-Options: nosniff`; the API, metrics,
    probes and errors carry `Cache-Control: no-store`.

    Writes (PUT, POST) need `Authorization: Bearer <token>` with an `rw` token;
    POST /api/v1/ingest takes an `ingest` token too. Reads are open unless the
    daemon runs with `protect_reads`, in which case the routes marked with the
    bearer scheme need a `ro`, `ingest` or `rw` token too.
  license:
    name: see the repository
servers:
  - url: http://127.0.0.1:8080
    description: default listener
tags:
  - name: drive
    description: "the simulated or measured drive: status, setpoints, scenario, the model's modes"
  - name: rig
    description: "rig mode: live measurements in, the damping command out"
  - name: alarms
    description: "alarm definitions, states, acknowledgement and shelving"
  - name: data
    description: "stored time series, events and the audit log"
  - name: operations
    description: "metrics and probes for monitoring systems and load balancers"
  - name: dashboard
    description: "the operators' web dashboard's files"

paths:
  /api/v1/status:
    get:
      tags: [drive]
      summary: The drive now
      operationId: getStatus
      security: [{}, {bearerAuth: []}]
      responses:
        "200":
          description: the daemon's status document
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Status"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}

  /api/v1/setpoints:
    get:
      tags: [drive]
      summary: The setpoints in force
      operationId: getSetpoints
      security: [{}, {bearerAuth: []}]
      parameters:
        - name: If-None-Match
          in: header
          required: false
          description: an ETag (or `*`); when it is current the answer is 304
          schema: {type: string}
      responses:
        "200":
          description: the setpoints
          headers:
            ETag: {$ref: "#/components/headers/ETag"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Setpoints"}
        "304":
          description: not modified since the ETag given in If-None-Match
          headers:
            ETag: {$ref: "#/components/headers/ETag"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}
    put:
      tags: [drive]
      summary: Change setpoints (partial update, audited)
      description: |
        Fields not given keep their values. Out-of-range or unknown fields are a
        400 whose message names the field (`setpoints.epsilon: must be in [0.001, 100], got 200`);
        the ranges are at GET /api/v1/setpoints/schema.
        With If-Match the update happens only if the setpoints are still those of
        that ETag (else 412). A 200 means the change and its audit rows are on disk;
        when storage cannot record it, it is not applied (507 disk full, 503 with
        Retry-After otherwise).
      operationId: putSetpoints
      security: [{bearerAuth: []}]
      parameters:
        - name: If-Match
          in: header
          required: false
          description: the ETag read with GET (passed to the daemon as is)
          schema: {type: string, example: '"sp-42a51364-3"'}
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/SetpointsPatch"}
            example: {damping_mode: constant, damping_Nspm: 1125}
      responses:
        "200":
          description: the setpoints now in force
          headers:
            ETag: {$ref: "#/components/headers/ETag"}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Setpoints"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "409": {$ref: "#/components/responses/Conflict"}
        "412": {$ref: "#/components/responses/PreconditionFailed"}
        "413": {$ref: "#/components/responses/PayloadTooLarge"}
        "503": {$ref: "#/components/responses/Unavailable"}
        "507": {$ref: "#/components/responses/InsufficientStorage"}

  /api/v1/setpoints/schema:
    get:
      tags: [drive]
      summary: The setpoints' JSON Schema with the ranges the daemon checks
      description: |
        A JSON Schema of PUT /api/v1/setpoints's body from the one table that validates
        it: each number's `minimum`, `maximum` (inclusive) and `unit` ("1":
        dimensionless), the actuator's from the running plant's c_min..c_max.
      operationId: getSetpointsSchema
      security: [{}, {bearerAuth: []}]
      responses:
        "200":
          description: the schema
          content:
            application/json:
              schema: {type: object, additionalProperties: true}
              example:
                type: object
                additionalProperties: false
                properties:
                  damping_mode: {type: string, enum: ["off", constant, semi-active]}
                  epsilon: {type: number, minimum: 0.001, maximum: 100, unit: "1", description: "correction coefficient of the semi-active law, eq. (9)"}
                  damping_Nspm: {type: number, minimum: 0, maximum: 5000, unit: N s/m, description: per-actuator damping c in constant mode}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}

  /api/v1/scenario:
    post:
      tags: [drive]
      summary: Restart a start-up or change the load (audited)
      operationId: postScenario
      security: [{bearerAuth: []}]
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: "#/components/schemas/Scenario"}
            examples:
              startup: {value: {action: startup}}
              resonant: {value: {load: {k: 0.425, a: 1, kind: square}}}
      responses:
        "200":
          description: already in force
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Ok"}
        "202":
          description: queued for the engine
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Ok"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "409": {$ref: "#/components/responses/Conflict"}
        "413": {$ref: "#/components/responses/PayloadTooLarge"}
        "503": {$ref: "#/components/responses/Unavailable"}
        "507": {$ref: "#/components/responses/InsufficientStorage"}

  /api/v1/ingest:
    post:
      tags: [rig]
      summary: A batch of a rig's measurements (rig mode), answered once committed
      description: |
        All or nothing; formats, channel map and rules in docs/rig.md. The
        Content-Type picks the format (text/plain, none or
        application/x-www-form-urlencoded: InfluxDB line protocol; text/csv;
        application/json). The body may hold ingest_max_body_mb MiB. A 200 is
        sent only after the samples are committed; the controller has the newest
        values of a well-formed batch as soon as it is parsed.
      operationId: postIngest
      security: [{bearerAuth: []}]
      parameters:
        - name: precision
          in: query
          required: false
          description: unit of line protocol's time stamps
          schema: {type: string, enum: [ns, n, us, u, ms, s], default: ns}
      requestBody:
        required: true
        content:
          text/plain:
            schema: {type: string}
            example: "torsion,rig=r1 shaft_in_torque_Nm=120.5,housing_torque_Nm=410.2 1734000000000000000\n"
          text/csv:
            schema: {type: string}
            example: "t,shaft_in_torque_Nm,housing_torque_Nm\n1734000000.001,120.5,410.2\n"
          application/json:
            schema: {}
            examples:
              columnar: {value: {t0: 1734000000.0, rate_hz: 1000, channels: {shaft_in_torque_Nm: [120.5, 121.0]}}}
              list: {value: [{t: 1734000000.001, shaft_in_torque_Nm: 120.5}]}
      responses:
        "200":
          description: committed
          content:
            application/json:
              schema: {$ref: "#/components/schemas/IngestResult"}
        "400":
          description: a refused batch (nothing stored), naming the line or JSON path and the field
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Error"}
              example: {error: {code: bad_request, message: "line 2: field housing_torque_Nm: NaN is not a finite number"}}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "409":
          description: a sample conflicts with a stored one (same channel and millisecond, another value); nothing stored
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Error"}
        "413": {$ref: "#/components/responses/PayloadTooLarge"}
        "415":
          description: a Content-Type none of the three formats
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Error"}
        "501":
          description: the source is the simulation, or this build cannot store ingested samples
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Error"}
              example: {error: {code: not_implemented, message: "ingest: source = simulation; start torsiond with --source rig"}}
        "503": {$ref: "#/components/responses/Unavailable"}
        "507": {$ref: "#/components/responses/InsufficientStorage"}

  /api/v1/command:
    get:
      tags: [rig]
      summary: The damping command of the latest control period
      operationId: getCommand
      security: [{}, {bearerAuth: []}]
      responses:
        "200":
          description: the command, its time and the controller's state
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Command"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}

  /api/v1/fatigue:
    get:
      tags: [drive]
      summary: Fatigue consumed at each shaft section (rainflow, S-N, Miner) since fatigue_since
      operationId: getFatigue
      security: [{}, {bearerAuth: []}]
      responses:
        "200":
          description: per section the cycles, damage, damage rate per hour and life at that rate (docs/api.md)
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Fatigue"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/Unavailable"}

  /api/v1/fatigue/history:
    get:
      tags: [drive]
      summary: The stored damage and damage rate of the shaft sections over a time range
      description: |
        The rows stored every `cm_store_s` of frame time (docs/fatigue.md). When
        the range holds more rows than `points`, it is cut into `points` equal
        buckets and each gives its last row (the damage is cumulative: its values
        stay exact, `t` says when). `damage` is counted since `counted_from`, as
        GET /api/v1/fatigue's.
      operationId: getFatigueHistory
      security: [{}, {bearerAuth: []}]
      parameters:
        - name: from
          in: query
          required: true
          description: start (must be before `to`); a Time
          schema: {$ref: "#/components/schemas/Time"}
        - name: to
          in: query
          required: true
          description: end; a Time
          schema: {$ref: "#/components/schemas/Time"}
        - name: section
          in: query
          required: false
          description: one section (GET /api/v1/fatigue's names); default every one
          schema: {type: string}
        - name: points
          in: query
          required: false
          description: at most this many rows per section
          schema: {type: integer, minimum: 1, maximum: 10000, default: 1000}
      responses:
        "200":
          description: per section the rows' times, damage and damage rate
          content:
            application/json:
              schema: {$ref: "#/components/schemas/FatigueHistory"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/Unavailable"}

  /api/v1/modes/history:
    get:
      tags: [drive]
      summary: The stored frequency and damping ratio of the modes tracked on a channel over a time range
      description: |
        The rows stored every `cm_store_s` of frame time; null where the mode was
        not found. Decimated to `points` as GET /api/v1/fatigue/history.
      operationId: getModesHistory
      security: [{}, {bearerAuth: []}]
      parameters:
        - name: channel
          in: query
          required: true
          schema: {type: string, enum: [shaft_in_torque_Nm, shaft_out_torque_Nm, housing_angle_rad]}
        - name: from
          in: query
          required: true
          description: start (must be before `to`); a Time
          schema: {$ref: "#/components/schemas/Time"}
        - name: to
          in: query
          required: true
          description: end; a Time
          schema: {$ref: "#/components/schemas/Time"}
        - name: points
          in: query
          required: false
          description: at most this many rows per mode
          schema: {type: integer, minimum: 1, maximum: 10000, default: 1000}
      responses:
        "200":
          description: per tracked mode the rows' times, frequencies and damping ratios
          content:
            application/json:
              schema: {$ref: "#/components/schemas/ModesHistory"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/Unavailable"}

  /api/v1/spectrum:
    get:
      tags: [drive]
      summary: A channel's Welch density over the moving window, with the model's and the tracked modes
      operationId: getSpectrum
      security: [{}, {bearerAuth: []}]
      parameters:
        - name: channel
          in: query
          required: true
          schema: {type: string, enum: [shaft_in_torque_Nm, shaft_out_torque_Nm, housing_angle_rad]}
        - name: fmax
          in: query
          description: the highest frequency returned, Hz (> 0; default every bin up to Nyquist)
          schema: {type: number, minimum: 0, exclusiveMinimum: true}
        - name: window
          in: query
          description: >-
            the density over the newest this many seconds of the moving window: the mean of the
            newest k = round(2 window fs / segment) - 1 segments (at least 1), window in
            [segment / fs, spectrum_window_s] (else 400 naming the limits); default the whole
            configured window. The answer's window_s and segments say what was used; tracked[]
            is always the last evaluation's, on the whole window
          schema: {type: number, minimum: 0, exclusiveMinimum: true}
      responses:
        "200":
          description: the density (unit^2/Hz) on the bins f, and the modes
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Spectrum"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/Unavailable"}

  /api/v1/modes/baseline:
    post:
      tags: [drive]
      summary: Relearn the tracked modes' baseline from the live data (the drive's own settled frequencies)
      description: >-
        Forgets the baseline of every channel; from the next evaluation whose density window is
        full, it is learned anew over mode_baseline_s (60 s when that is 0). Needs an rw token.
        Logged with the token's name. mode_shift_pct is measured against the baseline
        (docs/spectrum.md §6).
      operationId: relearnModesBaseline
      security: [{bearerAuth: []}]
      requestBody:
        required: false
        content:
          application/json:
            schema: {type: object, additionalProperties: false, maxProperties: 0}
      responses:
        "200":
          description: learning
          content:
            application/json:
              schema:
                type: object
                properties:
                  learning: {type: boolean}
                  window_s: {type: number}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/Unavailable"}

  /api/v1/alarms:
    get:
      tags: [alarms]
      summary: The alarms, their states, since when, the value that tripped each and the threshold
      operationId: getAlarms
      security: [{}, {bearerAuth: []}]
      responses:
        "200":
          description: every configured alarm, in definition order (docs/api.md, "Alarms")
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Alarms"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}

  /api/v1/alarms/config:
    get:
      tags: [alarms]
      summary: The alarm definitions (the configuration's), thresholds per M_n and in N m
      operationId: getAlarmsConfig
      security: [{}, {bearerAuth: []}]
      responses:
        "200":
          description: M_n and the definitions
          content:
            application/json:
              schema: {$ref: "#/components/schemas/AlarmsConfig"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}

  /api/v1/alarms/{id}/ack:
    post:
      tags: [alarms]
      summary: Acknowledge an alarm (audited; answered once the audit row is committed)
      operationId: ackAlarm
      security: [{bearerAuth: []}]
      parameters:
        - {name: id, in: path, required: true, example: shaft_in_pp_high, schema: {type: string, pattern: '^[a-z0-9_]{1,31}$'}}
      responses:
        "200":
          description: acknowledged; the alarm after it
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Alarm"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "404": {$ref: "#/components/responses/NotFound"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "409":
          description: nothing to acknowledge (normal, active_acked or shelved)
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Error"}
              example: {error: {code: conflict, message: "alarms.shaft_in_pp_high: nothing to acknowledge (state normal)"}}
        "503": {$ref: "#/components/responses/Unavailable"}
        "507": {$ref: "#/components/responses/InsufficientStorage"}

  /api/v1/alarms/{id}/shelve:
    post:
      tags: [alarms]
      summary: Shelve an alarm for a stated time (audited)
      operationId: shelveAlarm
      security: [{bearerAuth: []}]
      parameters:
        - {name: id, in: path, required: true, example: shaft_in_pp_high, schema: {type: string, pattern: '^[a-z0-9_]{1,31}$'}}
      requestBody:
        required: true
        content:
          application/json:
            schema:
              type: object
              additionalProperties: false
              required: [duration_s]
              properties:
                duration_s: {type: number, minimum: 0, exclusiveMinimum: true, maximum: 86400}
      responses:
        "200":
          description: shelved; the alarm after it
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Alarm"}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "403": {$ref: "#/components/responses/Forbidden"}
        "404": {$ref: "#/components/responses/NotFound"}
        "503": {$ref: "#/components/responses/Unavailable"}
        "507": {$ref: "#/components/responses/InsufficientStorage"}

  /api/v1/history:
    get:
      tags: [data]
      summary: Bucketed history of channels
      description: |
        For each of `points` buckets between `from` and `to`: count, min, max,
        mean and RMS, from the storage tier that fits the range. Unknown query
        parameters, or one given twice, are a 400 naming the parameter.
      operationId: getHistory
      security: [{}, {bearerAuth: []}]
      parameters:
        - name: channels
          in: query
          required: true
          description: 1 to 32 comma-separated channel names (`[A-Za-z0-9_.-]`, at most 63 characters, none twice)
          style: form
          explode: false
          schema:
            type: array
            minItems: 1
            maxItems: 32
            uniqueItems: true
            items: {type: string, pattern: '^[A-Za-z0-9_.-]{1,63}$'}
          example: [shaft_in_torque_Nm, shaft_out_torque_Nm]
        - name: from
          in: query
          required: true
          description: start (must be before `to`); a Time
          schema: {$ref: "#/components/schemas/Time"}
        - name: to
          in: query
          required: true
          description: end; a Time
          schema: {$ref: "#/components/schemas/Time"}
        - name: points
          in: query
          required: false
          schema: {type: integer, minimum: 1, maximum: 10000, default: 1000}
        - name: format
          in: query
          required: false
          schema: {type: string, enum: [json, csv], default: json}
      responses:
        "200":
          description: the buckets; a bucket's `t` is its start
          headers:
            Content-Disposition:
              description: CSV only, a download with from and to (UTC) in its name
              schema: {type: string, example: 'attachment; filename="torsiond-history-20261216T220000Z-20261216T230000Z.csv"'}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/History"}
            text/csv:
              schema:
                type: string
                description: "header `t,<ch>_count,<ch>_min,<ch>_max,<ch>_mean,<ch>_rms,...` (the unit is in the channel's name), then one line per bucket, `t` its start in Unix s (empty fields for empty buckets)"
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/Unavailable"}

  /api/v1/raw:
    get:
      tags: [data]
      summary: One channel's stored samples, a page at a time
      description: |
        The stored samples of one channel in [from, to), oldest first, as
        stored (float32, 9 significant digits; rig time stamps to the nearest
        ms). Page with `next_cursor` (JSON) or the `X-Next-Cursor` header
        (CSV) until it is null/absent: every sample exactly once. Every bad
        parameter is a 400 naming it.
      operationId: getRaw
      security: [{}, {bearerAuth: []}]
      parameters:
        - name: channel
          in: query
          required: true
          description: a stored channel's name (unknown is a 400)
          schema: {type: string, pattern: '^[A-Za-z0-9_.-]{1,63}$', example: housing_torque_Nm}
        - name: from
          in: query
          required: true
          description: start, Unix seconds (decimal, 1970..2200; must be less than `to`)
          schema: {type: number, example: 1765718400}
        - name: to
          in: query
          required: true
          description: end (excluded), Unix seconds (decimal, 1970..2200)
          schema: {type: number, example: 1765718410}
        - name: limit
          in: query
          required: false
          schema: {type: integer, minimum: 1, maximum: 100000, default: 10000}
        - name: cursor
          in: query
          required: false
          description: the previous page's `next_cursor` for the same from/to (opaque)
          schema: {type: string}
        - name: format
          in: query
          required: false
          schema: {type: string, enum: [json, csv], default: json}
      responses:
        "200":
          description: a page of samples
          headers:
            Content-Disposition:
              description: 'CSV only: attachment; filename="torsiond-raw-NAME-FROM-TO.csv"'
              schema: {type: string}
            X-Next-Cursor:
              description: CSV only, when more samples follow
              schema: {type: string}
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Raw"}
            text/csv:
              schema:
                type: string
                description: "header `t,NAME`, then one line `T,V` per sample"
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "404": {$ref: "#/components/responses/NotFound"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}
        "503": {$ref: "#/components/responses/Unavailable"}

  /api/v1/channels:
    get:
      tags: [data]
      summary: Channel names, units and rates
      operationId: getChannels
      security: [{}, {bearerAuth: []}]
      responses:
        "200":
          description: the channels
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Channels"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}

  /api/v1/events:
    get:
      tags: [data]
      summary: Events (start-ups, mode changes, controller fallbacks, alarms)
      description: |
        Newest first by default (page with `before` = `next.before`); oldest first
        when `after` is given alone or with `order=asc` (page with `after` =
        `next.after`). Filters by kind and by time combine with both orders.
      operationId: getEvents
      security: [{}, {bearerAuth: []}]
      parameters:
        - {$ref: "#/components/parameters/after"}
        - name: before
          in: query
          required: false
          description: return rows with an id smaller than this (the newest-first cursor)
          schema: {type: integer, format: int64, minimum: 1}
        - {$ref: "#/components/parameters/limit"}
        - name: kind
          in: query
          required: false
          description: one event kind or a comma list of up to 8
          style: form
          explode: false
          schema:
            type: array
            minItems: 1
            maxItems: 8
            items: {type: string, pattern: '^[A-Za-z0-9_.-]{1,63}$'}
          example: [startup, mode]
        - name: from
          in: query
          required: false
          description: only rows with t >= from; a Time
          schema: {$ref: "#/components/schemas/Time"}
        - name: to
          in: query
          required: false
          description: only rows with t < to; a Time
          schema: {$ref: "#/components/schemas/Time"}
        - name: order
          in: query
          required: false
          description: "desc: newest first; asc: oldest first. Default: asc when `after` is given alone, else desc"
          schema: {type: string, enum: [asc, desc]}
      responses:
        "200":
          description: a page of events
          content:
            application/json:
              schema:
                type: object
                required: [order, events, next]
                properties:
                  order: {type: string, enum: [asc, desc]}
                  events:
                    type: array
                    items:
                      type: object
                      properties:
                        id: {type: integer}
                        t: {type: number, description: Unix s}
                        kind: {type: string}
                        message: {type: string, nullable: true}
                  next:
                    type: object
                    nullable: true
                    description: "null: the page is not full; else the cursor of the next page ({before: ID} or {after: ID})"
                    properties:
                      before: {type: integer}
                      after: {type: integer}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}

  /api/v1/audit:
    get:
      tags: [data]
      summary: Accepted setpoint changes
      operationId: getAudit
      security: [{}, {bearerAuth: []}]
      parameters:
        - {$ref: "#/components/parameters/after"}
        - {$ref: "#/components/parameters/limit"}
      responses:
        "200":
          description: a page of audit rows (time, client address, token name, field, old and new value), oldest first
          content:
            application/json:
              schema:
                type: object
                properties:
                  audit:
                    type: array
                    items:
                      type: object
                      properties:
                        id: {type: integer}
                        t: {type: number, description: Unix s}
                        client: {type: string, nullable: true}
                        token: {type: string, nullable: true, description: the token's name}
                        field: {type: string, example: damping_Nspm}
                        old: {description: "the field's value before, as a JSON value (number, string, the load object); null if none", anyOf: [{type: number, nullable: true}, {type: string}, {type: object}]}
                        new: {description: "the field's value after, as a JSON value", anyOf: [{type: number, nullable: true}, {type: string}, {type: object}]}
        "400": {$ref: "#/components/responses/BadRequest"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}

  /api/v1/model/eigen:
    get:
      tags: [drive]
      summary: Natural modes of the running plant (below 200 Hz)
      operationId: getEigen
      security: [{}, {bearerAuth: []}]
      responses:
        "200":
          description: modes with a rigid and an elastic housing support
          content:
            application/json:
              schema: {$ref: "#/components/schemas/Eigen"}
        "401": {$ref: "#/components/responses/Unauthorized"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}

  /api/v1/stream:
    get:
      tags: [drive]
      summary: Server-sent events, the status at 10 Hz
      description: |
        `retry: 1000`, then an `event: status` at once and every 100 ms whose
        `data:` lines carry the status document; a `: heartbeat <unix time>`
        comment every second. Slow readers skip to the latest event. Streams end
        when the server stops.
      operationId: getStream
      security: [{}, {bearerAuth: []}]
      responses:
        "200":
          description: an endless event stream
          content:
            text/event-stream:
              schema: {type: string}
              example: "event: status\ndata: {\"source\":\"simulation\",\"mode\":\"running\"}\n\n"
        "401": {$ref: "#/components/responses/Unauthorized"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "503": {$ref: "#/components/responses/Unavailable"}

  /metrics:
    get:
      tags: [operations]
      summary: Prometheus metrics (text format 0.0.4)
      description: |
        The daemon's metrics, then the server's own:
        `torsiond_http_requests_total{code}` (counter),
        `torsiond_http_streams_open` (gauge),
        `torsiond_http_request_duration_seconds` (histogram).
      operationId: getMetrics
      security: [{}, {bearerAuth: []}]
      responses:
        "200":
          description: text exposition
          content:
            text/plain:
              schema: {type: string}
              example: "# HELP torsiond_http_requests_total HTTP responses sent, by status code.\n# TYPE torsiond_http_requests_total counter\ntorsiond_http_requests_total{code=\"200\"} 1027\n"
        "401": {$ref: "#/components/responses/Unauthorized"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "500": {$ref: "#/components/responses/Internal"}

  /livez:
    get:
      tags: [operations]
      summary: Liveness probe (always open)
      operationId: getLivez
      security: []
      responses:
        "200":
          description: the process answers
          content:
            application/json:
              schema:
                type: object
                properties:
                  status: {type: string, enum: [ok]}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}

  /readyz:
    get:
      tags: [operations]
      summary: Readiness probe (always open)
      operationId: getReadyz
      security: []
      responses:
        "200":
          description: the engine runs and the listener is up
          content:
            application/json:
              schema:
                type: object
                properties:
                  status: {type: string, enum: [ready]}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}
        "503": {$ref: "#/components/responses/Unavailable"}

  /:
    get:
      tags: [dashboard]
      summary: The dashboard (index.html of static_dir)
      operationId: getIndex
      security: []
      responses:
        "200":
          description: the page
          content:
            text/html:
              schema: {type: string}
        "404": {$ref: "#/components/responses/NotFound"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}

  /{file}:
    get:
      tags: [dashboard]
      summary: A static file of the dashboard
      description: |
        Files in static_dir or a folder below it, with extensions .html .js .mjs
        .css .svg .png .json .map .ico .txt .woff2 (others: 404). A `..` segment is
        a 400; names starting with `.` and links leading out of static_dir are 404;
        a folder without its trailing slash redirects (301) to it with the slash,
        which serves its index.html. The path may contain slashes.
      operationId: getStatic
      security: []
      parameters:
        - name: file
          in: path
          required: true
          schema: {type: string, example: app.js}
      responses:
        "200":
          description: the file, with the type of its extension
          content:
            "*/*":
              schema: {type: string, format: binary}
        "301":
          description: a folder; Location names it with a trailing slash
          headers:
            Location: {schema: {type: string}}
        "400": {$ref: "#/components/responses/BadRequest"}
        "404": {$ref: "#/components/responses/NotFound"}
        "405": {$ref: "#/components/responses/MethodNotAllowed"}

components:
  securitySchemes:
    bearerAuth:
      type: http
      scheme: bearer
      description: |
        A token from the daemon's token file (`NAME TOKEN rw|ro|ingest` lines). `rw`
        tokens may write; `ro` tokens only read (403 on a write); `ingest` tokens
        read and may POST /api/v1/ingest, nothing else that writes. Missing, malformed
        or unknown tokens get 401 with `WWW-Authenticate: Bearer realm="torsiond"`.

  headers:
    ETag:
      description: version of the setpoints (a quoted string)
      schema: {type: string, example: '"sp-42a51364-3"'}
    Allow:
      description: the methods the path accepts
      schema: {type: string, example: "GET, HEAD, PUT, OPTIONS"}
    WWW-Authenticate:
      schema: {type: string, example: 'Bearer realm="torsiond", error="invalid_token"'}

  parameters:
    after:
      name: after
      in: query
      required: false
      description: return rows with an id greater than this
      schema: {type: integer, format: int64, minimum: 0, default: 0}
    limit:
      name: limit
      in: query
      required: false
      schema: {type: integer, minimum: 1, maximum: 1000, default: 100}

  responses:
    BadRequest:
      description: a bad parameter or field, named in the message
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
          example: {error: {code: bad_request, message: "points: must be an integer in [1, 10000]"}}
    Unauthorized:
      description: no token, not a Bearer token, or an unknown token
      headers:
        WWW-Authenticate: {$ref: "#/components/headers/WWW-Authenticate"}
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
          example: {error: {code: unauthorized, message: "missing 'Authorization: Bearer <token>'"}}
    Forbidden:
      description: a read-only token on a write, or an ingest token on a write other than POST /api/v1/ingest
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
          example: {error: {code: forbidden, message: "token 'dashboard' is read-only"}}
    NotFound:
      description: no such route, file or channel
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
          example: {error: {code: not_found, message: "/api/v1/nope: no such route"}}
    MethodNotAllowed:
      description: the path exists, not for this method
      headers:
        Allow: {$ref: "#/components/headers/Allow"}
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
          example: {error: {code: method_not_allowed, message: "POST not allowed here; allowed: GET, HEAD, OPTIONS"}}
    PreconditionFailed:
      description: the If-Match ETag is no longer current; nothing changed
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
          example: {error: {code: precondition_failed, message: "setpoints changed since \"sp-42a51364-2\" (now \"sp-42a51364-3\"): reload and retry"}}
    PayloadTooLarge:
      description: the body exceeds max_body (65536 bytes by default)
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
          example: {error: {code: payload_too_large, message: "body larger than 65536 bytes"}}
    Internal:
      description: the daemon failed to build the document
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
          example: {error: {code: internal, message: "status: internal error in the daemon"}}
    Conflict:
      description: the database cannot take the change (a speed_factor across 1 from its time base); nothing changed
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
          example: {error: {code: conflict, message: "setpoints.speed_factor: this database holds wall-clock time (real-time runs), got 4; ..."}}
    InsufficientStorage:
      description: the disk is full, so the change was not recorded and not applied
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
          example: {error: {code: insufficient_storage, message: "disk full: /var/lib/torsiond/torsiond.db: database or disk is full; the change was not recorded, so it was not applied"}}
    Unavailable:
      description: not ready, the store cannot be read, storage fails or its queue is full (the change was not applied), the engine did not take a recorded change, or the server is stopping; the daemon's 503s carry Retry-After
      content:
        application/json:
          schema: {$ref: "#/components/schemas/Error"}
          example: {error: {code: not_ready, message: "the daemon is not ready"}}

  schemas:
    Error:
      type: object
      required: [error]
      properties:
        error:
          type: object
          required: [code, message]
          properties:
            code:
              type: string
              description: stable, for programs
              example: bad_request
            message:
              type: string
              description: for people; names the parameter or field
              example: "setpoints.epsilon: must be in [0.001, 100], got 200"

    Ok:
      type: object
      required: [ok]
      properties:
        ok: {type: boolean, enum: [true]}

    Load:
      type: object
      additionalProperties: false
      properties:
        k: {type: number, minimum: 0.001, maximum: 100, x-unit: "1", description: "frequency parameter of the retarding torque, eq. (8) (1 non-resonant, 0.425 resonant)"}
        a: {type: number, minimum: 0, maximum: 10, x-unit: "1", description: "step amplitude ratio, eq. (8)"}
        kind: {type: string, enum: [square, stochastic]}
        seed: {type: integer, minimum: 0, maximum: 9007199254740992, description: seed of the stochastic load}

    SetpointsPatch:
      type: object
      additionalProperties: false
      description: |
        any subset of the setpoints; the daemon checks the ranges and names the field it
        refuses. The ranges (inclusive) are those of the reference drive: the running
        daemon's, from the same table that checks a PUT, are at GET /api/v1/setpoints/schema
        (the damping ones are the plant's actuator limits c_min..c_max). x-unit: "1" is
        dimensionless.
      properties:
        damping_mode: {type: string, enum: ['off', constant, semi-active]}
        damping_Nspm: {type: number, minimum: 0, maximum: 5000, x-unit: N s/m, description: "per-actuator damping c in constant mode, N s/m (c_min..c_max)"}
        epsilon: {type: number, minimum: 0.001, maximum: 100, x-unit: "1", description: "correction coefficient of the semi-active law, eq. (9)"}
        c_base_Nspm: {type: number, minimum: 0, maximum: 5000, x-unit: N s/m, description: "constant part of the semi-active law, eq. (9), N s/m (c_min..c_max)"}
        smoothing_s: {type: number, minimum: 0, maximum: 1, x-unit: s, description: "smoothing time of the semi-active law, s"}
        load: {$ref: "#/components/schemas/Load"}
        speed_factor: {type: number, minimum: 0.01, maximum: 1000, x-unit: "1", description: "plant seconds per wall second (1 = real time)"}

    Setpoints:
      allOf:
        - {$ref: "#/components/schemas/SetpointsPatch"}
      example:
        damping_mode: semi-active
        damping_Nspm: 1125
        epsilon: 3.947
        c_base_Nspm: 1125
        smoothing_s: 0.01
        load: {k: 0.425, a: 1, kind: square, seed: 1}
        speed_factor: 1

    Scenario:
      type: object
      additionalProperties: false
      minProperties: 1
      properties:
        action: {type: string, enum: [startup]}
        load: {$ref: "#/components/schemas/Load"}

    IngestResult:
      type: object
      required: [accepted, stored, duplicates, out_of_order, late, ignored, unknown, unknown_names, unknown_more]
      properties:
        accepted: {type: integer, description: samples of our channels in the batch}
        stored: {type: integer}
        duplicates: {type: integer, description: repeats (within the batch or of stored samples) kept once}
        out_of_order: {type: integer}
        late: {type: integer, description: samples for a second already finished}
        ignored: {type: integer, description: values of ignored channels and a rig's damping_cmd_Nspm}
        unknown: {type: integer, description: "values of unknown channels, dropped"}
        unknown_names: {type: array, items: {type: string}, maxItems: 16}
        unknown_more: {type: boolean}
    Command:
      type: object
      required: [seq, t, damping_Nspm, mode, fallback, reason, sample_t, ctl_t, source]
      properties:
        seq: {type: integer, description: counts control periods from 1}
        t: {type: number, description: Unix s of the period}
        damping_Nspm: {type: number, description: "per-actuator damping command, N s/m"}
        mode: {type: string, enum: ["off", constant, semi-active]}
        fallback: {type: boolean}
        reason: {type: string, description: the controller's last bad measurement ("" if none)}
        sample_t: {type: number, nullable: true, description: Unix s of the housing sample used (null before the first)}
        ctl_t: {type: number, nullable: true, description: "the controller's time, s"}
        source: {type: string, enum: [simulation, rig]}
    Status:
      type: object
      additionalProperties: true
      description: the daemon's status; the fields below are those of torsiond's backend
      properties:
        source: {type: string, enum: [simulation, rig]}
        mode: {type: string, example: running}
        time: {type: number, description: Unix seconds of the latest frame}
        uptime_s: {type: number}
        plant_time_s: {type: number, description: s since the current start-up}
        crashed_last_run: {type: boolean}
        channels:
          type: object
          description: latest value of every channel, by name
          additionalProperties: {type: number}
        shaft_torque_1s:
          type: object
          properties:
            Mn_Nm: {type: number, description: "M_n, the rated torque the figures are per, N m"}
            input_pp_per_Mn: {type: number}
            input_rms_per_Mn: {type: number}
            output_pp_per_Mn: {type: number}
            output_rms_per_Mn: {type: number}
        envelope:
          type: object
          description: >-
            The live charts' envelope: the newest closed buckets of the 1 kHz frames
            (5 at speed 1; 5 times the speed factor, rounded up, faster, at most 20)
            (buckets of bucket_s aligned to Unix time, [t0, t0 + bucket_s)), oldest
            first, with the minimum, maximum and mean of each charted channel; null
            where a bucket had no finite value of the channel. Consecutive documents
            overlap: a client skips the t0 it has, and starts over when the newest t0
            is earlier than one it has (a restart or a clock step).
          required: [bucket_s, t0, channels]
          properties:
            bucket_s: {type: number, description: "bucket length, s (0.1)", example: 0.1}
            t0:
              type: array
              description: each bucket's start, Unix s
              maxItems: 20
              items: {type: number}
              example: [1797469622.6, 1797469622.7]
            channels:
              type: object
              description: >-
                shaft_in_torque_Nm, shaft_out_torque_Nm, motor_speed_rpm,
                tool_speed_rpm: per bucket, in the channel's unit
              additionalProperties:
                type: object
                required: [min, max, mean]
                properties:
                  min: {type: array, items: {type: number, nullable: true}}
                  max: {type: array, items: {type: number, nullable: true}}
                  mean: {type: array, items: {type: number, nullable: true}}
              example:
                shaft_in_torque_Nm: {min: [104.5, 110.1], max: [175.5, 177.8], mean: [131.0, 145.9]}
        damping:
          type: object
          properties:
            mode: {type: string}
            command_Nspm: {type: number}
            actual_Nspm: {type: number}
        controller:
          type: object
          properties:
            fallback: {type: boolean}
            reason: {type: string}
            fallbacks: {type: number}
        engine:
          type: object
          description: the real-time loop; percentiles and maxima over the last window_s seconds
          properties:
            speed_factor: {type: number}
            realtime_priority: {type: boolean}
            jitter_p50_us: {type: number}
            jitter_p99_us: {type: number}
            jitter_max_us: {type: number}
            compute_p50_us: {type: number}
            compute_max_us: {type: number}
            window_s: {type: number}
            window_overruns: {type: number}
            jitter_max_since_start_us: {type: number}
            periods: {type: number}
            overruns: {type: number}
            overruns_late: {type: number, description: overruns where the wake-up alone was a period late}
            spin_us: {type: number}
            cpu: {type: integer, nullable: true, description: the CPU the engine thread is pinned to}
            frames: {type: number}
            frames_dropped: {type: number}
            storage_held_s: {type: number, description: plant seconds held back at speed > 1 while the storage ring was 3/4 full}
            startups: {type: number, description: "start-ups swapped in since start, the first included"}
            startup_building: {type: boolean, description: a start-up is being built off the engine thread}
            last_build_ms: {type: number, description: build time of the last start-up's simulation}
            divergences: {type: number, description: simulations that diverged and were restarted}
            monitor_frames_dropped: {type: number, description: frames the monitor ring had no room for}
        storage:
          type: object
          properties:
            frames: {type: number, description: frames written (one value of every channel)}
            samples: {type: number, description: frames times the number of channels}
            commits: {type: number}
            errors: {type: number}
            lag_frames: {type: number}
            last_commit_ms: {type: number}
            file_bytes: {type: number}
            ingest:
              type: object
              description: batches of ingested samples (rig mode; docs/storage.md, "Inserting samples"); samples unless said
              properties:
                accepted: {type: number, description: "in committed batches, stored + duplicates"}
                stored: {type: number}
                duplicates: {type: number, description: "the same value again, stored once"}
                out_of_order: {type: number, description: "stored earlier than their channel's newest, into a second still in memory"}
                late: {type: number, description: stored into an older second (its row rewritten)}
                refused: {type: number, description: "in batches the store refused (409, 400)"}
                busy: {type: number, description: in batches refused because the queue was full or slow (503)}
                failed: {type: number, description: in batches storage could not record}
                batches: {type: number}
                batches_refused: {type: number}
                batches_busy: {type: number}
                batches_failed: {type: number}
                queued_batches: {type: number}
                queued_samples: {type: number}
                queued_bytes: {type: number}
                commits: {type: number, description: commits that held batches}
                last_commit_ms: {type: number, description: "the last of them, its inserts and the commit"}
                last_commit_t: {type: number, nullable: true, description: "when it ended, Unix s"}
        command:
          type: object
          description: the command of the latest period (GET /api/v1/command's fields)
          properties:
            seq: {type: integer}
            t: {type: number}
            damping_Nspm: {type: number}
            fallback: {type: boolean}
            sample_t: {type: number, nullable: true}
            ctl_t: {type: number, nullable: true}
        rig:
          type: object
          description: rig mode only (docs/rig.md, "Counters")
          additionalProperties: true
        mqtt:
          type: object
          nullable: true
          description: the MQTT client (docs/rig.md, "MQTT in the daemon"); null when no mqtt_*_topic is set
          properties:
            broker: {type: string, example: "127.0.0.1:1883"}
            state: {type: string, enum: [connecting, connected, disconnected]}
            since: {type: number, description: Unix s when the state was entered}
            down_since: {type: number, nullable: true, description: Unix s since when there has been no connection; null while connected}
            retry_in_s: {type: number, description: "disconnected: s until the next attempt; else 0"}
            subscribed: {type: boolean, description: the broker granted the ingest subscription}
            last_error: {type: string, nullable: true, example: "127.0.0.1:1883: connection lost: the broker closed the connection"}
            last_error_t: {type: number, nullable: true}
            ingest_topic: {type: string, nullable: true}
            command_topic: {type: string, nullable: true}
            status_topic: {type: string, nullable: true}
            attempts: {type: number, description: connection attempts}
            connects: {type: number, description: attempts the broker accepted}
            reconnects: {type: number, description: connects after the first}
            disconnects: {type: number, description: accepted connections lost}
            msgs_in: {type: number, description: ingest messages handed to the hub}
            msgs_refused: {type: number, description: "of those, the ones refused (parser or storage)"}
            cmds_out: {type: number, description: commands the broker acknowledged (PUBACK)}
            cmds_dropped: {type: number, description: "commands replaced before they were sent, or lost unacknowledged with their connection"}
            cmds_inflight: {type: number}
            status_out: {type: number}
            status_dropped: {type: number}
        alarms:
          type: array
          description: ids of the alarms raised now (active_unacked or active_acked)
          items: {type: string}
          example: [shaft_in_pp_high]
        alarms_unacknowledged:
          type: array
          description: ids of the alarms waiting for an acknowledgement (active_unacked or cleared_unacked)
          items: {type: string}
        fatigue:
          type: object
          nullable: true
          description: condition monitoring, compact (null when off); GET /api/v1/fatigue has the whole
          properties:
            damage_max: {type: number, nullable: true}
            damage_max_section: {type: string, nullable: true}
            damage_rate_max_per_h: {type: number, nullable: true}
            damage_rate_max_section: {type: string, nullable: true}
            mode_drift_max_pct: {type: number, nullable: true}
            mode_shift_max_pct: {type: number, nullable: true}
            since: {type: number, nullable: true, description: "fatigue_since, Unix s (null: not configured)"}
            counted_from: {type: number, nullable: true, description: "the damage is counted from this time, Unix s"}

    Alarm:
      type: object
      properties:
        id: {type: string}
        state: {type: string, enum: [normal, active_unacked, active_acked, cleared_unacked, shelved]}
        active: {type: boolean}
        unacknowledged: {type: boolean}
        severity: {type: string, enum: [warning, critical]}
        quantity: {type: string}
        unit: {type: string, enum: [Mn, rad, pct, bool, count]}
        since: {type: number, nullable: true, description: "last change of state, Unix s"}
        value: {type: number, nullable: true, description: the value that raised it last}
        value_Nm: {type: number, nullable: true, description: torques only}
        threshold: {type: number}
        threshold_Nm: {type: number, description: torques only}
        direction: {type: string, enum: [high, low]}
        current: {type: number, nullable: true}
        current_Nm: {type: number, nullable: true}
        current_t: {type: number, nullable: true}
        raised_t: {type: number, nullable: true}
        cleared_t: {type: number, nullable: true}
        acked_t: {type: number, nullable: true}
        acked_by: {type: string, nullable: true, description: the token name}
        shelved_until: {type: number, nullable: true}
        shelved_by: {type: string, nullable: true}
        raises: {type: integer}

    Alarms:
      type: object
      properties:
        time: {type: number}
        active: {type: integer}
        unacknowledged: {type: integer}
        alarms:
          type: array
          items: {$ref: "#/components/schemas/Alarm"}

    AlarmsConfig:
      type: object
      properties:
        Mn_Nm: {type: number, example: 143}
        window_s: {type: number}
        alarms:
          type: array
          items:
            type: object
            properties:
              id: {type: string}
              quantity: {type: string}
              description: {type: string}
              unit: {type: string}
              severity: {type: string, enum: [warning, critical]}
              direction: {type: string, enum: [high, low]}
              threshold: {type: number}
              deadband: {type: number}
              threshold_Mn: {type: number}
              threshold_Nm: {type: number}
              deadband_Nm: {type: number}
              on_delay_s: {type: number}
              off_delay_s: {type: number}
              latched: {type: boolean}

    Channels:
      type: object
      properties:
        channels:
          type: array
          items:
            type: object
            properties:
              name: {type: string, example: motor_speed_rpm}
              unit: {type: string, example: rpm}
              rate_hz: {type: number, example: 1000}

    Buckets:
      type: object
      description: one array element per bucket; null where a bucket is empty
      properties:
        count: {type: array, items: {type: integer}}
        min: {type: array, items: {type: number, nullable: true}}
        max: {type: array, items: {type: number, nullable: true}}
        mean: {type: array, items: {type: number, nullable: true}}
        rms: {type: array, items: {type: number, nullable: true}}

    Time:
      description: |
        Unix seconds (`1797462000`, `1.797462e9`), an RFC 3339 date-time
        (`2026-12-16T23:00:00Z`, `2026-12-17T00:00:00.5+01:00`, the `+` written `%2B`
        in a URL) or a time relative to the daemon's clock (`now`, `now-1h`,
        `now-15m`, `now-30s`, `now-2d`); within 1970..2200
      oneOf:
        - {type: number, minimum: 0, maximum: 7258118400}
        - {type: string, format: date-time}
        - {type: string, pattern: '^now([+-][0-9]+(\.[0-9]*)?[smhd])?$'}
      example: now-1h
    History:
      type: object
      properties:
        from: {type: number}
        to: {type: number}
        points: {type: integer}
        bucket_s: {type: number, description: "bucket width, (to - from) / points, s"}
        t_is: {type: string, enum: [start], description: "what a bucket's t is: its start"}
        tier: {type: string, enum: [raw, 1s, 1m]}
        units:
          type: object
          description: each channel's unit (as in /api/v1/channels; null if unknown)
          additionalProperties: {type: string, nullable: true}
          example: {shaft_in_torque_Nm: "N m", motor_speed_rpm: rpm}
        t:
          type: array
          description: bucket starts, Unix seconds
          items: {type: number}
        channels:
          type: object
          additionalProperties: {$ref: "#/components/schemas/Buckets"}

    Raw:
      type: object
      required: [channel, unit, from, to, count, t, v, next_cursor]
      properties:
        channel: {type: string}
        unit: {type: string, nullable: true, example: N m}
        from: {type: number}
        to: {type: number}
        count: {type: integer, description: samples in this page}
        t: {type: array, description: "Unix seconds, items: {type: number}"}
        v: {type: array, description: "the stored values (float32), items: {type: number}"}
        next_cursor: {type: string, nullable: true, description: null on the last page}

    Mode:
      type: object
      properties:
        frequency_hz: {type: number}
        housing_displacement: {type: number}

    Fatigue:
      type: object
      properties:
        t: {type: number, nullable: true, description: "frame time of the last evaluation, Unix s"}
        rate_window_s: {type: number}
        since: {type: number, nullable: true, description: "fatigue_since, Unix s (null: not configured)"}
        counted_from: {type: number, nullable: true, description: "the damage is counted from this time, Unix s (docs/fatigue.md)"}
        counted_from_note: {type: string, description: "why counted_from is not since (a date before the records or in the future); empty otherwise"}
        damage_rate_max_per_h: {type: number, nullable: true}
        sections:
          type: array
          items:
            type: object
            properties:
              name: {type: string}
              channel: {type: string, enum: [shaft_in_torque_Nm, shaft_out_torque_Nm]}
              material: {type: string}
              cycles: {type: number}
              damage: {type: number, description: Miner sum with the rainflow residue as half cycles}
              damage_closed: {type: number}
              damage_rate_per_h: {type: number, nullable: true}
              life_h: {type: number, nullable: true, description: "(1 - damage) / rate; null when the rate is 0 or unknown"}
              max_amplitude_Pa: {type: number, nullable: true}
    FatigueHistory:
      type: object
      properties:
        since: {type: number, nullable: true, description: "fatigue_since, Unix s (null: not configured)"}
        counted_from: {type: number, nullable: true, description: "damage is counted from this time, Unix s"}
        from: {type: number}
        to: {type: number}
        sections:
          type: array
          items:
            type: object
            properties:
              name: {type: string}
              t: {type: array, items: {type: number}, description: "the rows' frame times, Unix s (3 decimals)"}
              damage: {type: array, items: {type: number}, description: "cumulative, since counted_from, plus fatigue_initial (below it before counted_from)"}
              damage_rate_per_h:
                type: array
                items: {type: number, nullable: true}
                description: null before a run's second evaluation
    ModesHistory:
      type: object
      properties:
        channel: {type: string}
        from: {type: number}
        to: {type: number}
        modes:
          type: array
          items:
            type: object
            properties:
              mode: {type: integer, minimum: 1}
              model_hz: {type: number, description: the model's frequency this run tracks it against}
              t: {type: array, items: {type: number}}
              freq_hz:
                type: array
                items: {type: number, nullable: true}
              damping_ratio:
                type: array
                items: {type: number, nullable: true}
    Spectrum:
      type: object
      properties:
        channel: {type: string}
        unit: {type: string}
        psd_unit: {type: string, example: "(rad)^2/Hz"}
        t: {type: number}
        window_s: {type: number}
        segment: {type: integer}
        segments: {type: integer, description: "segments averaged (with window: those used)"}
        segments_full: {type: integer, description: segments of the whole configured window}
        df_hz: {type: number}
        fmax_hz: {type: number}
        f: {type: array, items: {type: number}}
        psd: {type: array, items: {type: number}}
        model_modes:
          type: array
          items:
            type: object
            properties:
              freq_hz: {type: number}
              damping_ratio: {type: number}
              housing: {type: number}
              electrical: {type: number}
              converged: {type: boolean, description: "false: a non-resonant mode (damping ratio >= 1/sqrt 2) that the modal basis has not converged to 1e-4 (docs/model.md section 3)"}
        baseline:
          type: object
          properties:
            learning: {type: boolean, description: being learned (or waiting for a full window)}
            t: {type: number, nullable: true, description: Unix s it was fixed}
        tracked:
          type: array
          items:
            type: object
            properties:
              mode: {type: integer}
              model_hz: {type: number}
              model_damping_ratio: {type: number}
              found: {type: boolean}
              freq_hz: {type: number, nullable: true}
              damping_ratio: {type: number, nullable: true}
              peak_hz: {type: number, nullable: true}
              drift_pct: {type: number, nullable: true}
              baseline_hz: {type: number, nullable: true}
              shift_pct: {type: number, nullable: true}
              why: {type: string}
    Eigen:
      type: object
      properties:
        model: {type: string, example: hybrid}
        plant: {type: string}
        reduced_inertia_kgm2: {type: number}
        rigid: {type: array, items: {$ref: "#/components/schemas/Mode"}}
        elastic: {type: array, items: {$ref: "#/components/schemas/Mode"}}
