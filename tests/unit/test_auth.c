/* Token file parsing, constant-time lookup and the Bearer header (api/auth). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmocka.h>

#include "api/auth.h"
#include "common/err.h"

#define RW_TOKEN "rw-token-0123456789abcdef"
#define RO_TOKEN "ro-token-0123456789abcdef"
#define INGEST_TOKEN "daq-token-0123456789abcdef"

static auth_t *parse(const char *text, char *why, size_t len)
{
    return auth_parse(text, strlen(text), why, len);
}

static void test_parse_good(void **state)
{
    (void)state;
    char why[128] = "";
    auth_t *a = parse("# operators of the rig\n"
                      "\n"
                      "   \t\n"
                      "alice " RW_TOKEN " rw\r\n"
                      "  # indented comment\n"
                      "daq " INGEST_TOKEN " ingest\n"
                      "viewer\t" RO_TOKEN "\tro", /* no final newline */
                      why, sizeof why);
    assert_non_null(a);
    assert_int_equal(auth_count(a), 3);
    char name[48];
    assert_int_equal(auth_lookup(a, RW_TOKEN, strlen(RW_TOKEN), name, sizeof name), AUTH_RW);
    assert_string_equal(name, "alice");
    assert_int_equal(auth_lookup(a, RO_TOKEN, strlen(RO_TOKEN), name, sizeof name), AUTH_RO);
    assert_string_equal(name, "viewer");
    assert_int_equal(auth_lookup(a, INGEST_TOKEN, strlen(INGEST_TOKEN), name, sizeof name),
                     AUTH_INGEST);
    assert_string_equal(name, "daq");
    auth_destroy(a);
    /* empty file: no tokens, every lookup fails */
    a = parse("# nothing yet\n", why, sizeof why);
    assert_non_null(a);
    assert_int_equal(auth_count(a), 0);
    assert_int_equal(auth_lookup(a, RW_TOKEN, strlen(RW_TOKEN), NULL, 0), AUTH_NONE);
    auth_destroy(a);
    auth_destroy(NULL);
    assert_int_equal(auth_lookup(NULL, RW_TOKEN, strlen(RW_TOKEN), NULL, 0), AUTH_NONE);
}

static void test_lookup_near_misses(void **state)
{
    (void)state;
    char why[128] = "";
    auth_t *a = parse("alice " RW_TOKEN " rw\n", why, sizeof why);
    assert_non_null(a);
    char name[48] = "untouched";
    const char *t = RW_TOKEN;
    size_t n = strlen(t);
    /* a prefix, an extension, one changed byte, empty, very long */
    assert_int_equal(auth_lookup(a, t, n - 1, name, sizeof name), AUTH_NONE);
    char longer[400];
    snprintf(longer, sizeof longer, "%sx", t);
    assert_int_equal(auth_lookup(a, longer, n + 1, name, sizeof name), AUTH_NONE);
    char changed[64];
    snprintf(changed, sizeof changed, "%s", t);
    changed[n - 1] ^= 1;
    assert_int_equal(auth_lookup(a, changed, n, name, sizeof name), AUTH_NONE);
    assert_int_equal(auth_lookup(a, "", 0, name, sizeof name), AUTH_NONE);
    memset(longer, 'a', sizeof longer);
    assert_int_equal(auth_lookup(a, longer, sizeof longer, name, sizeof name), AUTH_NONE);
    assert_string_equal(name, "untouched");
    auth_destroy(a);
}

static void test_parse_bad(void **state)
{
    (void)state;
    static const struct {
        const char *text, *why;
    } cases[] = {
        {"# c\n\nalice " RW_TOKEN "\n", "tokens: line 3: expected NAME TOKEN rw|ro"},
        {"alice " RW_TOKEN " rw extra\n", "tokens: line 1: expected NAME TOKEN rw|ro"},
        {"alice " RW_TOKEN " admin\n", "tokens: line 1: expected NAME TOKEN rw|ro|ingest (role must be rw, ro or ingest)"},
        {"alice " RW_TOKEN " ingest2\n", "tokens: line 1: expected NAME TOKEN rw|ro|ingest (role"},
        {"alice " RW_TOKEN " Ingest\n", "tokens: line 1: expected NAME TOKEN rw|ro|ingest (role"},
        {"alice short rw\n", "tokens: line 1: TOKEN must have 16 to 256 characters"},
        {"alice " RW_TOKEN "! rw\n", "tokens: line 1: TOKEN may hold only"},
        {"al ice " RW_TOKEN " rw\n", "tokens: line 1: expected NAME TOKEN rw|ro"},
        {"al$ce " RW_TOKEN " rw\n", "tokens: line 1: NAME may hold only"},
        {"a123456789012345678901234567890123456789012345678 " RW_TOKEN " rw\n",
         "tokens: line 1: NAME longer than 47"},
        {"alice " RW_TOKEN " rw\nalice " RO_TOKEN " ro\n",
         "tokens: line 2: NAME 'alice' used twice"},
        {"alice " RW_TOKEN " rw\nbob " RW_TOKEN " ro\n", "tokens: line 2: same TOKEN as 'alice'"},
    };
    for (size_t i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        char why[128] = "";
        auth_t *a = parse(cases[i].text, why, sizeof why);
        if (a || strncmp(why, cases[i].why, strlen(cases[i].why)) != 0)
            print_error("case %zu: got '%s', want '%s'\n", i, why, cases[i].why);
        assert_null(a);
        assert_true(strncmp(why, cases[i].why, strlen(cases[i].why)) == 0);
    }
    /* a NUL byte inside a line */
    char why[128] = "";
    const char nul[] = "alice " RW_TOKEN " r\0w\n";
    assert_null(auth_parse(nul, sizeof nul - 1, why, sizeof why));
    assert_string_equal(why, "tokens: line 1: NUL byte");
}

/* a token file with text and mode; returns its path in path[len] */
static void token_file(char *path, size_t len, const char *text, mode_t mode)
{
    snprintf(path, len, "/tmp/test_auth_XXXXXX");
    int fd = mkstemp(path);
    assert_true(fd >= 0);
    assert_int_equal(write(fd, text, strlen(text)), (ssize_t)strlen(text));
    close(fd);
    assert_int_equal(chmod(path, mode), 0);
}

static void test_load(void **state)
{
    (void)state;
    char why[512] = "";
    assert_null(auth_load("/nonexistent/tokens", why, sizeof why));
    assert_string_equal(why, "tokens: /nonexistent/tokens: No such file or directory");
    char path[64];
    /* 0600 and 0400 are accepted */
    static const mode_t good[] = {0600, 0400};
    for (size_t i = 0; i < sizeof good / sizeof good[0]; i++) {
        token_file(path, sizeof path, "alice " RW_TOKEN " rw\n", good[i]);
        auth_t *a = auth_load(path, why, sizeof why);
        assert_non_null(a);
        assert_int_equal(auth_count(a), 1);
        assert_int_equal(auth_lookup(a, RW_TOKEN, strlen(RW_TOKEN), NULL, 0), AUTH_RW);
        auth_destroy(a);
        unlink(path);
    }
    /* a parse error names the file */
    token_file(path, sizeof path, "# c\nalice " RW_TOKEN "\n", 0600);
    assert_null(auth_load(path, why, sizeof why));
    char want[256];
    snprintf(want, sizeof want, "tokens: %s: line 2: expected NAME TOKEN rw|ro|ingest", path);
    assert_string_equal(why, want);
    unlink(path);
}

/* like ssh with a private key: any bit for group or others refuses the file */
static void test_load_mode(void **state)
{
    (void)state;
    static const mode_t loose[] = {0644, 0640, 0604, 0660, 0602, 0610, 0601, 0666, 0444};
    char why[512], path[64], want[256];
    for (size_t i = 0; i < sizeof loose / sizeof loose[0]; i++) {
        token_file(path, sizeof path, "alice " RW_TOKEN " rw\n", loose[i]);
        why[0] = '\0';
        assert_null(auth_load(path, why, sizeof why));
        snprintf(want, sizeof want,
                 "tokens: %s: permissions %04o are too open (group or others may read or change "
                 "it); run: chmod 600 %s",
                 path, (unsigned)loose[i], path);
        if (strcmp(why, want))
            print_error("mode %04o: got '%s'\n", (unsigned)loose[i], why);
        assert_string_equal(why, want);
        /* the fix the message names makes it load */
        assert_int_equal(chmod(path, 0600), 0);
        auth_t *a = auth_load(path, why, sizeof why);
        assert_non_null(a);
        auth_destroy(a);
        unlink(path);
    }
    /* owned by another user (only root can make one) */
    if (geteuid() == 0) {
        token_file(path, sizeof path, "alice " RW_TOKEN " rw\n", 0600);
        assert_int_equal(chown(path, 12345, 12345), 0);
        assert_null(auth_load(path, why, sizeof why));
        assert_non_null(strstr(why, "owned by uid 12345, neither this process's user"));
        unlink(path);
    }
}

/* a directory, a device, a FIFO: refused without reading (a FIFO would block) */
static void test_load_not_regular(void **state)
{
    (void)state;
    char why[512];
    assert_null(auth_load("/tmp", why, sizeof why));
    assert_string_equal(why, "tokens: /tmp: not a regular file");
    assert_null(auth_load("/dev/zero", why, sizeof why));
    assert_string_equal(why, "tokens: /dev/zero: not a regular file");
    char fifo[] = "/tmp/test_auth_fifo_XXXXXX";
    int fd = mkstemp(fifo);
    assert_true(fd >= 0);
    close(fd);
    unlink(fifo);
    assert_int_equal(mkfifo(fifo, 0600), 0);
    assert_null(auth_load(fifo, why, sizeof why));
    assert_non_null(strstr(why, ": not a regular file"));
    unlink(fifo);
    /* larger than AUTH_FILE_MAX: refused */
    char path[64];
    token_file(path, sizeof path, "", 0600);
    assert_int_equal(truncate(path, AUTH_FILE_MAX + 1), 0);
    assert_null(auth_load(path, why, sizeof why));
    assert_non_null(strstr(why, "larger than 1048576 bytes"));
    unlink(path);
}

static void test_bearer(void **state)
{
    (void)state;
    const char *t;
    size_t n;
    assert_int_equal(auth_bearer("Bearer abc", &t, &n), 0);
    assert_int_equal(n, 3);
    assert_memory_equal(t, "abc", 3);
    assert_int_equal(auth_bearer("bearer   abc  ", &t, &n), 0);
    assert_int_equal(n, 3);
    assert_int_equal(auth_bearer("BEARER\tabc", &t, &n), 0);
    assert_int_equal(auth_bearer(NULL, &t, &n), TD_EINVAL);
    assert_int_equal(auth_bearer("", &t, &n), TD_EINVAL);
    assert_int_equal(auth_bearer("Bearer", &t, &n), TD_EINVAL);
    assert_int_equal(auth_bearer("Bearer ", &t, &n), TD_EINVAL);
    assert_int_equal(auth_bearer("Bearerabc", &t, &n), TD_EINVAL);
    assert_int_equal(auth_bearer("Basic YWxpY2U6cHc=", &t, &n), TD_EINVAL);
    assert_int_equal(auth_bearer("Bearer a b", &t, &n), TD_EINVAL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_parse_good), cmocka_unit_test(test_lookup_near_misses),
        cmocka_unit_test(test_parse_bad),  cmocka_unit_test(test_load),
        cmocka_unit_test(test_load_mode),  cmocka_unit_test(test_load_not_regular),
        cmocka_unit_test(test_bearer),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
