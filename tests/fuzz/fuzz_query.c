/* Fuzz target: query strings of the history, events and list routes (api/query.h),
 * split and percent-decoded as libmicrohttpd would hand them over. Whatever
 * the input, a refusal names a parameter, and an accepted history or raw
 * request satisfies the route's invariants. */
#include <assert.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "api/query.h"
#include "common/err.h"

static int hex(int c)
{
    return c >= '0' && c <= '9' ? c - '0' : (c | 32) >= 'a' && (c | 32) <= 'f' ? (c | 32) - 'a' + 10 : -1;
}

/* In place: '+' is a blank, %XX a byte (a bad escape stays as it is). */
static void unescape(char *s)
{
    char *w = s;
    for (char *r = s; *r; r++) {
        if (*r == '+')
            *w++ = ' ';
        else if (*r == '%' && hex(r[1]) >= 0 && hex(r[2]) >= 0) {
            *w++ = (char)(hex(r[1]) * 16 + hex(r[2]));
            r += 2;
        } else
            *w++ = *r;
    }
    *w = '\0';
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char *text = malloc(size + 1);
    memcpy(text, data, size);
    text[size] = '\0';
    query_t q;
    memset(&q, 0, sizeof q);
    q.now = 1797462000.0; /* relative times count from a fixed instant: runs repeat */
    for (char *save = NULL, *pair = strtok_r(text, "&", &save); pair;
         pair = strtok_r(NULL, "&", &save)) {
        char *eq = strchr(pair, '=');
        if (eq)
            *eq++ = '\0';
        unescape(pair);
        if (eq)
            unescape(eq);
        if (!query_add(&q, pair, eq))
            break;
    }
    char why[256] = "";
    static const char *const hkeys[] = {"channels", "from", "to", "points", "format", NULL};
    if (query_check(&q, hkeys, why, sizeof why) == 0) {
        api_history_req_t h;
        char *names = NULL;
        int rc = query_history(&q, &h, &names, why, sizeof why);
        if (rc == 0) {
            assert(h.n_channels >= 1 && h.n_channels <= 32);
            assert(h.from >= HISTORY_T_MIN && h.to <= HISTORY_T_MAX && h.from < h.to);
            assert(h.points >= 1 && h.points <= HISTORY_MAX_POINTS);
            assert((h.to - h.from) / h.points >= HISTORY_MIN_BUCKET_S * (1 - 1e-9));
            for (int i = 0; i < h.n_channels; i++)
                assert(strlen(h.channels[i]) >= 1 && strlen(h.channels[i]) <= CHANNEL_NAME_MAX);
        } else
            assert(why[0] != '\0');
        free(names);
    } else
        assert(why[0] != '\0');
    static const char *const rkeys[] = {"channel", "from", "to", "limit", "cursor", "format", NULL};
    if (query_check(&q, rkeys, why, sizeof why) == 0) {
        api_raw_req_t r;
        if (query_raw(&q, &r, why, sizeof why) == 0) {
            assert(strlen(r.channel) >= 1 && strlen(r.channel) <= CHANNEL_NAME_MAX);
            assert(r.from >= HISTORY_T_MIN && r.to <= HISTORY_T_MAX && r.from < r.to);
            assert(r.start >= r.from && r.start <= r.to);
            assert(r.limit >= 1 && r.limit <= RAW_MAX_LIMIT);
        } else
            assert(why[0] != '\0');
    }
    static const char *const ckeys[] = {"from", "to", "points", "section", NULL};
    if (query_check(&q, ckeys, why, sizeof why) == 0) {
        api_cm_history_req_t c;
        why[0] = '\0';
        if (query_cm_history(&q, "section", &c, why, sizeof why) == 0) {
            assert(c.from >= HISTORY_T_MIN && c.to <= HISTORY_T_MAX && c.from < c.to);
            assert(c.points >= 1 && c.points <= HISTORY_MAX_POINTS);
            assert(!c.name || c.name[0]);
        } else
            assert(why[0] != '\0');
    }
    static const char *const lkeys[] = {"after", "limit", NULL};
    if (query_check(&q, lkeys, why, sizeof why) == 0) {
        long after;
        int limit;
        if (query_list(&q, &after, &limit, why, sizeof why) == 0)
            assert(after >= 0 && limit >= 1 && limit <= LIST_MAX_LIMIT);
    }
    static const char *const ekeys[] = {"after", "before", "limit", "kind", "from", "to", "order",
                                        NULL};
    if (query_check(&q, ekeys, why, sizeof why) == 0) {
        api_events_req_t e;
        char *kinds = NULL;
        why[0] = '\0';
        if (query_events(&q, &e, &kinds, why, sizeof why) == 0) {
            assert(e.after >= 0 && e.before >= 0 && e.limit >= 1 && e.limit <= LIST_MAX_LIMIT);
            assert(e.from < e.to && !(e.before && e.after >= e.before - 1));
            assert(e.n_kinds >= 0 && e.n_kinds <= API_EVENT_KINDS);
            for (int i = 0; i < e.n_kinds; i++)
                assert(strlen(e.kinds[i]) >= 1 && strlen(e.kinds[i]) <= EVENT_KIND_MAX);
        } else
            assert(why[0] != '\0');
        free(kinds);
    }
    /* a single time parameter, whatever its form */
    const char *tv = query_get(&q, "t");
    if (tv) {
        double t = -1;
        why[0] = '\0';
        if (query_parse_time("t", tv, q.now, &t, why, sizeof why) == 0)
            assert(t >= HISTORY_T_MIN && t <= HISTORY_T_MAX);
        else
            assert(strncmp(why, "t: ", 3) == 0);
    }
    free(text);
    return 0;
}
