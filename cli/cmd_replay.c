/* torsion replay: a fake rig. Streams a recorded run (a CSV as torsion
 * simulate writes it) to torsiond's ingest (HTTP, UDP or MQTT) or to
 * InfluxDB 1.x, in batches, paced at the data's own rate times --speed or as
 * fast as the server takes it, its time stamps shifted to now, and reports
 * what the server acknowledged. Usage and the report: docs/rig.md. */
#include <errno.h>
#include <inttypes.h>
#include <limits.h>
#include <math.h>
#include <signal.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include <cjson/cJSON.h>

#include "args.h"
#include "cmds.h"
#include "common/buf.h"
#include "common/err.h"
#include "common/frame.h"
#include "ingest/ingest.h"
#include "replay.h"

static const char *replay_help =
    "usage: torsion replay FILE.csv (--to URL | --udp HOST:PORT | --mqtt HOST:PORT --topic T)\n"
    "                      [--format lp|csv|json|json-list] [--precision ns|us|ms|s]\n"
    "                      [--measurement M] [--channels A,B,...] [--map OURS=RIG,...]\n"
    "                      [--speed X | --no-pace] [--batch N] [--per-datagram N]\n"
    "                      [--duration S] [--rows N] [--loop] [--pause-at T --pause-for S]\n"
    "                      [--t0 UNIX] [--token-file F [--token-name NAME]]\n"
    "                      [--retries N] [--retry-max S] [--timeout S] [--keep-going] [--json]\n"
    "  Sends the rows of FILE (header t,<channel>,...; t in s) with their time stamps\n"
    "  shifted so that the first row is now (to the ms; --t0 pins it), in batches.\n"
    "  --to URL         HTTP/1.1 POSTs with keep-alive to URL as given (http:// only), e.g.\n"
    "                   http://127.0.0.1:8080/api/v1/ingest or .../write?db=bench (InfluxDB)\n"
    "  --udp HOST:PORT  line protocol datagrams, --per-datagram N lines (1); not acknowledged\n"
    "  --mqtt HOST:PORT --topic T   a QoS 1 message per batch (lp or json); PUBACK acknowledges\n"
    "  --format         lp (line protocol, default), csv, json (columnar), json-list\n"
    "  --precision      line protocol time stamps (default ns; or what the URL's precision= says)\n"
    "  --measurement M  line protocol measurement[,tags] (default torsion)\n"
    "  --channels       columns to send (default: those named as torsiond's channels)\n"
    "  --map OURS=RIG   send column OURS under the name RIG (to test a channel map)\n"
    "  --speed X        pace at X times the data's rate (default 1); --no-pace: at once\n"
    "  --batch N        rows a batch (HTTP: 100 paced, 10000 not; MQTT 100/1000; UDP "
    "--per-datagram)\n"
    "  --duration S, --rows N  send at most S s of data / N rows; --loop: start over at the end\n"
    "                   (each pass stamped one run later)\n"
    "  --pause-at T --pause-for S  stop sending for S s after T s of data; the time stamps\n"
    "                   then run on S s later, as if the rig's link was down\n"
    "  --token-file F   lines NAME TOKEN rw|ro|ingest: the first rw or ingest token, or NAME's\n"
    "  --retries N      times a 503 is retried after its Retry-After (10); --retry-max S: in all "
    "(60)\n"
    "  --timeout S      bound on each request's answer and on the final PUBACKs (10)\n"
    "  --keep-going     go on after a 4xx refusal (default: stop at the first)\n"
    "  --json           the report as JSON on stdout (it is always printed on stderr)\n"
    "Exit 0 when everything sent was acknowledged, 1 on a refusal or failure, 2 on bad usage.\n";

typedef enum { TX_HTTP, TX_UDP, TX_MQTT } tx_kind_t;

static const char *const tx_names[] = {"http", "udp", "mqtt"};
static const char *const format_names[] = {"lp", "csv", "json", "json-list"};

#define N_COUNTS 16

typedef struct {
    const char *file;
    tx_kind_t kind;
    const char *dest;        /* the URL or HOST:PORT as given */
    rp_url_t url;            /* HTTP */
    char host[256], port[8]; /* UDP, MQTT */
    const char *topic;
    rp_format_t format;
    int64_t unit_ns;
    const char *measurement;
    double speed; /* 0: no pacing */
    size_t batch, per_datagram;
    double duration_s;             /* < 0: no limit */
    unsigned long long rows_limit; /* 0: no limit */
    bool loop;
    double pause_at_s, pause_for_s; /* pause_at_s < 0: no pause */
    bool have_t0;
    int64_t t0_ns;
    long retries;
    double retry_max_s, timeout_s;
    bool keep_going, json;
    char *auth; /* "Bearer TOKEN" or NULL */
} cfg_t;

typedef struct {
    unsigned long long rows, samples, batches, bytes, datagrams; /* sent */
    unsigned long long acked_batches, acked_samples;
    unsigned long long refused_batches, refused_samples;
    unsigned long long failed_batches, failed_samples; /* sent, no answer */
    unsigned long long retried;
    double retry_wait_s;
    int first_status;
    char first_error[512];
    char failure[512]; /* what stopped the replay early ("" if nothing) */
    const char *stopped;
    int n_counts;
    char count_name[N_COUNTS][64];
    double count[N_COUNTS];
    double elapsed_s;
    int64_t offset_ns, period_ns, pause_shift_ns;
    unsigned long long pause_row; /* the first row sent after the pause */
    bool paused;
    unsigned long passes;
    unsigned long connections;
} report_t;

static volatile int interrupted;

static void on_signal(int sig)
{
    (void)sig;
    interrupted = 1;
}

static double mono(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---- options ---- */

static int bad(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static int bad(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fputs("torsion replay: ", stderr);
    vfprintf(stderr, fmt, ap);
    fputc('\n', stderr);
    va_end(ap);
    return 2;
}

/* --NAME as a number in [lo, hi]; absent leaves *out. */
static int number(const arg_opt_t *opts, const char *name, double lo, double hi, double *out)
{
    const char *v = args_get(opts, name);
    if (!v)
        return 0;
    if (args_double("replay", name, v, out))
        return 2;
    if (*out < lo || *out > hi)
        return bad("--%s: must be in [%g, %g], got %s", name, lo, hi, v);
    return 0;
}

/* --NAME as a whole number in [lo, hi]; absent leaves *out. */
static int whole(const arg_opt_t *opts, const char *name, unsigned long long lo,
                 unsigned long long hi, unsigned long long *out)
{
    const char *v = args_get(opts, name);
    if (!v)
        return 0;
    char *end;
    errno = 0;
    unsigned long long x = strtoull(v, &end, 10);
    if (!*v || *end || v[0] == '-' || v[0] == '+' || v[0] == ' ' || errno || x < lo || x > hi)
        return bad("--%s: expected a whole number in [%llu, %llu], got '%s'", name, lo, hi, v);
    *out = x;
    return 0;
}

/* The token of a torsiond token file: "NAME TOKEN ROLE" lines, the first with
 * role rw or ingest, or the one named. Returns 0 with *auth = "Bearer TOKEN". */
static int load_token(const char *path, const char *name, char **auth)
{
    FILE *f = fopen(path, "r");
    if (!f)
        return bad("--token-file: %s: %s", path, strerror(errno));
    char line[1024];
    int lineno = 0, rc = 2;
    bool found = false;
    while (!found && fgets(line, sizeof line, f)) {
        lineno++;
        char *p = line;
        while (*p == ' ' || *p == '\t')
            p++;
        if (*p == '#' || *p == '\n' || *p == '\r' || !*p)
            continue;
        char n[64], tok[300], role[16], extra[2];
        int k = sscanf(p, "%63s %299s %15s %1s", n, tok, role, extra);
        if (k != 3) {
            bad("--token-file: %s: line %d: expected NAME TOKEN rw|ro|ingest", path, lineno);
            goto out_close;
        }
        if (name ? strcmp(n, name) == 0 : strcmp(role, "rw") == 0 || strcmp(role, "ingest") == 0) {
            size_t tl = strlen(tok);
            *auth = malloc(tl + 8);
            if (!*auth) {
                bad("out of memory");
                goto out_close;
            }
            snprintf(*auth, tl + 8, "Bearer %s", tok);
            found = true;
        }
    }
    if (!found) {
        if (name)
            bad("--token-name: no token named '%s' in %s", name, path);
        else
            bad("--token-file: %s: no rw or ingest token (lines NAME TOKEN rw|ro|ingest)", path);
        goto out_close;
    }
    rc = 0;
out_close:
    fclose(f);
    return rc;
}

/* The precision= parameter of the URL's query, or NULL; its value in v[16]. */
static const char *url_precision(const char *target, char v[16])
{
    const char *q = strchr(target, '?');
    while (q) {
        q++;
        if (strncmp(q, "precision=", 10) == 0) {
            size_t n = strcspn(q + 10, "&");
            snprintf(v, 16, "%.*s", (int)(n < 15 ? n : 15), q + 10);
            return v;
        }
        q = strchr(q, '&');
    }
    return NULL;
}

static int64_t precision_unit(ingest_precision_t p)
{
    static const int64_t unit[] = {
        [INGEST_NS] = 1, [INGEST_US] = 1000, [INGEST_MS] = 1000000, [INGEST_S] = 1000000000};
    return unit[p];
}

static int parse_options(arg_opt_t *opts, cfg_t *c)
{
    int given = !!args_get(opts, "to") + !!args_get(opts, "udp") + !!args_get(opts, "mqtt");
    if (given != 1)
        return bad("%s: give one of --to URL, --udp HOST:PORT, --mqtt HOST:PORT",
                   given ? "more than one destination" : "no destination");
    char why[512];
    if ((c->dest = args_get(opts, "to"))) {
        c->kind = TX_HTTP;
        if (rp_url_parse(c->dest, &c->url, why, sizeof why))
            return bad("%s", why);
    } else {
        c->kind = args_get(opts, "udp") ? TX_UDP : TX_MQTT;
        c->dest = args_get(opts, c->kind == TX_UDP ? "udp" : "mqtt");
        if (rp_hostport(c->dest, c->host, c->port, why, sizeof why))
            return bad("--%s: %s", tx_names[c->kind], why);
    }
    c->topic = args_get(opts, "topic");
    if (c->kind == TX_MQTT && (!c->topic || !*c->topic || strpbrk(c->topic, "+#")))
        return bad("--topic: --mqtt needs a topic to publish on (no wildcards + #)%s",
                   c->topic ? ", got one" : "");
    if (c->kind != TX_MQTT && c->topic)
        return bad("--topic: only with --mqtt");
    const char *fmt = args_get(opts, "format") ? args_get(opts, "format") : "lp";
    int fi = -1;
    for (int i = 0; i < 4; i++)
        if (strcmp(fmt, format_names[i]) == 0)
            fi = i;
    if (fi < 0)
        return bad("--format: expected lp, csv, json or json-list, got '%s'", fmt);
    c->format = (rp_format_t)fi;
    if (c->kind == TX_UDP && c->format != RP_LP)
        return bad("--format: UDP carries line protocol only, got '%s'", fmt);
    if (c->kind == TX_MQTT && c->format == RP_CSV)
        return bad("--format: MQTT carries line protocol or JSON, got 'csv'");
    /* time stamp precision: --precision, or the URL's precision= */
    const char *prec = args_get(opts, "precision");
    char uv[16];
    const char *up = c->kind == TX_HTTP ? url_precision(c->url.target, uv) : NULL;
    if (prec && c->format != RP_LP)
        return bad("--precision: only for --format lp (csv and json carry Unix s)");
    if (prec && up && strcmp(prec, up) != 0)
        return bad("--precision %s: the URL says precision=%s", prec, up);
    ingest_precision_t p = INGEST_NS;
    if ((prec || up) && ingest_precision_of(prec ? prec : up, &p, why, sizeof why))
        return bad("%s: %s", prec ? "--precision" : "--to: precision=", why);
    c->unit_ns = precision_unit(p);
    if (prec && !up && c->kind == TX_HTTP) {
        size_t n = strlen(c->url.target) + strlen(prec) + 16;
        char *t = malloc(n);
        if (!t)
            return bad("out of memory");
        snprintf(t, n, "%s%cprecision=%s", c->url.target, strchr(c->url.target, '?') ? '&' : '?',
                 prec);
        free(c->url.target);
        c->url.target = t;
    }
    c->measurement = args_get(opts, "measurement") ? args_get(opts, "measurement") : "torsion";
    if (args_get(opts, "measurement") && c->format != RP_LP)
        return bad("--measurement: only for --format lp");
    if (!*c->measurement || c->measurement[0] == ',' || strpbrk(c->measurement, " \t\r\n"))
        return bad("--measurement: expected measurement[,tag=value...] without blanks, got '%s'",
                   c->measurement);
    /* pacing */
    c->speed = 1;
    if (number(opts, "speed", 0, 1e6, &c->speed))
        return 2;
    if (args_get(opts, "no-pace")) {
        if (args_get(opts, "speed") && c->speed != 0)
            return bad("--no-pace and --speed %s contradict each other", args_get(opts, "speed"));
        c->speed = 0;
    }
    unsigned long long u = 1;
    if (whole(opts, "per-datagram", 1, 100000, &u))
        return 2;
    if (args_get(opts, "per-datagram") && c->kind != TX_UDP)
        return bad("--per-datagram: only with --udp");
    c->per_datagram = (size_t)u;
    u = c->kind == TX_HTTP   ? (c->speed > 0 ? 100 : 10000)
        : c->kind == TX_MQTT ? (c->speed > 0 ? 100 : 1000)
                             : (c->speed > 0 ? c->per_datagram : 1000);
    if (whole(opts, "batch", 1, 10000000, &u))
        return 2;
    c->batch = (size_t)u;
    c->duration_s = -1;
    if (number(opts, "duration", 1e-9, 1e9, &c->duration_s))
        return 2;
    if (whole(opts, "rows", 1, ULLONG_MAX, &c->rows_limit))
        return 2;
    c->loop = args_get(opts, "loop") != NULL;
    c->pause_at_s = -1;
    if (!!args_get(opts, "pause-at") != !!args_get(opts, "pause-for"))
        return bad("%s: needs %s too", args_get(opts, "pause-at") ? "--pause-at" : "--pause-for",
                   args_get(opts, "pause-at") ? "--pause-for S" : "--pause-at T");
    if (number(opts, "pause-at", 0, 1e9, &c->pause_at_s) ||
        number(opts, "pause-for", 1e-3, 86400, &c->pause_for_s))
        return 2;
    if (args_get(opts, "t0")) {
        const char *v = args_get(opts, "t0");
        if (rp_parse_ns(v, strlen(v), &c->t0_ns) != 0 || c->t0_ns < 0 ||
            c->t0_ns > (int64_t)4102444800 * 1000000000)
            return bad("--t0: expected Unix s in [0, 4102444800] (before 2100), got '%s'", v);
        c->have_t0 = true;
    }
    unsigned long long r = 10;
    if (whole(opts, "retries", 0, 1000, &r))
        return 2;
    c->retries = (long)r;
    c->retry_max_s = 60;
    c->timeout_s = 10;
    if (number(opts, "retry-max", 0, 86400, &c->retry_max_s) ||
        number(opts, "timeout", 1e-3, 86400, &c->timeout_s))
        return 2;
    if (c->kind != TX_HTTP) {
        static const char *const http_only[] = {"token-file", "token-name", "retries", "retry-max",
                                                "keep-going"};
        for (size_t i = 0; i < sizeof http_only / sizeof *http_only; i++)
            if (args_get(opts, http_only[i]))
                return bad("--%s: only with --to URL (HTTP)", http_only[i]);
    }
    if (args_get(opts, "token-name") && !args_get(opts, "token-file"))
        return bad("--token-name: needs --token-file F");
    c->keep_going = args_get(opts, "keep-going") != NULL;
    c->json = args_get(opts, "json") != NULL;
    return 0;
}

/* ---- answers ---- */

/* Adds the numbers of a 2xx answer's JSON body (top level and one level down,
 * "a.b") to the report's server counts. */
static void add_counts(report_t *rep, const buf_t *body)
{
    if (body->len == 0)
        return;
    cJSON *j = cJSON_ParseWithLength(buf_str(body), body->len);
    if (!j)
        return;
    for (cJSON *a = cJSON_IsObject(j) ? j->child : NULL; a; a = a->next) {
        cJSON *items = cJSON_IsObject(a) ? a->child : a;
        for (cJSON *b = items; b; b = items == a ? NULL : b->next) {
            if (!cJSON_IsNumber(b) || !a->string)
                continue;
            char name[64];
            snprintf(name, sizeof name, "%s%s%s", a->string, b == a ? "" : ".",
                     b == a      ? ""
                     : b->string ? b->string
                                 : "");
            int k = 0;
            while (k < rep->n_counts && strcmp(rep->count_name[k], name) != 0)
                k++;
            if (k == rep->n_counts) {
                if (k == N_COUNTS)
                    continue;
                snprintf(rep->count_name[k], sizeof rep->count_name[k], "%s", name);
                rep->count[k] = 0;
                rep->n_counts++;
            }
            rep->count[k] += b->valuedouble;
        }
    }
    cJSON_Delete(j);
}

/* "HTTP 400 bad_request: <message>" from torsiond's {"error":{"code","message"}},
 * InfluxDB's {"error":"..."} or the body's first line. */
static void describe(int status, const buf_t *body, char *out, size_t n)
{
    cJSON *j = body->len ? cJSON_ParseWithLength(buf_str(body), body->len) : NULL;
    cJSON *e = cJSON_GetObjectItemCaseSensitive(j, "error");
    cJSON *code = cJSON_GetObjectItemCaseSensitive(e, "code");
    cJSON *msg = cJSON_GetObjectItemCaseSensitive(e, "message");
    if (cJSON_IsString(msg))
        snprintf(out, n, "HTTP %d %s: %s", status, cJSON_IsString(code) ? code->valuestring : "",
                 msg->valuestring);
    else if (cJSON_IsString(e))
        snprintf(out, n, "HTTP %d: %s", status, e->valuestring);
    else {
        const char *s = buf_str(body);
        size_t l = strcspn(s, "\r\n");
        snprintf(out, n, "HTTP %d%s%.*s", status, l ? ": " : "", (int)(l > 300 ? 300 : l), s);
    }
    cJSON_Delete(j);
    for (char *p = out; *p; p++) /* one line */
        if ((unsigned char)*p < 0x20)
            *p = ' ';
}

/* Sleeps s seconds (servicing the MQTT connection); false when interrupted. */
static bool nap(rp_mqtt_t *mq, double s, report_t *rep)
{
    if (mq) {
        char why[512];
        if (rp_mqtt_idle(mq, s, &interrupted, why, sizeof why)) {
            snprintf(rep->failure, sizeof rep->failure, "%s", why);
            return false;
        }
        return !interrupted;
    }
    double until = mono() + s;
    for (double left; !interrupted && (left = until - mono()) > 0;) {
        struct timespec ts = {(time_t)left, (long)((left - floor(left)) * 1e9)};
        nanosleep(&ts, NULL);
    }
    return !interrupted;
}

/* ---- sending ---- */

typedef struct {
    const cfg_t *c;
    const rp_table_t *tab;
    rp_fmt_t fmt;
    rp_http_t *http;
    rp_udp_t *udp;
    rp_mqtt_t *mqtt;
    buf_t body;
    rp_http_resp_t resp;
    report_t *rep;
    bool stop;
} run_t;

static void first_refusal(report_t *rep, int status, const char *msg)
{
    if (rep->first_error[0])
        return;
    rep->first_status = status;
    snprintf(rep->first_error, sizeof rep->first_error, "%s", msg);
}

static void send_http(run_t *r, size_t samples)
{
    report_t *rep = r->rep;
    char why[512];
    for (long attempt = 0;; attempt++) {
        int rc = rp_http_post(r->http, rp_content_type(r->c->format), r->c->auth, r->body.p,
                              r->body.len, &r->resp, why, sizeof why);
        if (rc) {
            rep->failed_batches++;
            rep->failed_samples += samples;
            snprintf(rep->failure, sizeof rep->failure, "%s", why);
            r->stop = true;
            return;
        }
        int st = r->resp.status;
        if (st >= 200 && st < 300) {
            rep->acked_batches++;
            rep->acked_samples += samples;
            add_counts(rep, &r->resp.body);
            return;
        }
        double left = r->c->retry_max_s - rep->retry_wait_s;
        if (st == 503 && attempt < r->c->retries && left > 0) {
            double w = r->resp.retry_after_s >= 0 ? r->resp.retry_after_s
                                                  : fmin(0.5 * pow(2, (double)attempt), 5.0);
            w = fmin(w, left);
            rep->retried++;
            rep->retry_wait_s += w;
            if (!nap(NULL, w, rep))
                break; /* interrupted: the batch counts as refused */
            continue;
        }
        char msg[512];
        describe(st, &r->resp.body, msg, sizeof msg);
        if (st == 503) {
            char m2[600];
            snprintf(m2, sizeof m2, "%s (after %ld retries, %.1f s waited in all)", msg, attempt,
                     rep->retry_wait_s);
            snprintf(msg, sizeof msg, "%.511s", m2);
        }
        rep->refused_batches++;
        rep->refused_samples += samples;
        first_refusal(rep, st, msg);
        if (!r->c->keep_going && ((st >= 400 && st < 500) || st == 503))
            r->stop = true;
        return;
    }
    /* interrupted during a 503 wait */
    rep->refused_batches++;
    rep->refused_samples += samples;
    first_refusal(rep, 503, "HTTP 503: interrupted while waiting to retry");
}

/* Rows [from, to) as datagrams of per_datagram lines, halved until each fits. */
static void send_udp(run_t *r, size_t from, size_t to, int64_t off)
{
    report_t *rep = r->rep;
    char why[512];
    for (size_t i = from; i < to && !r->stop;) {
        size_t k = to - i < r->c->per_datagram ? to - i : r->c->per_datagram;
        for (;;) {
            buf_reset(&r->body);
            size_t s = rp_format(&r->fmt, r->tab, i, i + k, off, &r->body);
            if (buf_error(&r->body)) {
                snprintf(rep->failure, sizeof rep->failure, "out of memory");
                r->stop = true;
                return;
            }
            if (r->body.len > RP_UDP_MAX && k > 1) {
                k /= 2;
                continue;
            }
            if (r->body.len > RP_UDP_MAX) {
                snprintf(rep->failure, sizeof rep->failure,
                         "udp: row %zu's line is %zu bytes, over a datagram's %d", i, r->body.len,
                         RP_UDP_MAX);
                r->stop = true;
                return;
            }
            if (s > 0) {
                if (rp_udp_send(r->udp, r->body.p, r->body.len, why, sizeof why)) {
                    snprintf(rep->failure, sizeof rep->failure, "%s", why);
                    rep->failed_samples += s;
                    r->stop = true;
                    return;
                }
                rep->datagrams++;
                rep->bytes += r->body.len;
                rep->acked_samples += s; /* UDP: sent is all there is */
            }
            rep->rows += k;
            break;
        }
        i += k;
    }
}

/* Sends rows [from, to) of the table with time offset off as one batch. */
static void send_batch(run_t *r, size_t from, size_t to, int64_t off)
{
    report_t *rep = r->rep;
    char why[512];
    if (r->c->kind == TX_UDP) {
        unsigned long long before = rep->acked_samples;
        send_udp(r, from, to, off);
        rep->batches++;
        rep->samples += rep->acked_samples - before;
        return;
    }
    buf_reset(&r->body);
    size_t s = rp_format(&r->fmt, r->tab, from, to, off, &r->body);
    if (buf_error(&r->body)) {
        snprintf(rep->failure, sizeof rep->failure, "a batch of %zu rows: %s", to - from,
                 td_strerror(buf_error(&r->body)));
        r->stop = true;
        return;
    }
    rep->rows += to - from;
    if (s == 0)
        return; /* rows without a sample: nothing to send */
    rep->batches++;
    rep->samples += s;
    rep->bytes += r->body.len;
    if (r->c->kind == TX_HTTP) {
        send_http(r, s);
        return;
    }
    if (rp_mqtt_publish(r->mqtt, r->body.p, r->body.len, s, why, sizeof why)) {
        snprintf(rep->failure, sizeof rep->failure, "%s", why);
        r->stop = true;
    }
}

/* ns of data before row i of pass `pass` (the data's clock, from 0). */
static int64_t data_ns(const rp_table_t *tab, unsigned long pass, int64_t period, size_t i)
{
    return (int64_t)pass * period + tab->t_ns[i] - tab->t_ns[0];
}

/* The replay proper: passes over the table, batches cut at the batch size,
 * the end of a pass, the limits and the pause; each sent when the data's
 * clock (its t times 1/speed) reaches its last row. */
static void replay(run_t *r, int64_t offset0)
{
    const cfg_t *c = r->c;
    const rp_table_t *tab = r->tab;
    report_t *rep = r->rep;
    size_t n = tab->n_rows;
    int64_t span = tab->t_ns[n - 1] - tab->t_ns[0];
    int64_t period = n > 1 ? span + (span + (int64_t)(n - 1) / 2) / (int64_t)(n - 1) : 0;
    rep->period_ns = period;
    rep->offset_ns = offset0;
    int64_t dur_ns = c->duration_s >= 0 ? llround(c->duration_s * 1e9) : INT64_MAX;
    int64_t pause_ns = c->pause_at_s >= 0 ? llround(c->pause_at_s * 1e9) : INT64_MAX;
    bool pause_due = c->pause_at_s >= 0;
    int64_t shift = 0;
    double paused = 0, start = mono();
    unsigned long long g = 0; /* rows handled, over every pass */
    size_t i = 0;
    unsigned long pass = 0;
    rep->stopped = "end of data";
    while (!r->stop) {
        if (interrupted) {
            rep->stopped = "signal";
            break;
        }
        if (i == n) {
            if (!c->loop)
                break;
            pass++;
            i = 0;
        }
        if (c->rows_limit && g >= c->rows_limit) {
            rep->stopped = "--rows";
            break;
        }
        if (data_ns(tab, pass, period, i) >= dur_ns) {
            rep->stopped = "--duration";
            break;
        }
        if (pause_due && data_ns(tab, pass, period, i) >= pause_ns) {
            pause_due = false;
            if (!nap(r->mqtt, c->pause_for_s, rep)) {
                rep->stopped = rep->failure[0] ? "error" : "signal";
                break;
            }
            paused += c->pause_for_s;
            shift += llround(c->pause_for_s * 1e9);
            rep->paused = true;
            rep->pause_row = g;
            rep->pause_shift_ns = shift;
        }
        size_t j = i + 1;
        while (j < n && j - i < c->batch && !(c->rows_limit && g + (j - i) >= c->rows_limit) &&
               data_ns(tab, pass, period, j) < dur_ns &&
               !(pause_due && data_ns(tab, pass, period, j) >= pause_ns))
            j++;
        if (c->speed > 0) {
            double at =
                start + paused + (double)data_ns(tab, pass, period, j - 1) * 1e-9 / c->speed;
            double now = mono();
            if (at > now && !nap(r->mqtt, at - now, rep)) {
                rep->stopped = rep->failure[0] ? "error" : "signal";
                break;
            }
        }
        send_batch(r, i, j, offset0 + (int64_t)pass * period + shift);
        g += j - i;
        i = j;
    }
    rep->passes = pass + 1;
    if (r->stop)
        rep->stopped = "error";
    if (r->mqtt && !rep->failure[0]) {
        char why[512];
        if (rp_mqtt_drain(r->mqtt, c->timeout_s, why, sizeof why))
            snprintf(rep->failure, sizeof rep->failure, "%s", why);
    }
    if (r->mqtt)
        rep->acked_batches = rp_mqtt_acked(r->mqtt, &rep->acked_samples);
    if (c->kind == TX_UDP)
        rep->acked_batches = rep->datagrams;
    rep->elapsed_s = mono() - start;
}

/* ---- the report ---- */

static void print_report(const cfg_t *c, const rp_table_t *tab, const report_t *rep)
{
    char off[32];
    rp_ns_text(rep->offset_ns, off);
    fprintf(stderr, "torsion replay: %s: %zu rows, %zu samples of %d channels (", c->file,
            tab->n_rows, tab->samples, tab->n_cols);
    for (int k = 0; k < tab->n_cols; k++)
        fprintf(stderr, "%s%s", k ? ", " : "", tab->names[k]);
    fprintf(stderr, ")\n");
    fprintf(stderr, "torsion replay: time offset %s%s s (%" PRId64 " ns: sent t = CSV t + offset)",
            rep->offset_ns >= 0 ? "+" : "", off, rep->offset_ns);
    if (rep->passes > 1) {
        rp_ns_text(rep->period_ns, off);
        fprintf(stderr, "; %lu passes (--loop), each +%s s on the one before", rep->passes, off);
    }
    if (rep->paused) {
        rp_ns_text(rep->pause_shift_ns, off);
        fprintf(stderr, "; from row %llu on (after the pause) +%s s more", rep->pause_row, off);
    }
    fputc('\n', stderr);
    const char *unit = c->kind == TX_UDP    ? "datagrams"
                       : c->kind == TX_MQTT ? "messages"
                                            : "batches";
    fprintf(stderr,
            "torsion replay: sent %llu rows, %llu samples in %llu %s (%llu bytes, %s) to %s\n",
            rep->rows, rep->samples, c->kind == TX_UDP ? rep->datagrams : rep->batches, unit,
            rep->bytes, format_names[c->format], c->dest);
    if (c->kind == TX_UDP)
        fprintf(stderr, "torsion replay: UDP has no acknowledgement: counted as sent\n");
    else {
        fprintf(stderr, "torsion replay: acknowledged %llu %s, %llu samples (%s",
                rep->acked_batches, unit, rep->acked_samples,
                c->kind == TX_HTTP ? "2xx" : "PUBACK");
        for (int k = 0; k < rep->n_counts; k++)
            fprintf(stderr, "%s %s %.17g", k ? "," : "; the server's counts:", rep->count_name[k],
                    rep->count[k]);
        fputc(')', stderr);
        if (c->kind == TX_HTTP)
            fprintf(stderr,
                    "; refused %llu batches, %llu samples; retried %llu (503, %.1f s waited)",
                    rep->refused_batches, rep->refused_samples, rep->retried, rep->retry_wait_s);
        if (rep->failed_batches)
            fprintf(stderr, "; unanswered %llu batches, %llu samples", rep->failed_batches,
                    rep->failed_samples);
        if (c->kind == TX_MQTT && rep->acked_batches < rep->batches)
            fprintf(stderr, "; %llu messages without PUBACK", rep->batches - rep->acked_batches);
        fputc('\n', stderr);
    }
    double rate = rep->elapsed_s > 0 ? (double)rep->acked_samples / rep->elapsed_s : 0;
    fprintf(stderr, "torsion replay: %.3f s, %.0f samples/s %s; stopped at %s\n", rep->elapsed_s,
            rate, c->kind == TX_UDP ? "sent" : "acknowledged", rep->stopped);
    if (rep->first_error[0])
        fprintf(stderr, "torsion replay: first refusal: %s\n", rep->first_error);
    if (rep->failure[0])
        fprintf(stderr, "torsion replay: %s\n", rep->failure);
}

static void json_report(const cfg_t *c, const rp_table_t *tab, const report_t *rep)
{
    buf_t b = BUF_INIT;
    buf_puts(&b, "{\"file\":");
    buf_json_str(&b, c->file);
    buf_puts(&b, ",\"transport\":");
    buf_json_str(&b, tx_names[c->kind]);
    buf_puts(&b, ",\"to\":");
    buf_json_str(&b, c->dest);
    buf_puts(&b, ",\"format\":");
    buf_json_str(&b, format_names[c->format]);
    buf_puts(&b, ",\"channels\":[");
    for (int k = 0; k < tab->n_cols; k++) {
        if (k)
            buf_putc(&b, ',');
        buf_json_str(&b, tab->names[k]);
    }
    buf_printf(&b, "],\"read\":{\"rows\":%zu,\"samples\":%zu}", tab->n_rows, tab->samples);
    buf_printf(&b, ",\"sent\":{\"rows\":%llu,\"samples\":%llu,\"batches\":%llu,\"bytes\":%llu",
               rep->rows, rep->samples, rep->batches, rep->bytes);
    if (c->kind == TX_UDP)
        buf_printf(&b, ",\"datagrams\":%llu", rep->datagrams);
    buf_printf(&b, "},\"acknowledged\":{\"%s\":%llu,\"samples\":%llu,\"server\":{",
               c->kind == TX_MQTT  ? "messages"
               : c->kind == TX_UDP ? "datagrams"
                                   : "batches",
               rep->acked_batches, rep->acked_samples);
    for (int k = 0; k < rep->n_counts; k++) {
        if (k)
            buf_putc(&b, ',');
        buf_json_str(&b, rep->count_name[k]);
        buf_putc(&b, ':');
        buf_json_num(&b, rep->count[k], 17);
    }
    buf_printf(
        &b,
        "}},\"refused\":{\"batches\":%llu,\"samples\":%llu,\"first_status\":%d,\"first_error\":",
        rep->refused_batches, rep->refused_samples, rep->first_status);
    if (rep->first_error[0])
        buf_json_str(&b, rep->first_error);
    else
        buf_puts(&b, "null");
    buf_printf(&b, "},\"unanswered\":{\"batches\":%llu,\"samples\":%llu}", rep->failed_batches,
               rep->failed_samples);
    buf_printf(&b, ",\"retried\":%llu,\"retry_wait_s\":", rep->retried);
    buf_json_num(&b, rep->retry_wait_s, 6);
    buf_puts(&b, ",\"elapsed_s\":");
    buf_json_num(&b, rep->elapsed_s, 6);
    buf_puts(&b, ",\"samples_per_s\":");
    buf_json_num(&b, rep->elapsed_s > 0 ? (double)rep->acked_samples / rep->elapsed_s : 0, 6);
    buf_printf(&b, ",\"offset_ns\":%" PRId64 ",\"offset_s\":", rep->offset_ns);
    buf_json_num(&b, (double)rep->offset_ns * 1e-9, 17);
    buf_printf(&b, ",\"loop_period_ns\":%" PRId64 ",\"passes\":%lu", rep->period_ns, rep->passes);
    if (rep->paused)
        buf_printf(&b, ",\"pause\":{\"row\":%llu,\"shift_ns\":%" PRId64 "}", rep->pause_row,
                   rep->pause_shift_ns);
    else
        buf_puts(&b, ",\"pause\":null");
    if (c->kind == TX_HTTP)
        buf_printf(&b, ",\"connections\":%lu", rep->connections);
    buf_puts(&b, ",\"stopped\":");
    buf_json_str(&b, rep->stopped);
    buf_puts(&b, ",\"failure\":");
    if (rep->failure[0])
        buf_json_str(&b, rep->failure);
    else
        buf_puts(&b, "null");
    buf_puts(&b, "}\n");
    fputs(buf_error(&b) ? "{\"error\":\"out of memory\"}\n" : buf_str(&b), stdout);
    buf_reset(&b);
}

/* ---- the command ---- */

int cmd_replay(int argc, char **argv)
{
    arg_opt_t opts[] = {
        {"to", true, NULL},           {"udp", true, NULL},        {"mqtt", true, NULL},
        {"topic", true, NULL},        {"format", true, NULL},     {"precision", true, NULL},
        {"measurement", true, NULL},  {"channels", true, NULL},   {"map", true, NULL},
        {"speed", true, NULL},        {"no-pace", false, NULL},   {"batch", true, NULL},
        {"per-datagram", true, NULL}, {"duration", true, NULL},   {"rows", true, NULL},
        {"loop", false, NULL},        {"pause-at", true, NULL},   {"pause-for", true, NULL},
        {"t0", true, NULL},           {"token-file", true, NULL}, {"token-name", true, NULL},
        {"retries", true, NULL},      {"retry-max", true, NULL},  {"timeout", true, NULL},
        {"keep-going", false, NULL},  {"json", false, NULL},      {"help", false, NULL},
        {NULL, false, NULL}};
    /* FILE is the one argument that is not an option; it may come anywhere */
    const char *file = NULL;
    char **rest = malloc(((size_t)argc + 1) * sizeof *rest);
    if (!rest)
        return bad("out of memory");
    int nr = 0;
    for (int i = 0; i < argc; i++) {
        if (strncmp(argv[i], "--", 2) != 0 && !file) {
            bool is_value = false;
            if (i > 0 && strncmp(argv[i - 1], "--", 2) == 0 && !strchr(argv[i - 1], '='))
                for (arg_opt_t *o = opts; o->name; o++)
                    if (o->has_value && strcmp(argv[i - 1] + 2, o->name) == 0)
                        is_value = true;
            if (!is_value) {
                file = argv[i];
                continue;
            }
        }
        rest[nr++] = argv[i];
    }
    int rc = args_parse("replay", nr, rest, opts);
    free(rest);
    if (rc)
        return 2;
    if (args_get(opts, "help")) {
        fputs(replay_help, stdout);
        return 0;
    }
    cfg_t c = {0};
    report_t rep = {0};
    rp_table_t tab = {0};
    run_t run = {.c = &c, .tab = &tab, .rep = &rep, .body = BUF_INIT, .resp = {.body = BUF_INIT}};
    if (!file) {
        rc = bad("no FILE.csv given (see torsion replay --help)");
        goto out_free_cfg;
    }
    c.file = file;
    if ((rc = parse_options(opts, &c)) != 0)
        goto out_free_cfg;
    if (args_get(opts, "token-file") &&
        (rc = load_token(args_get(opts, "token-file"), args_get(opts, "token-name"), &c.auth)) != 0)
        goto out_free_cfg;
    /* the channels torsiond takes from a rig: ours but the engine's command, and
     * the housing's rate a rig may measure (docs/rig.md) */
    const char *defaults[FRAME_N_CHANNELS + 1];
    int nd = 0;
    for (int k = 0; k < FRAME_N_CHANNELS; k++)
        if (k != FRAME_CH_damping_cmd_Nspm)
            defaults[nd++] = frame_channel_names[k];
    defaults[nd++] = "housing_rate_rads";
    char why[512];
    if (rp_table_load(file, args_get(opts, "channels"), args_get(opts, "map"), defaults, nd, &tab,
                      why, sizeof why)) {
        rc = bad("%s", why);
        goto out_free_cfg;
    }
    if (c.format == RP_JSON && !tab.even) {
        char t[32];
        rp_ns_text(tab.t_ns[tab.uneven_row], t);
        rc = bad("--format json: the rows are not evenly spaced (row %zu, t = %s, is off the "
                 "grid; a single row has no rate): use --format json-list",
                 tab.uneven_row + 1, t);
        goto out_free_table;
    }
    if (tab.t_ns[tab.n_rows - 1] - tab.t_ns[0] > (int64_t)100000000 * 1000000000) {
        rc = bad("%s: the rows span more than 1e8 s (3 years): not a recorded run", file);
        goto out_free_table;
    }
    if (c.loop && tab.n_rows < 2) {
        rc = bad("--loop: needs at least 2 rows (the run's period comes from their spacing)");
        goto out_free_table;
    }
    if (c.format == RP_LP && tab.min_step_ns < c.unit_ns)
        fprintf(stderr,
                "torsion replay: warning: the time stamp unit (%" PRId64 " ns) is coarser than the "
                "rows' smallest step (%" PRId64 " ns): rows will share time stamps\n",
                c.unit_ns, tab.min_step_ns);
    if (rp_fmt_init(&run.fmt, &tab, c.format, c.measurement, c.unit_ns)) {
        rc = bad("out of memory");
        goto out_free_table;
    }
    struct sigaction sa = {.sa_handler = on_signal};
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);
    /* the offset: first row at now (whole ms) unless --t0 pins it */
    int64_t t_first = c.have_t0 ? c.t0_ns : 0;
    if (!c.have_t0) {
        struct timespec ts;
        clock_gettime(CLOCK_REALTIME, &ts);
        t_first = ((int64_t)ts.tv_sec * 1000 + ts.tv_nsec / 1000000) * 1000000;
    }
    int64_t offset0 = t_first - tab.t_ns[0];
    rc = 1;
    switch (c.kind) {
    case TX_HTTP:
        run.http = rp_http_create(&c.url, c.timeout_s, why, sizeof why);
        break;
    case TX_UDP:
        run.udp = rp_udp_open(c.host, c.port, why, sizeof why);
        break;
    case TX_MQTT:
        run.mqtt = rp_mqtt_open(c.host, atoi(c.port), c.topic, c.timeout_s, why, sizeof why);
        break;
    }
    if (!run.http && !run.udp && !run.mqtt) {
        bad("%s", why);
        goto out_free_run;
    }
    replay(&run, offset0);
    if (run.http)
        rep.connections = rp_http_connections(run.http);
    print_report(&c, &tab, &rep);
    if (c.json)
        json_report(&c, &tab, &rep);
    bool all = rep.acked_samples == rep.samples && rep.acked_batches == rep.batches &&
               !rep.failure[0] && !rep.refused_batches && !rep.failed_batches;
    if (c.kind == TX_UDP)
        all = !rep.failure[0];
    rc = all ? 0 : 1;
out_free_run:
    rp_http_destroy(run.http);
    rp_udp_close(run.udp);
    rp_mqtt_close(run.mqtt);
    rp_fmt_free(&run.fmt);
    buf_reset(&run.body);
    buf_reset(&run.resp.body);
out_free_table:
    rp_table_free(&tab);
out_free_cfg:
    rp_url_free(&c.url);
    free(c.auth);
    return rc;
}
