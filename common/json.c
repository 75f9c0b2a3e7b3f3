/* Strict JSON (common/json.h): one validating pass over the text that
 * follows RFC 8259's grammar byte by byte and says what is wrong and where,
 * then cJSON builds the tree, then a walk over the tree refuses duplicate
 * keys. The scanner allocates nothing; its recursion is bounded by
 * JSON_MAX_DEPTH. */
#include "common/json.h"

#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/err.h"

#define PATH_CAP  192 /* bytes of a path in a message */
#define KEY_SHOWN 48  /* bytes of one key shown in a path */
#define MSG_CAP   200
#define SMALL_OBJ 16 /* objects up to this many members are checked pairwise */

/* ---- JSON paths, written as jq does: .load.k, .list[2], ["odd key"] ---- */

typedef struct {
    char s[PATH_CAP];
    size_t len;
} jpath_t;

static void path_add(jpath_t *p, const char *s, size_t n)
{
    size_t room = sizeof p->s - 1 - p->len;
    if (n > room)
        n = room;
    memcpy(p->s + p->len, s, n);
    p->len += n;
    p->s[p->len] = '\0';
}

static bool ident_key(const char *k, size_t n)
{
    if (n == 0 || (k[0] >= '0' && k[0] <= '9'))
        return false;
    for (size_t i = 0; i < n; i++) {
        char c = k[i];
        if (!((c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') ||
              c == '_'))
            return false;
    }
    return true;
}

/* Appends one member's key (decoded, n bytes, at most KEY_SHOWN of them
 * shown); returns the length to restore afterwards. cut: the key was
 * longer than what is given. */
static size_t path_key(jpath_t *p, const char *k, size_t n, bool cut)
{
    size_t saved = p->len;
    if (n > KEY_SHOWN) {
        n = KEY_SHOWN;
        while (n > 0 && ((unsigned char)k[n] & 0xC0) == 0x80)
            n--; /* do not split a UTF-8 sequence */
        cut = true;
    }
    if (ident_key(k, n) && !cut) {
        path_add(p, ".", 1);
        path_add(p, k, n);
        return saved;
    }
    path_add(p, "[\"", 2);
    for (size_t i = 0; i < n; i++) {
        unsigned char c = (unsigned char)k[i];
        char esc[8];
        if (c == '"' || c == '\\') {
            esc[0] = '\\';
            esc[1] = (char)c;
            path_add(p, esc, 2);
        } else if (c < 0x20 || c == 0x7F) {
            snprintf(esc, sizeof esc, "\\u%04X", c);
            path_add(p, esc, 6);
        } else {
            path_add(p, (const char *)&k[i], 1);
        }
    }
    if (cut)
        path_add(p, "...", 3);
    path_add(p, "\"]", 2);
    return saved;
}

static size_t path_index(jpath_t *p, size_t i)
{
    size_t saved = p->len;
    char b[32];
    int n = snprintf(b, sizeof b, "[%zu]", i);
    path_add(p, b, (size_t)n);
    return saved;
}

static void path_pop(jpath_t *p, size_t saved)
{
    p->len = saved;
    p->s[saved] = '\0';
}

/* ---- the scanner ---- */

typedef struct {
    const unsigned char *s;
    size_t len, pos;
    int depth;
    jpath_t path;
    char *why;
    size_t why_len;
    bool failed;
} scan_t;

/* Records the first error: "<path>: byte N: <what>" (no path at the top). */
static void fail(scan_t *sc, size_t at, const char *fmt, ...) __attribute__((format(printf, 3, 4)));
static void fail(scan_t *sc, size_t at, const char *fmt, ...)
{
    if (sc->failed)
        return;
    sc->failed = true;
    char msg[MSG_CAP];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    if (sc->path.len)
        td_why(sc->why, sc->why_len, "%s: byte %zu: %s", sc->path.s, at, msg);
    else
        td_why(sc->why, sc->why_len, "byte %zu: %s", at, msg);
}

/* What is at byte `at`, for a message: 'x', byte 0xEF or end of text. */
static const char *seen(const scan_t *sc, size_t at, char out[24])
{
    if (at >= sc->len)
        return "end of text";
    unsigned char c = sc->s[at];
    if (c >= 0x20 && c < 0x7F)
        snprintf(out, 24, "'%c'", c);
    else
        snprintf(out, 24, "byte 0x%02X", c);
    return out;
}

static void skip_ws(scan_t *sc)
{
    while (sc->pos < sc->len) {
        unsigned char c = sc->s[sc->pos];
        if (c != ' ' && c != '\t' && c != '\n' && c != '\r')
            return;
        sc->pos++;
    }
}

static bool cont(unsigned char c)
{
    return (c & 0xC0) == 0x80;
}

/* Length of the UTF-8 sequence at p (n bytes left), 0 if invalid (RFC 3629:
 * no overlong forms, no surrogates, nothing above U+10FFFF). */
static size_t utf8_seq(const unsigned char *p, size_t n)
{
    unsigned c = p[0];
    if (c < 0x80)
        return 1;
    if (c >= 0xC2 && c <= 0xDF)
        return n >= 2 && cont(p[1]) ? 2 : 0;
    if (c >= 0xE0 && c <= 0xEF) {
        unsigned lo = c == 0xE0 ? 0xA0 : 0x80, hi = c == 0xED ? 0x9F : 0xBF;
        return n >= 3 && p[1] >= lo && p[1] <= hi && cont(p[2]) ? 3 : 0;
    }
    if (c >= 0xF0 && c <= 0xF4) {
        unsigned lo = c == 0xF0 ? 0x90 : 0x80, hi = c == 0xF4 ? 0x8F : 0xBF;
        return n >= 4 && p[1] >= lo && p[1] <= hi && cont(p[2]) && cont(p[3]) ? 4 : 0;
    }
    return 0;
}

static int hex4(const scan_t *sc, size_t at)
{
    if (at > sc->len || sc->len - at < 4)
        return -1;
    int v = 0;
    for (int i = 0; i < 4; i++) {
        unsigned char c = sc->s[at + (size_t)i];
        int d = c >= '0' && c <= '9'   ? c - '0'
                : c >= 'a' && c <= 'f' ? c - 'a' + 10
                : c >= 'A' && c <= 'F' ? c - 'A' + 10
                                       : -1;
        if (d < 0)
            return -1;
        v = v * 16 + d;
    }
    return v;
}

/* The decoded text of a key, kept for paths (at most KEY_SHOWN bytes). */
typedef struct {
    char s[KEY_SHOWN + 1];
    size_t len;
    bool cut;
} keybuf_t;

static void key_put(keybuf_t *k, const char *b, size_t n)
{
    if (!k || k->cut)
        return;
    if (k->len + n > KEY_SHOWN) {
        k->cut = true;
        return;
    }
    memcpy(k->s + k->len, b, n);
    k->len += n;
}

static void key_put_cp(keybuf_t *k, unsigned cp)
{
    char b[4];
    size_t n;
    if (cp < 0x80) {
        b[0] = (char)cp;
        n = 1;
    } else if (cp < 0x800) {
        b[0] = (char)(0xC0 | (cp >> 6));
        b[1] = (char)(0x80 | (cp & 0x3F));
        n = 2;
    } else if (cp < 0x10000) {
        b[0] = (char)(0xE0 | (cp >> 12));
        b[1] = (char)(0x80 | ((cp >> 6) & 0x3F));
        b[2] = (char)(0x80 | (cp & 0x3F));
        n = 3;
    } else {
        b[0] = (char)(0xF0 | (cp >> 18));
        b[1] = (char)(0x80 | ((cp >> 12) & 0x3F));
        b[2] = (char)(0x80 | ((cp >> 6) & 0x3F));
        b[3] = (char)(0x80 | (cp & 0x3F));
        n = 4;
    }
    key_put(k, b, n);
}

/* A string at sc->pos (its opening quote); key, when not NULL, receives
 * its decoded text. */
static void scan_string(scan_t *sc, keybuf_t *key)
{
    size_t open = sc->pos++;
    for (;;) {
        if (sc->pos >= sc->len) {
            fail(sc, open, "unterminated string");
            return;
        }
        unsigned char c = sc->s[sc->pos];
        if (c == '"') {
            sc->pos++;
            return;
        }
        if (c == 0) {
            fail(sc, sc->pos, "NUL byte inside a string (refused, also as \\u0000)");
            return;
        }
        if (c < 0x20) {
            fail(sc, sc->pos, "control character 0x%02X inside a string must be escaped", c);
            return;
        }
        if (c != '\\') {
            size_t n = utf8_seq(sc->s + sc->pos, sc->len - sc->pos);
            if (n == 0) {
                fail(sc, sc->pos, "invalid UTF-8 inside a string (byte 0x%02X)", c);
                return;
            }
            key_put(key, (const char *)sc->s + sc->pos, n);
            sc->pos += n;
            continue;
        }
        size_t at = sc->pos;
        if (at + 1 >= sc->len) {
            fail(sc, open, "unterminated string");
            return;
        }
        unsigned char e = sc->s[at + 1];
        static const char simple[] = "\"\\/bfnrt", decoded[] = "\"\\/\b\f\n\r\t";
        const char *hit = e ? strchr(simple, e) : NULL;
        if (hit) {
            key_put(key, &decoded[hit - simple], 1);
            sc->pos += 2;
            continue;
        }
        if (e != 'u') {
            char b[24];
            fail(sc, at, "invalid escape: backslash followed by %s", seen(sc, at + 1, b));
            return;
        }
        int cp = hex4(sc, at + 2);
        if (cp < 0) {
            fail(sc, at, "\\u must be followed by 4 hex digits");
            return;
        }
        if (cp == 0) {
            fail(sc, at, "\\u0000 (NUL) inside a string is refused");
            return;
        }
        if (cp >= 0xDC00 && cp <= 0xDFFF) {
            fail(sc, at, "lone surrogate \\u%04X (a low surrogate without a high one before it)",
                 (unsigned)cp);
            return;
        }
        if (cp >= 0xD800 && cp <= 0xDBFF) {
            int lo = at + 7 < sc->len && sc->s[at + 6] == '\\' && sc->s[at + 7] == 'u'
                         ? hex4(sc, at + 8)
                         : -1;
            if (lo < 0xDC00 || lo > 0xDFFF) {
                fail(sc, at,
                     "lone surrogate \\u%04X (a high surrogate needs a low one, \\uDC00 to "
                     "\\uDFFF, right after it)",
                     (unsigned)cp);
                return;
            }
            key_put_cp(key, 0x10000u + (((unsigned)cp - 0xD800u) << 10) + ((unsigned)lo - 0xDC00u));
            sc->pos += 12;
            continue;
        }
        key_put_cp(key, (unsigned)cp);
        sc->pos += 6;
    }
}

static bool digit(const scan_t *sc, size_t at)
{
    return at < sc->len && sc->s[at] >= '0' && sc->s[at] <= '9';
}

/* The characters that could belong to a number starting at `at`, for a
 * message (at most 24 of them). */
static void number_text(const scan_t *sc, size_t at, char out[32])
{
    size_t n = 0;
    while (at + n < sc->len && n < 24 && sc->s[at + n] && strchr("0123456789+-.eE", sc->s[at + n]))
        n++;
    snprintf(out, 32, "%.*s%s", (int)n, (const char *)sc->s + at, n == 24 ? "..." : "");
}

/* -?(0|[1-9][0-9]*)(\.[0-9]+)?([eE][+-]?[0-9]+)? (RFC 8259 section 6) */
static void scan_number(scan_t *sc)
{
    size_t start = sc->pos, p = sc->pos;
    char shown[32];
    if (sc->s[p] == '-')
        p++;
    if (!digit(sc, p)) {
        number_text(sc, start, shown);
        fail(sc, start, "number '%s': '-' must be followed by a digit", shown);
        return;
    }
    if (sc->s[p] == '0' && digit(sc, p + 1)) {
        number_text(sc, start, shown);
        fail(sc, start, "number '%s': leading zeros are not allowed", shown);
        return;
    }
    while (digit(sc, p))
        p++;
    if (p < sc->len && sc->s[p] == '.') {
        p++;
        if (!digit(sc, p)) {
            number_text(sc, start, shown);
            fail(sc, start, "number '%s': a digit must follow '.'", shown);
            return;
        }
        while (digit(sc, p))
            p++;
    }
    if (p < sc->len && (sc->s[p] == 'e' || sc->s[p] == 'E')) {
        p++;
        if (p < sc->len && (sc->s[p] == '+' || sc->s[p] == '-'))
            p++;
        if (!digit(sc, p)) {
            number_text(sc, start, shown);
            fail(sc, start, "number '%s': the exponent needs a digit", shown);
            return;
        }
        while (digit(sc, p))
            p++;
    }
    size_t n = p - start;
    if (n > JSON_MAX_NUMBER_LEN) {
        fail(sc, start, "number of %zu characters: at most %d are accepted", n,
             JSON_MAX_NUMBER_LEN);
        return;
    }
    char b[JSON_MAX_NUMBER_LEN + 1];
    memcpy(b, sc->s + start, n);
    b[n] = '\0';
    if (!isfinite(strtod(b, NULL))) {
        fail(sc, start, "number '%s': out of range for a double", b);
        return;
    }
    sc->pos = p;
}

static void scan_word(scan_t *sc, const char *word)
{
    size_t n = strlen(word);
    if (sc->len - sc->pos >= n && memcmp(sc->s + sc->pos, word, n) == 0) {
        sc->pos += n;
        return;
    }
    fail(sc, sc->pos, "invalid word (the only ones are true, false and null)");
}

static void scan_value(scan_t *sc);

static bool enter(scan_t *sc)
{
    if (++sc->depth > JSON_MAX_DEPTH) {
        fail(sc, sc->pos, "nested deeper than %d arrays and objects", JSON_MAX_DEPTH);
        return false;
    }
    sc->pos++;
    skip_ws(sc);
    return true;
}

static void scan_object(scan_t *sc)
{
    size_t open = sc->pos;
    char b[24];
    if (!enter(sc))
        return;
    if (sc->pos < sc->len && sc->s[sc->pos] == '}') {
        sc->pos++;
        sc->depth--;
        return;
    }
    for (bool first = true;; first = false) {
        if (sc->pos >= sc->len) {
            fail(sc, sc->pos, "unterminated object (opened at byte %zu)", open);
            return;
        }
        if (sc->s[sc->pos] != '"') {
            if (!first && sc->s[sc->pos] == '}')
                fail(sc, sc->pos, "trailing comma before '}'");
            else
                fail(sc, sc->pos, "expected a key (a string)%s, got %s", first ? " or '}'" : "",
                     seen(sc, sc->pos, b));
            return;
        }
        keybuf_t key = {.len = 0, .cut = false};
        scan_string(sc, &key);
        if (sc->failed)
            return;
        skip_ws(sc);
        if (sc->pos >= sc->len || sc->s[sc->pos] != ':') {
            fail(sc, sc->pos, "expected ':' after the key, got %s", seen(sc, sc->pos, b));
            return;
        }
        sc->pos++;
        skip_ws(sc);
        size_t saved = path_key(&sc->path, key.s, key.len, key.cut);
        scan_value(sc);
        path_pop(&sc->path, saved);
        if (sc->failed)
            return;
        skip_ws(sc);
        if (sc->pos < sc->len && sc->s[sc->pos] == ',') {
            sc->pos++;
            skip_ws(sc);
            continue;
        }
        if (sc->pos < sc->len && sc->s[sc->pos] == '}') {
            sc->pos++;
            sc->depth--;
            return;
        }
        if (sc->pos >= sc->len)
            fail(sc, sc->pos, "unterminated object (opened at byte %zu)", open);
        else
            fail(sc, sc->pos, "expected ',' or '}' after a member, got %s", seen(sc, sc->pos, b));
        return;
    }
}

static void scan_array(scan_t *sc)
{
    size_t open = sc->pos;
    char b[24];
    if (!enter(sc))
        return;
    if (sc->pos < sc->len && sc->s[sc->pos] == ']') {
        sc->pos++;
        sc->depth--;
        return;
    }
    for (size_t i = 0;; i++) {
        if (sc->pos >= sc->len) {
            fail(sc, sc->pos, "unterminated array (opened at byte %zu)", open);
            return;
        }
        if (i > 0 && sc->s[sc->pos] == ']') {
            fail(sc, sc->pos, "trailing comma before ']'");
            return;
        }
        size_t saved = path_index(&sc->path, i);
        scan_value(sc);
        path_pop(&sc->path, saved);
        if (sc->failed)
            return;
        skip_ws(sc);
        if (sc->pos < sc->len && sc->s[sc->pos] == ',') {
            sc->pos++;
            skip_ws(sc);
            continue;
        }
        if (sc->pos < sc->len && sc->s[sc->pos] == ']') {
            sc->pos++;
            sc->depth--;
            return;
        }
        if (sc->pos >= sc->len)
            fail(sc, sc->pos, "unterminated array (opened at byte %zu)", open);
        else
            fail(sc, sc->pos, "expected ',' or ']' after an element, got %s", seen(sc, sc->pos, b));
        return;
    }
}

static void scan_value(scan_t *sc)
{
    char b[24], shown[32];
    if (sc->pos >= sc->len) {
        fail(sc, sc->pos, "expected a JSON value, got end of text");
        return;
    }
    switch (sc->s[sc->pos]) {
    case '{':
        scan_object(sc);
        return;
    case '[':
        scan_array(sc);
        return;
    case '"':
        scan_string(sc, NULL);
        return;
    case 't':
        scan_word(sc, "true");
        return;
    case 'f':
        scan_word(sc, "false");
        return;
    case 'n':
        scan_word(sc, "null");
        return;
    case '+':
        number_text(sc, sc->pos, shown);
        fail(sc, sc->pos, "number '%s': a number cannot start with '+'", shown);
        return;
    case '.':
        number_text(sc, sc->pos, shown);
        fail(sc, sc->pos, "number '%s': a digit must come before '.'", shown);
        return;
    default:
        if (sc->s[sc->pos] == '-' || digit(sc, sc->pos))
            scan_number(sc);
        else
            fail(sc, sc->pos, "expected a JSON value, got %s", seen(sc, sc->pos, b));
        return;
    }
}

/* ---- duplicate keys, on the tree ---- */

typedef struct {
    const char *k;
    size_t i;
} member_t;

static int member_cmp(const void *x, const void *y)
{
    const member_t *a = x, *b = y;
    int c = strcmp(a->k, b->k);
    return c ? c : (a->i < b->i ? -1 : a->i > b->i);
}

/* dup[i] = member i repeats the key of an earlier member. 0 or TD_ENOMEM. */
static int mark_duplicates(const cJSON *o, size_t n, bool *dup)
{
    memset(dup, 0, n * sizeof *dup);
    if (n <= SMALL_OBJ) {
        size_t i = 0;
        for (const cJSON *a = o->child; a; a = a->next, i++)
            for (const cJSON *b = o->child; b != a; b = b->next)
                if (strcmp(a->string, b->string) == 0) {
                    dup[i] = true;
                    break;
                }
        return 0;
    }
    member_t *m = malloc(n * sizeof *m);
    if (!m)
        return TD_ENOMEM;
    size_t i = 0;
    for (const cJSON *a = o->child; a; a = a->next, i++)
        m[i] = (member_t){a->string, i};
    qsort(m, n, sizeof *m, member_cmp);
    for (i = 1; i < n; i++)
        if (strcmp(m[i].k, m[i - 1].k) == 0)
            dup[m[i].i] = true; /* every member of a run but its first */
    free(m);
    return 0;
}

/* Refuses the first repeated key in document order. 0, TD_EINVAL or TD_ENOMEM. */
static int check_keys(const cJSON *v, jpath_t *p, char *why, size_t why_len)
{
    if (cJSON_IsArray(v)) {
        size_t i = 0;
        for (const cJSON *c = v->child; c; c = c->next, i++) {
            size_t saved = path_index(p, i);
            int rc = check_keys(c, p, why, why_len);
            path_pop(p, saved);
            if (rc)
                return rc;
        }
        return 0;
    }
    if (!cJSON_IsObject(v))
        return 0;
    size_t n = 0;
    for (const cJSON *c = v->child; c; c = c->next)
        n++;
    bool small[SMALL_OBJ], *dup = n <= SMALL_OBJ ? small : malloc(n * sizeof *dup);
    if (!dup || mark_duplicates(v, n, dup)) {
        if (dup != small)
            free(dup);
        td_why(why, why_len, "out of memory");
        return TD_ENOMEM;
    }
    int rc = 0;
    size_t i = 0;
    for (const cJSON *c = v->child; c && !rc; c = c->next, i++) {
        size_t saved = path_key(p, c->string, strlen(c->string), false);
        if (dup[i]) {
            td_why(why, why_len, "%s: given twice", p->s);
            rc = TD_EINVAL;
        } else {
            rc = check_keys(c, p, why, why_len);
        }
        path_pop(p, saved);
    }
    if (dup != small)
        free(dup);
    return rc;
}

cJSON *json_parse_strict(const char *text, size_t len, char *why, size_t why_len)
{
    if (!text)
        len = 0;
    scan_t sc = {.s = (const unsigned char *)text, .len = len, .why = why, .why_len = why_len};
    if (len == 0) {
        td_why(why, why_len, "no JSON value: the text is empty");
        return NULL;
    }
    if (len >= 3 && memcmp(text, "\xEF\xBB\xBF", 3) == 0) {
        fail(&sc, 0, "a byte order mark (U+FEFF) is not allowed before the value");
        return NULL;
    }
    skip_ws(&sc);
    scan_value(&sc);
    if (sc.failed)
        return NULL;
    size_t end = sc.pos;
    skip_ws(&sc);
    if (sc.pos < len) {
        char b[24];
        fail(&sc, sc.pos, "trailing data after the JSON value, starting %s", seen(&sc, sc.pos, b));
        return NULL;
    }
    const char *cend = NULL;
    cJSON *root = cJSON_ParseWithLengthOpts(text, len, &cend, false);
    if (!root) {
        /* the text is valid: cJSON fails on it only when out of memory */
        td_why(why, why_len, "out of memory");
        return NULL;
    }
    if (cend != text + end) {
        cJSON_Delete(root);
        td_why(why, why_len, "byte %zu: cJSON read the value differently (ended at byte %td)", end,
               cend ? cend - text : -1);
        return NULL;
    }
    jpath_t p = {.len = 0};
    p.s[0] = '\0';
    if (check_keys(root, &p, why, why_len)) {
        cJSON_Delete(root);
        return NULL;
    }
    return root;
}

void json_why_prefix(char *why, size_t why_len, const char *name, const char *msg)
{
    if (msg[0] == '.' || msg[0] == '[')
        td_why(why, why_len, "%s%s", name, msg);
    else
        td_why(why, why_len, "%s: %s", name, msg);
}

void json_tidy_numbers(cJSON *v)
{
    for (; v; v = v->next) {
        if (cJSON_IsNumber(v) && (v->valuedouble == 0 || fpclassify(v->valuedouble) == FP_SUBNORMAL))
            (void)cJSON_SetNumberHelper(v, 0.0);
        json_tidy_numbers(v->child);
    }
}

static void buf_value(buf_t *b, const cJSON *v, int depth)
{
    if (!v || cJSON_IsNull(v) || depth > JSON_MAX_DEPTH) {
        buf_puts(b, "null");
    } else if (cJSON_IsFalse(v) || cJSON_IsTrue(v)) {
        buf_puts(b, cJSON_IsTrue(v) ? "true" : "false");
    } else if (cJSON_IsNumber(v)) {
        /* the fewest digits (15 to 17) that read back as the same double: 0.425, not
         * 0.42499999999999999 */
        int d = 15;
        for (char t[32]; d < 17; d++) {
            snprintf(t, sizeof t, "%.*g", d, v->valuedouble);
            if (strtod(t, NULL) == v->valuedouble)
                break;
        }
        buf_json_num(b, v->valuedouble, d);
    } else if (cJSON_IsString(v)) {
        buf_json_str(b, v->valuestring);
    } else if (cJSON_IsArray(v) || cJSON_IsObject(v)) {
        bool obj = cJSON_IsObject(v);
        buf_putc(b, obj ? '{' : '[');
        for (const cJSON *c = v->child; c; c = c->next) {
            if (c != v->child)
                buf_putc(b, ',');
            if (obj) {
                buf_json_str(b, c->string ? c->string : "");
                buf_putc(b, ':');
            }
            buf_value(b, c, depth + 1);
        }
        buf_putc(b, obj ? '}' : ']');
    } else { /* cJSON_Raw and invalid items have no JSON of their own here */
        buf_puts(b, "null");
    }
}

void json_buf_value(buf_t *b, const cJSON *v)
{
    buf_value(b, v, 0);
}
