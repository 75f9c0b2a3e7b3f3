/* Strict JSON (common/json.h): what RFC 8259 allows round-trips through
 * cJSON; everything it does not allow is refused with a message that says
 * what and where; duplicate keys are refused by path; random and mutated
 * input never crashes and never yields a tree cJSON would not agree on. */
#include <math.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <cjson/cJSON.h>
#include <cmocka.h>

#include "common/json.h"

/* parses text (strlen) and returns its compact printing (malloc'd), or
 * fails the test with the refusal */
static char *roundtrip(const char *text)
{
    char why[256] = "";
    cJSON *v = json_parse_strict(text, strlen(text), why, sizeof why);
    if (!v)
        print_error("refused '%s': %s\n", text, why);
    assert_non_null(v);
    char *out = cJSON_PrintUnformatted(v);
    assert_non_null(out);
    /* the printed form is strict JSON too and the same tree */
    cJSON *again = json_parse_strict(out, strlen(out), why, sizeof why);
    if (!again)
        print_error("'%s' printed as '%s', refused: %s\n", text, out, why);
    assert_non_null(again);
    assert_true(cJSON_Compare(v, again, 1));
    cJSON_Delete(again);
    cJSON_Delete(v);
    return out;
}

static void test_valid_documents(void **state)
{
    (void)state;
    static const char *const cases[][2] = {
        {"{}", "{}"},
        {"[]", "[]"},
        {" \t\r\n{ \"a\" : 1 , \"b\" : [ true , false , null ] } \n",
         "{\"a\":1,\"b\":[true,false,null]}"},
        {"0", "0"},
        {"-0", "-0"},
        {"3.5", "3.5"},
        {"-12.25e+2", "-1225"},
        {"1E-2", "0.01"},
        {"0.5e3", "500"},
        {"\"x\"", "\"x\""},
        {"null", "null"},
        {"true", "true"},
        {"\"\\\"\\\\\\/\\b\\f\\n\\r\\t\"", "\"\\\"\\\\/\\b\\f\\n\\r\\t\""},
        {"\"\\u00e9\\u20AC\"", "\"\xC3\xA9\xE2\x82\xAC\""},
        {"\"\\uD83D\\uDE00\"", "\"\xF0\x9F\x98\x80\""}, /* a surrogate pair */
        {"\"\xC3\xA9\xE2\x82\xAC\xF0\x9F\x98\x80\"",
         "\"\xC3\xA9\xE2\x82\xAC\xF0\x9F\x98\x80\""},     /* raw UTF-8 */
        {"\"\xF4\x8F\xBF\xBF\"", "\"\xF4\x8F\xBF\xBF\""}, /* U+10FFFF, the last code point */
        {"{\"epsilon\":3.9,\"load\":{\"k\":0.425,\"kind\":\"square\"}}",
         "{\"epsilon\":3.9,\"load\":{\"k\":0.425,\"kind\":\"square\"}}"},
        /* the same key in different objects is no duplicate */
        {"{\"a\":{\"k\":1},\"b\":{\"k\":2},\"k\":[{\"k\":3},{\"k\":4}]}",
         "{\"a\":{\"k\":1},\"b\":{\"k\":2},\"k\":[{\"k\":3},{\"k\":4}]}"},
        /* keys differing only in case are different keys */
        {"{\"K\":1,\"k\":2}", "{\"K\":1,\"k\":2}"},
        {"[1e308,-2.5e-300,5e-324]", "[1e+308,-2.5e-300,4.94065645841247e-324]"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        char *out = roundtrip(cases[i][0]);
        if (strcmp(out, cases[i][1]) != 0)
            print_error("'%s' printed as '%s', want '%s'\n", cases[i][0], out, cases[i][1]);
        assert_string_equal(out, cases[i][1]);
        free(out);
    }
    /* the values themselves */
    char why[128];
    const char *doc = "{\"a\":-12.25e+2,\"s\":\"\\u00e9\"}";
    cJSON *v = json_parse_strict(doc, strlen(doc), why, sizeof why);
    assert_non_null(v);
    assert_true(cJSON_GetObjectItem(v, "a")->valuedouble == -1225.0);
    assert_string_equal(cJSON_GetObjectItem(v, "s")->valuestring, "\xC3\xA9");
    cJSON_Delete(v);
    /* len bounds the text: what follows is not read */
    v = json_parse_strict("{}garbage", 2, why, sizeof why);
    assert_non_null(v);
    assert_true(cJSON_IsObject(v));
    cJSON_Delete(v);
    v = json_parse_strict("[1,2]]]", 5, why, sizeof why);
    assert_non_null(v);
    assert_int_equal(cJSON_GetArraySize(v), 2);
    cJSON_Delete(v);
}

typedef struct {
    const char *text;
    size_t len; /* 0: strlen(text) */
    const char *why;
} refusal_t;

static void check_refusals(const refusal_t *c, size_t n, bool exact)
{
    for (size_t i = 0; i < n; i++) {
        char why[256] = "";
        size_t len = c[i].len ? c[i].len : strlen(c[i].text);
        cJSON *v = json_parse_strict(c[i].text, len, why, sizeof why);
        bool ok = !v && (exact ? strcmp(why, c[i].why) == 0 : strstr(why, c[i].why) != NULL);
        if (!ok)
            print_error("case %zu '%.*s': %s '%s', want '%s'\n", i, (int)len, c[i].text,
                        v ? "accepted" : "refused with", why, c[i].why);
        cJSON_Delete(v);
        assert_true(ok);
    }
}

/* The cases of the reliability issue, with their messages in full. */
static void test_issue_cases(void **state)
{
    (void)state;
    static const refusal_t cases[] = {
        {"{\"epsilon\":3.9} garbage", 0,
         "byte 16: trailing data after the JSON value, starting 'g'"},
        {"{\"epsilon\":3.9}{\"epsilon\":50}", 0,
         "byte 15: trailing data after the JSON value, starting '{'"},
        {"{\"damping_mode\":\"off\\u0000x\"}", 0,
         ".damping_mode: byte 20: \\u0000 (NUL) inside a string is refused"},
        {"{\"damping_mode\":\"off\0x\"}", 24,
         ".damping_mode: byte 20: NUL byte inside a string "
         "(refused, also as \\u0000)"},
        {"{\"epsilon\":1,\"epsilon\":2}", 0, ".epsilon: given twice"},
        {"{\"load\":{\"k\":0.4,\"a\":1,\"k\":1}}", 0, ".load.k: given twice"},
        {"\xEF\xBB\xBF{\"epsilon\":3.9}", 0,
         "byte 0: a byte order mark (U+FEFF) is not allowed before the value"},
        {"{\"epsilon\":0003}", 0,
         ".epsilon: byte 11: number '0003': leading zeros are not allowed"},
    };
    check_refusals(cases, sizeof cases / sizeof cases[0], true);
}

static void test_numbers(void **state)
{
    (void)state;
    char long_num[80];
    memset(long_num, '1', 70);
    long_num[70] = '\0';
    const refusal_t cases[] = {
        {"-01", 0, "byte 0: number '-01': leading zeros are not allowed"},
        {"00", 0, "byte 0: number '00': leading zeros are not allowed"},
        {"+1", 0, "byte 0: number '+1': a number cannot start with '+'"},
        {"[.5]", 0, "[0]: byte 1: number '.5': a digit must come before '.'"},
        {"1.", 0, "byte 0: number '1.': a digit must follow '.'"},
        {"1.e5", 0, "byte 0: number '1.e5': a digit must follow '.'"},
        {"1e", 0, "byte 0: number '1e': the exponent needs a digit"},
        {"1e+", 0, "byte 0: number '1e+': the exponent needs a digit"},
        {"-", 0, "byte 0: number '-': '-' must be followed by a digit"},
        {"-a", 0, "byte 0: number '-': '-' must be followed by a digit"},
        {"{\"x\":1e999}", 0, ".x: byte 5: number '1e999': out of range for a double"},
        {"-1e400", 0, "byte 0: number '-1e400': out of range for a double"},
        {long_num, 0, "byte 0: number of 70 characters: at most 63 are accepted"},
        {"0x10", 0, "byte 1: trailing data after the JSON value, starting 'x'"},
        {"[01]", 0, "[0]: byte 1: number '01': leading zeros are not allowed"},
        {"NaN", 0, "byte 0: expected a JSON value, got 'N'"},
        {"Infinity", 0, "byte 0: expected a JSON value, got 'I'"},
        {"-Infinity", 0, "byte 0: number '-': '-' must be followed by a digit"},
        {"1 2", 0, "byte 2: trailing data after the JSON value, starting '2'"},
    };
    check_refusals(cases, sizeof cases / sizeof cases[0], true);
}

static void test_strings(void **state)
{
    (void)state;
    static const refusal_t cases[] = {
        {"\"abc", 0, "byte 0: unterminated string"},
        {"\"abc\\", 0, "byte 0: unterminated string"},
        {"\"a\\xb\"", 0, "byte 2: invalid escape: backslash followed by 'x'"},
        {"\"a\\'\"", 0, "byte 2: invalid escape: backslash followed by '''"},
        {"\"\\u12\"", 0, "byte 1: \\u must be followed by 4 hex digits"},
        {"\"\\u12G4\"", 0, "byte 1: \\u must be followed by 4 hex digits"},
        {"\"\\u", 0, "byte 1: \\u must be followed by 4 hex digits"},
        {"\"\\uD800\"", 0,
         "byte 1: lone surrogate \\uD800 (a high surrogate needs a low one, \\uDC00 to \\uDFFF, "
         "right after it)"},
        {"\"\\uD800\\u0041\"", 0, "byte 1: lone surrogate \\uD800 (a high surrogate needs"},
        {"\"\\uDBFFx\"", 0, "byte 1: lone surrogate \\uDBFF (a high surrogate needs"},
        {"\"\\uD800\\uD800\"", 0, "byte 1: lone surrogate \\uD800 (a high surrogate needs"},
        {"\"\\uDC00\"", 0,
         "byte 1: lone surrogate \\uDC00 (a low surrogate without a high one before it)"},
        {"\"a\nb\"", 0, "byte 2: control character 0x0A inside a string must be escaped"},
        {"\"\t\"", 0, "byte 1: control character 0x09 inside a string must be escaped"},
        {"\"\x1f\"", 0, "byte 1: control character 0x1F inside a string must be escaped"},
        {"\"\0\"", 3, "byte 1: NUL byte inside a string"},
        {"{\"a\\u0000\":1}", 0, "byte 3: \\u0000 (NUL) inside a string is refused"},
        /* invalid UTF-8: truncated, overlong, a surrogate, above U+10FFFF, stray bytes */
        {"\"\xC3\"", 0, "byte 1: invalid UTF-8 inside a string (byte 0xC3)"},
        {"\"\xC0\xAF\"", 0, "byte 1: invalid UTF-8 inside a string (byte 0xC0)"},
        {"\"\xE0\x80\xAF\"", 0, "byte 1: invalid UTF-8 inside a string (byte 0xE0)"},
        {"\"\xED\xA0\x80\"", 0, "byte 1: invalid UTF-8 inside a string (byte 0xED)"},
        {"\"\xF4\x90\x80\x80\"", 0, "byte 1: invalid UTF-8 inside a string (byte 0xF4)"},
        {"\"ab\xFF\"", 0, "byte 3: invalid UTF-8 inside a string (byte 0xFF)"},
        {"\"\x80\"", 0, "byte 1: invalid UTF-8 inside a string (byte 0x80)"},
        {"{\"k\xE2\x82\":1}", 0, "byte 3: invalid UTF-8 inside a string (byte 0xE2)"},
        {"'single'", 0, "byte 0: expected a JSON value, got '''"},
    };
    check_refusals(cases, sizeof cases / sizeof cases[0],
                   false); /* some messages shortened: substrings */
}

static void test_structure(void **state)
{
    (void)state;
    static const refusal_t cases[] = {
        {"", 0, "no JSON value: the text is empty"},
        {"   ", 0, "byte 3: expected a JSON value, got end of text"},
        {"{", 0, "byte 1: unterminated object (opened at byte 0)"},
        {"[", 0, "byte 1: unterminated array (opened at byte 0)"},
        {"[1", 0, "byte 2: unterminated array (opened at byte 0)"},
        {"{\"a\":1", 0, "byte 6: unterminated object (opened at byte 0)"},
        {"{\"a\"", 0, "byte 4: expected ':' after the key, got end of text"},
        {"{\"a\" 1}", 0, "byte 5: expected ':' after the key, got '1'"},
        {"{\"a\":}", 0, ".a: byte 5: expected a JSON value, got '}'"},
        {"{a:1}", 0, "byte 1: expected a key (a string) or '}', got 'a'"},
        {"{\"a\":1,}", 0, "byte 7: trailing comma before '}'"},
        {"{\"a\":1,,}", 0, "byte 7: expected a key (a string), got ','"},
        {"[1,]", 0, "byte 3: trailing comma before ']'"},
        {"[,1]", 0, "[0]: byte 1: expected a JSON value, got ','"},
        {"{\"a\":1 \"b\":2}", 0, "byte 7: expected ',' or '}' after a member, got '\"'"},
        {"[1 2]", 0, "byte 3: expected ',' or ']' after an element, got '2'"},
        {"{\"a\":[1,{\"b\":tru}]}", 0,
         ".a[1].b: byte 13: invalid word (the only ones are true, false and null)"},
        {"True", 0, "byte 0: expected a JSON value, got 'T'"},
        {"nul", 0, "byte 0: invalid word (the only ones are true, false and null)"},
        {"nulll", 0, "byte 4: trailing data after the JSON value, starting 'l'"},
        /* whitespace is space, tab, CR and LF only */
        {"\x01{}", 0, "byte 0: expected a JSON value, got byte 0x01"},
        {"{}\x0b", 0, "byte 2: trailing data after the JSON value, starting byte 0x0B"},
        {"{\f}", 0, "byte 1: expected a key (a string) or '}', got byte 0x0C"},
        {"{}\0", 3, "byte 2: trailing data after the JSON value, starting byte 0x00"},
        {"\xC2\xA0{}", 0, "byte 0: expected a JSON value, got byte 0xC2"}, /* no-break space */
        {"\xEF\xBB\xBF", 0, "byte 0: a byte order mark (U+FEFF) is not allowed before the value"},
        {"\xEF\xBB", 0, "byte 0: expected a JSON value, got byte 0xEF"},
        /* paths: odd keys quoted, array indices */
        {"{\"a b\":{\"c\":01}}", 0,
         "[\"a b\"].c: byte 12: number '01': leading zeros are not allowed"},
        {"{\"\\u00e9\":[0,-]}", 0,
         "[\"\xC3\xA9\"][1]: byte 13: number '-': '-' must be followed by a digit"},
        {"{\"q\\\"\":x}", 0, "[\"q\\\"\"]: byte 7: expected a JSON value, got 'x'"},
        {"{\"1a\":x}", 0, "[\"1a\"]: byte 6: expected a JSON value, got 'x'"},
    };
    check_refusals(cases, sizeof cases / sizeof cases[0], true);
    /* NULL text reads as empty */
    char why[128] = "";
    assert_null(json_parse_strict(NULL, 5, why, sizeof why));
    assert_string_equal(why, "no JSON value: the text is empty");
    /* no why buffer: refused all the same */
    assert_null(json_parse_strict("[1,]", 4, NULL, 0));
    assert_null(json_parse_strict("{\"a\":1,\"a\":1}", 13, NULL, 0));
    /* a long key is cut in the path, not split inside a UTF-8 sequence */
    char text[200];
    snprintf(text, sizeof text, "{\"%s\":-}",
             "abcdefghijklmnopqrstuvwxyz_abcdefghijklmnopqrstuvwxyz");
    assert_null(json_parse_strict(text, strlen(text), why, sizeof why));
    assert_string_equal(why, "[\"abcdefghijklmnopqrstuvwxyz_abcdefghijklmnopqrstu...\"]: byte 57: "
                             "number '-': '-' must be followed by a digit");
    char utf[200] = "{\"";
    for (int i = 0; i < 30; i++)
        strcat(utf, "\xC3\xA9"); /* 60 bytes of two-byte characters */
    strcat(utf, "\":-}");
    assert_null(json_parse_strict(utf, strlen(utf), why, sizeof why));
    const char *q = strstr(why, "...");
    assert_non_null(q);
    assert_int_equal((q - why - 2) % 2, 0); /* whole characters before the cut */
    assert_int_equal(q - why - 2, 48);
}

static void test_depth(void **state)
{
    (void)state;
    char text[300], why[256];
    /* 64 arrays open at once: accepted; 65: refused where the 65th opens */
    size_t n = 0;
    for (int i = 0; i < JSON_MAX_DEPTH; i++)
        text[n++] = '[';
    for (int i = 0; i < JSON_MAX_DEPTH; i++)
        text[n++] = ']';
    cJSON *v = json_parse_strict(text, n, why, sizeof why);
    assert_non_null(v);
    cJSON_Delete(v);
    n = 0;
    for (int i = 0; i <= JSON_MAX_DEPTH; i++)
        text[n++] = '[';
    for (int i = 0; i <= JSON_MAX_DEPTH; i++)
        text[n++] = ']';
    assert_null(json_parse_strict(text, n, why, sizeof why));
    assert_non_null(strstr(why, "byte 64: nested deeper than 64 arrays and objects"));
    assert_int_equal(strncmp(why, "[0][0][0]", 9), 0); /* the path to it */
    /* objects count the same */
    char *big = malloc(6 * (JSON_MAX_DEPTH + 2) + 8);
    assert_non_null(big);
    n = 0;
    for (int i = 0; i <= JSON_MAX_DEPTH; i++) {
        memcpy(big + n, "{\"a\":", 5);
        n += 5;
    }
    big[n++] = '1';
    for (int i = 0; i <= JSON_MAX_DEPTH; i++)
        big[n++] = '}';
    assert_null(json_parse_strict(big, n, why, sizeof why));
    assert_non_null(strstr(why, "nested deeper than 64"));
    /* a deep attack is refused at once, without recursing through it */
    size_t deep = 100000;
    char *huge = malloc(deep);
    assert_non_null(huge);
    memset(huge, '[', deep);
    assert_null(json_parse_strict(huge, deep, why, sizeof why));
    assert_non_null(strstr(why, "byte 64: nested deeper"));
    free(huge);
    free(big);
}

static void test_duplicates(void **state)
{
    (void)state;
    /* 40 members (the sorted check) with k7 again at the end */
    char big[1024] = "{";
    for (int i = 0; i < 40; i++)
        snprintf(big + strlen(big), sizeof big - strlen(big), "\"k%d\":%d,", i, i);
    strcat(big, "\"k7\":0}");
    /* and the same object without the repeat is fine */
    char fine[1024];
    snprintf(fine, sizeof fine, "%.*s}", (int)(strlen(big) - strlen(",\"k7\":0}")), big);
    char why[256];
    cJSON *v = json_parse_strict(fine, strlen(fine), why, sizeof why);
    assert_non_null(v);
    assert_int_equal(cJSON_GetArraySize(v), 40);
    cJSON_Delete(v);
    const refusal_t cases[] = {
        {big, 0, ".k7: given twice"},
        {"{\"a\":\"x\",\"\\u0061\":1}", 0, ".a: given twice"}, /* equal once unescaped */
        {"{\"\\/\":1,\"/\":2}", 0, "[\"/\"]: given twice"},
        {"{\"list\":[1,2,{\"x\":1,\"y\":[],\"x\":2}]}", 0, ".list[2].x: given twice"},
        {"[{},{\"a\":{\"b\":{\"c\":1,\"c\":1}}}]", 0, "[1].a.b.c: given twice"},
        /* the first in document order: .a.x comes before the second b */
        {"{\"a\":{\"x\":1,\"x\":2},\"b\":1,\"b\":2}", 0, ".a.x: given twice"},
        {"{\"b\":1,\"b\":2,\"a\":{\"x\":1,\"x\":2}}", 0, ".b: given twice"},
        {"{\"\":1,\"\":2}", 0, "[\"\"]: given twice"},
        /* three times: reported at the second */
        {"{\"z\":1,\"y\":0,\"z\":2,\"z\":3}", 0, ".z: given twice"},
    };
    check_refusals(cases, sizeof cases / sizeof cases[0], true);
}

static void test_why_prefix(void **state)
{
    (void)state;
    char why[64];
    json_why_prefix(why, sizeof why, "setpoints", ".load.k: given twice");
    assert_string_equal(why, "setpoints.load.k: given twice");
    json_why_prefix(why, sizeof why, "setpoints", "[\"a b\"]: given twice");
    assert_string_equal(why, "setpoints[\"a b\"]: given twice");
    json_why_prefix(why, sizeof why, "scenario", "byte 3: trailing data");
    assert_string_equal(why, "scenario: byte 3: trailing data");
    json_why_prefix(why, sizeof why, "scenario", "");
    assert_string_equal(why, "scenario: ");
    json_why_prefix(why, 12, "setpoints", ".load.k: given twice");
    assert_string_equal(why, "setpoints.l"); /* truncated, terminated */
}

/* xorshift64*: reproducible pseudo-random bytes */
static uint64_t rnd_state = 0x9E3779B97F4A7C15ull;
static uint64_t rnd(void)
{
    rnd_state ^= rnd_state >> 12;
    rnd_state ^= rnd_state << 25;
    rnd_state ^= rnd_state >> 27;
    return rnd_state * 2685821657736338717ull;
}

/* One input: refused with a message, or accepted as a tree that cJSON
 * agrees with and that prints as strict JSON again. */
static void probe(const char *text, size_t len, unsigned long *accepted)
{
    char why[256] = "";
    cJSON *v = json_parse_strict(text, len, why, sizeof why);
    if (!v) {
        assert_true(why[0] != '\0');
        assert_true(strlen(why) < sizeof why);
        return;
    }
    ++*accepted;
    char *copy = malloc(len + 1);
    assert_non_null(copy);
    memcpy(copy, text, len);
    copy[len] = '\0';
    assert_null(memchr(text, '\0', len)); /* no NUL is ever accepted */
    const char *end = NULL;
    cJSON *plain = cJSON_ParseWithOpts(copy, &end, 1);
    assert_non_null(plain); /* what is strict JSON is JSON to cJSON */
    assert_true(cJSON_Compare(v, plain, 1));
    char *out = cJSON_PrintUnformatted(v);
    assert_non_null(out);
    cJSON *again = json_parse_strict(out, strlen(out), why, sizeof why);
    assert_non_null(again);
    assert_true(cJSON_Compare(v, again, 1));
    cJSON_Delete(again);
    free(out);
    cJSON_Delete(plain);
    free(copy);
    cJSON_Delete(v);
}

static void test_random_bytes(void **state)
{
    (void)state;
    static const char alphabet[] =
        "{}[]\":,.-+0123456789eEtrufalsn \t\n\\u\"abAF\xC3\xA9\xED\xF0\x80";
    unsigned long accepted = 0;
    char buf[96];
    /* bytes from an alphabet of JSON's own characters, and any bytes */
    for (int i = 0; i < 60000; i++) {
        size_t len = rnd() % sizeof buf;
        bool any = i % 3 == 0;
        for (size_t k = 0; k < len; k++)
            buf[k] = any ? (char)(rnd() & 0xFF) : alphabet[rnd() % (sizeof alphabet - 1)];
        probe(buf, len, &accepted);
    }
    /* mutations of valid documents: a byte changed, dropped or doubled */
    static const char *const seeds[] = {
        "{\"damping_mode\":\"semi-active\",\"epsilon\":3.947,\"load\":{\"k\":0.425,\"a\":1,"
        "\"kind\":\"square\",\"seed\":7}}",
        "[1,-2.5e3,\"\\u00e9\\uD83D\\uDE00\",true,false,null,{\"a\":[[]]}]",
        "{\"action\":\"startup\",\"load\":{\"k\":1}}",
    };
    unsigned long seed_accepted = 0;
    for (size_t s = 0; s < sizeof seeds / sizeof seeds[0]; s++) {
        size_t n = strlen(seeds[s]);
        for (int i = 0; i < 20000; i++) {
            char m[256];
            memcpy(m, seeds[s], n);
            size_t len = n, at = rnd() % n;
            switch (rnd() % 3) {
            case 0:
                m[at] = (char)(rnd() & 0xFF);
                break;
            case 1:
                memmove(m + at, m + at + 1, n - at - 1);
                len--;
                break;
            default:
                memmove(m + at + 1, m + at, n - at);
                len++;
                break;
            }
            probe(m, len, &seed_accepted);
        }
    }
    /* the generators reach both outcomes */
    assert_true(accepted > 100);
    assert_true(seed_accepted > 1000 && seed_accepted < 60000);
}

/* -0 and subnormals become 0 at every depth; other numbers are kept. */
static void test_tidy_numbers(void **state)
{
    (void)state;
    char why[128];
    const char *text = "{\"a\":-0,\"b\":[7.4e-323,-0.0,1e-300,-2.5],\"c\":{\"d\":-4.9e-324,\"e\":\"-0\"}}";
    cJSON *v = json_parse_strict(text, strlen(text), why, sizeof why);
    assert_non_null(v);
    cJSON *b = cJSON_GetObjectItem(v, "b");
    assert_true(fpclassify(cJSON_GetArrayItem(b, 0)->valuedouble) == FP_SUBNORMAL);
    json_tidy_numbers(v);
    assert_true(cJSON_GetObjectItem(v, "a")->valuedouble == 0 &&
                !signbit(cJSON_GetObjectItem(v, "a")->valuedouble));
    assert_true(cJSON_GetArrayItem(b, 0)->valuedouble == 0);
    assert_false(signbit(cJSON_GetArrayItem(b, 1)->valuedouble));
    assert_true(cJSON_GetArrayItem(b, 2)->valuedouble == 1e-300);
    assert_true(cJSON_GetArrayItem(b, 3)->valuedouble == -2.5);
    char *out = cJSON_PrintUnformatted(v);
    assert_string_equal(out, "{\"a\":0,\"b\":[0,0,1e-300,-2.5],\"c\":{\"d\":0,\"e\":\"-0\"}}");
    free(out);
    cJSON_Delete(v);
    json_tidy_numbers(NULL);
}

/* A tree as compact JSON through buf_json_num. */
static void test_buf_value(void **state)
{
    (void)state;
    char why[128];
    const char *text = "{\"s\":\"semi-active\",\"n\":1125,\"x\":0.425,\"y\":0.10000000000000002,\"z\":-0,\"sub\":7.4e-323,"
                       "\"l\":[true,false,null,[],{}],\"q\":\"a\\\"b\"}";
    cJSON *v = json_parse_strict(text, strlen(text), why, sizeof why);
    assert_non_null(v);
    buf_t b = BUF_INIT;
    json_buf_value(&b, v);
    json_buf_value(&b, NULL);
    char *out = buf_finish(&b, NULL);
    assert_string_equal(out, "{\"s\":\"semi-active\",\"n\":1125,\"x\":0.425,\"y\":0.10000000000000002,\"z\":0,"
                             "\"sub\":0,\"l\":[true,false,null,[],{}],\"q\":\"a\\\"b\"}null");
    free(out);
    cJSON_Delete(v);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_valid_documents), cmocka_unit_test(test_issue_cases),
        cmocka_unit_test(test_numbers),         cmocka_unit_test(test_strings),
        cmocka_unit_test(test_structure),       cmocka_unit_test(test_depth),
        cmocka_unit_test(test_duplicates),      cmocka_unit_test(test_why_prefix),
        cmocka_unit_test(test_random_bytes),    cmocka_unit_test(test_tidy_numbers),
        cmocka_unit_test(test_buf_value),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
