/* Bearer tokens of the HTTP API: token-file parser, constant-time lookup and
 * the Authorization header. Tokens are kept zero-padded to AUTH_TOKEN_MAX so
 * that every comparison reads the same number of bytes. */
#include "api/auth.h"

#include <errno.h>
#include <fcntl.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>
#include <sys/stat.h>
#include <unistd.h>

#include "common/err.h"

#define AUTH_LABEL_MAX 512 /* "tokens: PATH" before a line's message */

typedef struct {
    char name[AUTH_NAME_MAX + 1];
    unsigned char token[AUTH_TOKEN_MAX]; /* zero-padded */
    size_t len;
    auth_role_t role;
} auth_entry_t;

struct auth {
    auth_entry_t *e;
    int n;
};

/* Overwrites memory the compiler may not drop as a dead store. */
static void wipe(void *p, size_t n)
{
    volatile unsigned char *v = p;
    while (n--)
        *v++ = 0;
}

static bool is_blank(char c)
{
    return c == ' ' || c == '\t';
}

static bool name_char(char c)
{
    return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_' ||
           c == '.' || c == '@' || c == '-';
}

/* RFC 6750 section 2.1, b64token */
static bool token_char(char c)
{
    return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-' ||
           c == '.' || c == '_' || c == '~' || c == '+' || c == '/' || c == '=';
}

/* Splits line[0..len) into at most max blank-separated fields; returns how
 * many there are (max + 1 when there are more). */
static int split_fields(const char *line, size_t len, const char **f, size_t *flen, int max)
{
    int n = 0;
    size_t i = 0;
    while (i < len) {
        while (i < len && is_blank(line[i]))
            i++;
        if (i == len)
            break;
        size_t s = i;
        while (i < len && !is_blank(line[i]))
            i++;
        if (n == max)
            return max + 1;
        f[n] = line + s;
        flen[n] = i - s;
        n++;
    }
    return n;
}

/* Constant-time inequality of two zero-padded tokens: 0 when equal. */
static unsigned token_diff(const unsigned char *a, size_t alen, const unsigned char *b, size_t blen)
{
    unsigned d = 0;
    for (size_t i = 0; i < AUTH_TOKEN_MAX; i++)
        d |= (unsigned)(a[i] ^ b[i]);
    size_t l = alen ^ blen;
    for (size_t i = 0; i < sizeof l; i++)
        d |= (unsigned)((l >> (8 * i)) & 0xffu);
    return d;
}

static int parse_line(const char *label, const char *line, size_t len, int lineno, auth_entry_t *e,
                      char *why, size_t why_len)
{
    const char *f[3];
    size_t fl[3];
    int n = split_fields(line, len, f, fl, 3);
    if (n != 3) {
        td_why(why, why_len, "%s: line %d: expected NAME TOKEN rw|ro|ingest", label, lineno);
        return TD_EPARSE;
    }
    if (fl[0] > AUTH_NAME_MAX) {
        td_why(why, why_len, "%s: line %d: NAME longer than %d characters", label, lineno,
               AUTH_NAME_MAX);
        return TD_EPARSE;
    }
    for (size_t i = 0; i < fl[0]; i++)
        if (!name_char(f[0][i])) {
            td_why(why, why_len, "%s: line %d: NAME may hold only [A-Za-z0-9_.@-]", label, lineno);
            return TD_EPARSE;
        }
    if (fl[1] < AUTH_TOKEN_MIN || fl[1] > AUTH_TOKEN_MAX) {
        td_why(why, why_len, "%s: line %d: TOKEN must have %d to %d characters", label, lineno,
               AUTH_TOKEN_MIN, AUTH_TOKEN_MAX);
        return TD_EPARSE;
    }
    for (size_t i = 0; i < fl[1]; i++)
        if (!token_char(f[1][i])) {
            td_why(why, why_len, "%s: line %d: TOKEN may hold only [A-Za-z0-9-._~+/=]", label,
                   lineno);
            return TD_EPARSE;
        }
    if (fl[2] == 2 && memcmp(f[2], "rw", 2) == 0)
        e->role = AUTH_RW;
    else if (fl[2] == 2 && memcmp(f[2], "ro", 2) == 0)
        e->role = AUTH_RO;
    else if (fl[2] == 6 && memcmp(f[2], "ingest", 6) == 0)
        e->role = AUTH_INGEST;
    else {
        td_why(why, why_len,
               "%s: line %d: expected NAME TOKEN rw|ro|ingest (role must be rw, ro or ingest)",
               label, lineno);
        return TD_EPARSE;
    }
    memcpy(e->name, f[0], fl[0]);
    e->name[fl[0]] = '\0';
    memcpy(e->token, f[1], fl[1]);
    e->len = fl[1];
    return 0;
}

/* auth_parse with label ("tokens", or "tokens: PATH") before each message */
static auth_t *parse_text(const char *label, const char *text, size_t len, char *why,
                          size_t why_len)
{
    auth_t *a = calloc(1, sizeof *a);
    if (!a) {
        td_why(why, why_len, "tokens: out of memory");
        return NULL;
    }
    int cap = 0, lineno = 0;
    size_t pos = 0;
    while (pos < len) {
        const char *line = text + pos;
        const char *nl = memchr(line, '\n', len - pos);
        size_t ll = nl ? (size_t)(nl - line) : len - pos;
        pos += ll + (nl ? 1 : 0);
        lineno++;
        if (ll > 0 && line[ll - 1] == '\r')
            ll--;
        if (memchr(line, '\0', ll)) {
            td_why(why, why_len, "%s: line %d: NUL byte", label, lineno);
            goto out_destroy;
        }
        size_t i = 0;
        while (i < ll && is_blank(line[i]))
            i++;
        if (i == ll || line[i] == '#')
            continue;
        if (a->n == AUTH_MAX_TOKENS) {
            td_why(why, why_len, "%s: line %d: more than %d tokens", label, lineno,
                   AUTH_MAX_TOKENS);
            goto out_destroy;
        }
        if (a->n == cap) {
            int nc = cap ? 2 * cap : 8;
            auth_entry_t *ne = calloc((size_t)nc, sizeof *ne);
            if (!ne) {
                td_why(why, why_len, "tokens: out of memory");
                goto out_destroy;
            }
            if (a->e) {
                memcpy(ne, a->e, (size_t)a->n * sizeof *ne);
                wipe(a->e, (size_t)cap * sizeof *a->e);
                free(a->e);
            }
            a->e = ne;
            cap = nc;
        }
        auth_entry_t *e = &a->e[a->n];
        if (parse_line(label, line, ll, lineno, e, why, why_len) < 0)
            goto out_destroy;
        for (int k = 0; k < a->n; k++) {
            if (strcmp(a->e[k].name, e->name) == 0) {
                td_why(why, why_len, "%s: line %d: NAME '%s' used twice", label, lineno, e->name);
                goto out_destroy;
            }
            if (token_diff(a->e[k].token, a->e[k].len, e->token, e->len) == 0) {
                td_why(why, why_len, "%s: line %d: same TOKEN as '%s'", label, lineno,
                       a->e[k].name);
                goto out_destroy;
            }
        }
        a->n++;
    }
    return a;

out_destroy:
    if (a->e)
        wipe(a->e, (size_t)cap * sizeof *a->e);
    auth_destroy(a);
    return NULL;
}

auth_t *auth_parse(const char *text, size_t len, char *why, size_t why_len)
{
    return parse_text("tokens", text, len, why, why_len);
}

auth_t *auth_load(const char *path, char *why, size_t why_len)
{
    /* O_NONBLOCK: opening a FIFO must not wait for a writer; fstat refuses it */
    int fd = open(path, O_RDONLY | O_CLOEXEC | O_NOCTTY | O_NONBLOCK);
    if (fd < 0) {
        td_why(why, why_len, "tokens: %s: %s", path, strerror(errno));
        return NULL;
    }
    auth_t *a = NULL;
    char *buf = NULL;
    size_t n = 0;
    struct stat st;
    if (fstat(fd, &st) != 0) {
        td_why(why, why_len, "tokens: %s: %s", path, strerror(errno));
        goto out_close;
    }
    if (!S_ISREG(st.st_mode)) {
        td_why(why, why_len, "tokens: %s: not a regular file", path);
        goto out_close;
    }
    /* as ssh with a private key: secrets others can read are not secrets */
    if (st.st_mode & 077) {
        td_why(why, why_len,
               "tokens: %s: permissions %04o are too open (group or others may read or "
               "change it); run: chmod 600 %s",
               path, (unsigned)(st.st_mode & 07777), path);
        goto out_close;
    }
    if (st.st_uid != geteuid() && st.st_uid != 0) {
        td_why(why, why_len,
               "tokens: %s: owned by uid %u, neither this process's user (uid %u) nor root; "
               "run: chown %u %s",
               path, (unsigned)st.st_uid, (unsigned)geteuid(), (unsigned)geteuid(), path);
        goto out_close;
    }
    if (!(buf = malloc(AUTH_FILE_MAX + 1))) {
        td_why(why, why_len, "tokens: out of memory");
        goto out_close;
    }
    while (n < AUTH_FILE_MAX + 1) {
        ssize_t r = read(fd, buf + n, AUTH_FILE_MAX + 1 - n);
        if (r < 0 && errno == EINTR)
            continue;
        if (r < 0) {
            td_why(why, why_len, "tokens: %s: %s", path, strerror(errno));
            goto out_free_buf;
        }
        if (r == 0)
            break;
        n += (size_t)r;
    }
    if (n > AUTH_FILE_MAX) {
        td_why(why, why_len, "tokens: %s: larger than %d bytes", path, AUTH_FILE_MAX);
        goto out_free_buf;
    }
    char label[AUTH_LABEL_MAX];
    snprintf(label, sizeof label, "tokens: %s", path);
    a = parse_text(label, buf, n, why, why_len);
out_free_buf:
    wipe(buf, n);
    free(buf);
out_close:
    close(fd);
    return a;
}

void auth_destroy(auth_t *a)
{
    if (!a)
        return;
    if (a->e) {
        wipe(a->e, (size_t)a->n * sizeof *a->e);
        free(a->e);
    }
    free(a);
}

int auth_count(const auth_t *a)
{
    return a ? a->n : 0;
}

auth_role_t auth_lookup(const auth_t *a, const char *token, size_t len, char *name, size_t name_len)
{
    unsigned char pad[AUTH_TOKEN_MAX];
    memset(pad, 0, sizeof pad);
    /* a token longer than any stored one cannot match; compare its first
     * AUTH_TOKEN_MAX bytes anyway, with the length forcing a mismatch */
    memcpy(pad, token, len < AUTH_TOKEN_MAX ? len : AUTH_TOKEN_MAX);
    int n = a ? a->n : 0;
    size_t match = SIZE_MAX;
    for (int i = 0; i < n; i++) {
        unsigned d = token_diff(a->e[i].token, a->e[i].len, pad, len);
        size_t mask = (size_t)0 - (size_t)(d == 0);
        match = (match & ~mask) | ((size_t)i & mask);
    }
    wipe(pad, sizeof pad);
    if (match == SIZE_MAX)
        return AUTH_NONE;
    if (name && name_len > 0)
        snprintf(name, name_len, "%s", a->e[match].name);
    return a->e[match].role;
}

int auth_bearer(const char *header, const char **token, size_t *len)
{
    if (!header)
        return TD_EINVAL;
    const char *p = header;
    while (is_blank(*p))
        p++;
    if (strncasecmp(p, "Bearer", 6) != 0 || !is_blank(p[6]))
        return TD_EINVAL;
    p += 6;
    while (is_blank(*p))
        p++;
    const char *s = p;
    while (*p && !is_blank(*p))
        p++;
    size_t n = (size_t)(p - s);
    while (is_blank(*p))
        p++;
    if (n == 0 || *p != '\0')
        return TD_EINVAL;
    *token = s;
    *len = n;
    return 0;
}
