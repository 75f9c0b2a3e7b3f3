/* Rig measurements in: the parsers of the three ingest formats (InfluxDB
 * line protocol, CSV, JSON) that turn one batch of text into samples of our
 * channels through a channel map (ingest/chanmap.h). Pure: no I/O, no
 * threads, no globals; the transports (HTTP, UDP) hand a batch in, storage
 * and the engine take the samples out. Formats and rules: docs/rig.md.
 *
 * All or nothing: a batch is accepted whole or refused whole. On refusal
 * the parser returns a negative td_err code with a message in why that
 * names the line (1-based; line protocol and CSV) or the JSON path (as
 * common/json.h writes it) and the field, and leaves the output batch as it
 * was before the call:
 *   TD_EPARSE   syntax: a truncated line, a missing '=', a timestamp that is
 *               not an integer, a malformed number, invalid UTF-8, a NUL byte,
 *               a field or column given twice, invalid JSON
 *   TD_EINVAL   values: NaN or Inf, a value outside its limits or beyond
 *               CHANMAP_VALUE_MAX, a string or boolean for one of our channels,
 *               a timestamp too far in the future or past, a channel given twice
 *               at one time with different values, an unknown channel when
 *               strict
 *   TD_ETOOBIG  more than max_samples samples
 *   TD_ENOMEM   out of memory
 *
 * Threads: every function here is reentrant; one batch and one report
 * belong to one thread at a time; the map is only read. */
#ifndef TORSION_INGEST_H
#define TORSION_INGEST_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "ingest/chanmap.h"

/* One measured value. 24 bytes. */
typedef struct {
    double t;       /* the rig's time stamp, Unix s */
    double v;       /* value in our units (after the map's scale and offset) */
    uint32_t where; /* for messages: the line (line protocol, CSV; 1-based) or the
                     * element index (JSON) the sample came from */
    uint16_t ch;    /* index into the map's list of our channels */
    uint16_t col;   /* for messages: the field's position in its line (line
                     * protocol), its column (CSV), its key (JSON columnar) */
} ingest_sample_t;

/* A growable array of samples, owned by the caller: start it with
 * INGEST_BATCH_INIT (or zeroes), free it with ingest_batch_free. The
 * parsers append to it (growing it with realloc, so s may move) and, on
 * refusal, truncate it back to the n it had. Reusing one batch across
 * requests (ingest_batch_clear) keeps its memory. */
typedef struct {
    ingest_sample_t *s;
    size_t n;   /* samples held */
    size_t cap; /* samples allocated */
} ingest_batch_t;

#define INGEST_BATCH_INIT                                                                          \
    {                                                                                              \
        NULL, 0, 0                                                                                 \
    }

void ingest_batch_clear(ingest_batch_t *b); /* n = 0, memory kept */
void ingest_batch_free(ingest_batch_t *b);  /* frees and empties; NULL accepted */

typedef enum {
    INGEST_LP = 0,   /* InfluxDB line protocol (text/plain) */
    INGEST_CSV = 1,  /* text/csv */
    INGEST_JSON = 2, /* application/json */
} ingest_format_t;

/* Time stamps of line protocol, as InfluxDB's ?precision= says. */
typedef enum {
    INGEST_NS = 0, /* nanoseconds (InfluxDB's default) */
    INGEST_US = 1,
    INGEST_MS = 2,
    INGEST_S = 3,
} ingest_precision_t;

typedef struct {
    double now;          /* Unix s: the time line-protocol lines without a time
                          * stamp get, and the centre of the window below */
    double max_future_s; /* refuse a time stamp later than now + this, s (INFINITY: no limit) */
    double max_past_s;   /* refuse a time stamp earlier than now - this, s (INFINITY: no limit) */
    ingest_precision_t precision; /* line protocol's time stamps */
    size_t max_samples;           /* refuse a batch with more samples (TD_ETOOBIG); 0: no limit */
    bool strict;                  /* an unknown channel refuses the batch (TD_EINVAL)
                                   * instead of being dropped and reported */
    const char *measurement;      /* line protocol: read only lines of this measurement
                                   * (others are checked, then skipped and counted);
                                   * NULL or "": every line */
} ingest_opts_t;

#define INGEST_FUTURE_DEFAULT_S    60.0    /* s a rig clock may run ahead */
#define INGEST_PAST_DEFAULT_S      86400.0 /* s: one day, the store's raw retention */
#define INGEST_MAX_SAMPLES_DEFAULT 1000000

/* Fills *o with the defaults: the given now, INGEST_FUTURE_DEFAULT_S,
 * INGEST_PAST_DEFAULT_S, nanoseconds, INGEST_MAX_SAMPLES_DEFAULT, not
 * strict, every measurement. */
void ingest_opts_default(ingest_opts_t *o, double now);

#define INGEST_UNKNOWN_LIST 16 /* distinct unknown names a report lists */

/* What a parser found besides the samples; filled on success and on
 * refusal (then up to where it stopped). */
typedef struct {
    size_t lines;      /* lines read (line protocol, CSV, comments and blank lines
                        * included) or JSON elements (list) / values (columnar) */
    size_t samples;    /* samples appended to the batch */
    size_t duplicates; /* samples given again with the same time and value: kept once */
    size_t skipped;    /* line protocol: lines of another measurement */
    size_t ignored;    /* values of channels the map says to ignore */
    size_t unknown;    /* values of unknown channels, dropped */
    int n_unknown;     /* distinct unknown names listed in unknown_names (<= INGEST_UNKNOWN_LIST) */
    bool unknown_more; /* other unknown names were seen beyond the list */
    /* the names, NUL-terminated, longer ones cut to CHANMAP_NAME_MAX bytes */
    char unknown_names[INGEST_UNKNOWN_LIST][CHANMAP_NAME_MAX + 1];
    double t_min, t_max; /* Unix s of the earliest and latest sample (NaN when none) */
} ingest_report_t;

/* Parses one batch text[0..len) (need not be NUL-terminated) in format fmt
 * through map, appending its samples to *out; *rep (if not NULL) is
 * filled. Returns 0 or a negative code as above, with why (if why_len > 0;
 * "" on success). The order of the appended samples is the order of the
 * text (line protocol, CSV, JSON list) or channel by channel (JSON
 * columnar), a repeated one left out. ingest_lp, ingest_csv and ingest_json
 * are the same for one format. */
int ingest_parse(ingest_format_t fmt, const chanmap_t *map, const char *text, size_t len,
                 const ingest_opts_t *o, ingest_batch_t *out, ingest_report_t *rep, char *why,
                 size_t why_len);

/* InfluxDB 1.x line protocol, one point a line:
 *     measurement[,tag=value...] field=value[,field=value...] [timestamp]
 * Field keys are looked up in the map; measurement and tags are read and
 * checked but are not channels. Field values: floats ("120.5", "-1e-3"),
 * integers ("12i") and unsigned integers ("12u") are numbers; booleans and
 * "strings" are read but refused for a channel of ours (accepted, as any
 * value, for an unknown or ignored one). The time stamp is an integer in
 * o->precision; a line without one gets o->now (so a batch holds at most one
 * such line per channel). Blank lines and lines starting with '#' are
 * skipped; "\r\n" ends a line as "\n" does. */
int ingest_lp(const chanmap_t *map, const char *text, size_t len, const ingest_opts_t *o,
              ingest_batch_t *out, ingest_report_t *rep, char *why, size_t why_len);

/* CSV (RFC 4180): a header row "t,<name>,..." with t first, then one row a
 * time: t in Unix s (a decimal number), each other cell a number or empty
 * (no sample). Cells may be quoted ("" for a quote inside); blanks around
 * unquoted cells are dropped; every row has the header's number of cells;
 * blank lines and a leading UTF-8 byte order mark are skipped; "\r\n" ends
 * a line as "\n" does. */
int ingest_csv(const chanmap_t *map, const char *text, size_t len, const ingest_opts_t *o,
               ingest_batch_t *out, ingest_report_t *rep, char *why, size_t why_len);

/* JSON (read by json_parse_strict, common/json.h), in one of two shapes:
 *   columnar  {"t0": <Unix s>, "rate_hz": <Hz>, "channels": {"<name>": [v0, v1, ...], ...}}
 *             value i of every channel is at t0 + i / rate_hz; null = no sample
 *   list      [{"t": <Unix s>, "<name>": <value>, ...}, ...]; null = no sample
 * Values of our channels are numbers or null; an unknown or ignored
 * channel's value may be any JSON value. */
int ingest_json(const chanmap_t *map, const char *text, size_t len, const ingest_opts_t *o,
                ingest_batch_t *out, ingest_report_t *rep, char *why, size_t why_len);

/* The format of a Content-Type header value (media type case-insensitive,
 * parameters after ';' ignored but for a charset, which must be utf-8 or
 * us-ascii): text/plain -> INGEST_LP (what Telegraf and InfluxDB clients
 * send; also application/x-www-form-urlencoded, what curl --data-binary
 * sends unless told, and no Content-Type at all, as InfluxDB reads any
 * body as line protocol), text/csv -> INGEST_CSV, application/json ->
 * INGEST_JSON. 0, or TD_EMEDIA (HTTP 415) with why naming the type and the
 * ones accepted. */
int ingest_format_of(const char *content_type, ingest_format_t *fmt, char *why, size_t why_len);

/* The precision of a ?precision= value: ns (or n), us (or u), ms, s. 0, or
 * TD_EINVAL with why. */
int ingest_precision_of(const char *s, ingest_precision_t *p, char *why, size_t why_len);

/* Reads a decimal number s[0..n) (need not be NUL-terminated):
 * [+-](digits[.[digits]] | .digits)[(e|E)[+-]digits], at most 64
 * characters, correctly rounded (exact where the number is a double). 0;
 * TD_EPARSE for other text; TD_EINVAL for the words nan and inf/infinity
 * (any case, signed or not), which are numbers but not finite ones;
 * TD_ERANGE when the value is beyond the range of a double (1e999). */
int ingest_number(const char *s, size_t n, double *v);

#endif
