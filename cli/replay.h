/* torsion replay's parts (cli/cmd_replay.c drives them): the recorded run
 * (a CSV as torsion simulate writes it) held in memory, the batch bodies in
 * the four ingest formats, and the three transports (HTTP/1.1 with
 * keep-alive, UDP datagrams, MQTT QoS 1). All of it runs on the one thread
 * of the command; nothing here prints: failures come back as a negative
 * td_err code with a message in why. Usage and the report: docs/rig.md. */
#ifndef TORSION_CLI_REPLAY_H
#define TORSION_CLI_REPLAY_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "common/buf.h"

#define RP_MAX_COLUMNS 1024        /* cells of a CSV row */
#define RP_NAME_MAX    63          /* bytes of a channel name sent */
#define RP_FILE_MAX    0xF0000000u /* bytes of a CSV (cell offsets are 32-bit) */

/* ---- the recorded run (cli/replay_table.c) ---- */

typedef struct {
    uint32_t off; /* byte offset of the cell's text in rp_table_t.text */
    uint32_t len; /* bytes; 0: an empty cell, no sample */
} rp_cell_t;

typedef struct {
    char *text; /* the file's bytes, then cells spelt again (see below); owned */
    size_t text_len;
    int n_cols;          /* columns sent, in header order */
    char **csv_names;    /* n_cols names as the header has them; owned */
    char **names;        /* n_cols names sent (after --map); owned */
    size_t n_rows;       /* data rows */
    int64_t *t_ns;       /* n_rows: each row's t, ns, as written (not shifted); owned */
    rp_cell_t *cells;    /* n_rows * n_cols, row-major; owned */
    size_t samples;      /* non-empty cells */
    int64_t min_step_ns; /* smallest t step between consecutive rows (INT64_MAX with one row) */
    bool even;           /* rows evenly spaced (within 1 us): the JSON columnar shape fits */
    double rate_hz;      /* the rows' rate when even and n_rows > 1, else 0 */
    size_t uneven_row;   /* when !even: the first row (0-based) off the grid */
} rp_table_t;

/* Reads the CSV at path (header "t,<name>,..." with a column named t, then
 * one row a line; RFC 4180 quotes, blank lines and a UTF-8 byte order mark
 * skipped, "\r\n" ends a line) and keeps the columns to send: those named in
 * channels (a comma-separated list of header names) or, when channels is
 * NULL, every column named as one of defaults[0..n_defaults). map (NULL or
 * "ours=rig,...") renames sent columns. Every cell sent must be empty or a
 * finite number (ingest_number); one not in JSON's spelling ("+1", ".5",
 * "1.") is spelt again, %.17g, so that one text serves every format. t must
 * not decrease. 0, or a negative code with why naming the file and line, or
 * the option (TD_EINVAL "--channels: ...", TD_EIO, TD_EPARSE, TD_ENOMEM).
 * On failure *tab holds nothing to free. */
int rp_table_load(const char *path, const char *channels, const char *map,
                  const char *const *defaults, int n_defaults, rp_table_t *tab, char *why,
                  size_t why_len);

/* Reads a time in s[0..n) as whole ns: a decimal exactly (9 places; the
 * 10th rounds), another spelling ("1e3") through ingest_number. 0 or -1. */
int rp_parse_ns(const char *s, size_t n, int64_t *out);

/* Frees what rp_table_load allocated; NULL and a zeroed table accepted. */
void rp_table_free(rp_table_t *tab);

/* ---- batch bodies (cli/replay_format.c) ---- */

typedef enum {
    RP_LP = 0,        /* line protocol, text/plain */
    RP_CSV = 1,       /* text/csv */
    RP_JSON = 2,      /* application/json, columnar {"t0","rate_hz","channels"} */
    RP_JSON_LIST = 3, /* application/json, [{"t":..,name:..},...] */
} rp_format_t;

typedef struct {
    rp_format_t format;
    const char *measurement; /* line protocol: "measurement[,tag=value...]" */
    int64_t unit_ns;         /* line protocol: ns per time stamp unit (1, 1e3, 1e6, 1e9) */
    buf_t keys;              /* the per-column key texts (rp_fmt_init); owned */
    size_t *key_off;         /* n_cols + 1 offsets into keys; owned */
} rp_fmt_t;

/* Prepares the escaped keys of tab's columns for format. Returns 0 or TD_ENOMEM. */
int rp_fmt_init(rp_fmt_t *f, const rp_table_t *tab, rp_format_t format, const char *measurement,
                int64_t unit_ns);
void rp_fmt_free(rp_fmt_t *f); /* zeroed accepted */

/* Appends to out the body of rows [from, to) of tab with every time stamp
 * t_ns + offset_ns, and returns the samples it holds (rows with no sample
 * are left out; RP_JSON needs tab->even). The value texts are the CSV's. */
size_t rp_format(const rp_fmt_t *f, const rp_table_t *tab, size_t from, size_t to,
                 int64_t offset_ns, buf_t *out);

/* The Content-Type header of a format. */
const char *rp_content_type(rp_format_t format);

/* Writes Unix s given in ns as a decimal ("1734000000.001", "-0.5", "3")
 * into s[32]; returns its length. */
int rp_ns_text(int64_t ns, char *s);

/* ---- HTTP/1.1 client (cli/replay_http.c) ---- */

typedef struct {
    char host[256];      /* as written: a name, an IPv4 address or [IPv6] without brackets */
    char port[8];        /* decimal, "80" when absent */
    char authority[272]; /* host[:port] as the URL has it, for the Host header */
    char *target;        /* path and query as given ("/" when the URL has none); owned */
} rp_url_t;

/* Parses "http://HOST[:PORT][/PATH][?QUERY]". 0, or TD_EINVAL with why
 * ("only http:// URLs: ...", "bad port ..."). */
int rp_url_parse(const char *url, rp_url_t *u, char *why, size_t why_len);
void rp_url_free(rp_url_t *u);

typedef struct {
    int status;           /* the final status (after any 1xx) */
    double retry_after_s; /* Retry-After in s (delta-seconds or an HTTP date); -1 when absent */
    buf_t body;           /* the body (at most RP_HTTP_BODY_MAX bytes kept); the caller
                           * starts it with BUF_INIT and frees it */
} rp_http_resp_t;

#define RP_HTTP_BODY_MAX (1u << 20)  /* bytes of a response body kept */
#define RP_HTTP_HEAD_MAX (64u << 10) /* bytes of a response's status line and headers */

typedef struct rp_http rp_http_t;

/* A client for one server: resolves u's host (getaddrinfo) and connects on
 * the first request. timeout_s bounds each request (connect, send, answer).
 * NULL with why when the host does not resolve. u is copied. */
rp_http_t *rp_http_create(const rp_url_t *u, double timeout_s, char *why, size_t why_len);
void rp_http_destroy(rp_http_t *h); /* NULL accepted */

/* POSTs body[0..len) to the URL's target over the kept-alive connection
 * (opened or reopened as needed; a reused connection that fails before any
 * answer is reopened once and the request sent again). auth is the
 * Authorization header's value or NULL. Returns 0 when an answer was read
 * (r->status says which) or a negative code (TD_EIO: connect, send or
 * receive failed, or timed out; TD_EPARSE: not an HTTP answer) with why. */
int rp_http_post(rp_http_t *h, const char *content_type, const char *auth, const char *body,
                 size_t len, rp_http_resp_t *r, char *why, size_t why_len);

/* Connections opened so far (1 when every request went over one). */
unsigned long rp_http_connections(const rp_http_t *h);

/* ---- UDP (cli/replay_udp.c) ---- */

#define RP_UDP_MAX 65507 /* bytes of an IPv4 UDP payload */

typedef struct rp_udp rp_udp_t;

/* Splits "HOST:PORT" ("[v6]:PORT") into host[256] and port[8]. 0 or TD_EINVAL with why. */
int rp_hostport(const char *text, char *host, char *port, char *why, size_t why_len);

/* A socket connected to host:port. NULL with why. */
rp_udp_t *rp_udp_open(const char *host, const char *port, char *why, size_t why_len);
void rp_udp_close(rp_udp_t *u); /* NULL accepted */

/* Sends one datagram. 0, or TD_EIO with why (ECONNREFUSED: nobody listens). */
int rp_udp_send(rp_udp_t *u, const char *p, size_t n, char *why, size_t why_len);

/* ---- MQTT (cli/replay_mqtt.c, libmosquitto) ---- */

typedef struct rp_mqtt rp_mqtt_t;

/* Connects to the broker host:port (MQTT 3.1.1, clean session) and waits
 * for its CONNACK, at most timeout_s. NULL with why. */
rp_mqtt_t *rp_mqtt_open(const char *host, int port, const char *topic, double timeout_s, char *why,
                        size_t why_len);
/* Disconnects and frees; NULL accepted. */
void rp_mqtt_close(rp_mqtt_t *m);

/* Publishes payload at QoS 1 and does the connection's pending I/O without
 * waiting; samples is what the message holds (counted when its PUBACK
 * comes). 0, or TD_EIO with why (connection lost, refused by the library). */
int rp_mqtt_publish(rp_mqtt_t *m, const char *payload, size_t len, size_t samples, char *why,
                    size_t why_len);

/* Keeps the connection going (PUBACKs, keep-alive) for seconds s, or until
 * *stop becomes non-zero. 0, or TD_EIO with why (connection lost). */
int rp_mqtt_idle(rp_mqtt_t *m, double s, const volatile int *stop, char *why, size_t why_len);

/* Waits until every published message is acknowledged, at most timeout_s.
 * 0, or TD_EIO with why (lost connection, time out). */
int rp_mqtt_drain(rp_mqtt_t *m, double timeout_s, char *why, size_t why_len);

/* Messages and samples whose PUBACK arrived. */
unsigned long rp_mqtt_acked(const rp_mqtt_t *m, unsigned long long *samples);

#endif
