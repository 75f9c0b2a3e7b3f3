/* Each HTTP thread's store reader (daemon/backend.h, backend_reader and
 * backend_drop_reader): opened on first use and kept for the thread, one per
 * thread, kept after a request's own error (TD_EINVAL) and dropped after any
 * other failure so that the next use opens a fresh one; a file that cannot be
 * opened is NULL with a reason. The backend here is only what these two use
 * (the database path and the thread key); the rest of the backend is the
 * daemon's wiring, covered by tests/cli (tests/untested.allow). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cmocka.h>

#include "common/err.h"
#include "daemon/backend.h"
#include "storage/store.h"
#include "tests/unit/tmpdb.h"

static const char *const names[] = {"a", "b"};

typedef struct {
    char path[64];
    backend_t b;
} fx_t;

static int setup(void **state)
{
    fx_t *f = calloc(1, sizeof *f);
    if (!f)
        return -1;
    if (tmpdb_make(f->path, sizeof f->path, "test_backend_reader") != 0)
        goto free_f;
    store_config_t cfg = {.path = f->path,
                          .n_channels = 2,
                          .channels = names,
                          .rate_hz = 10,
                          .retention_raw_s = 86400,
                          .retention_1s_s = 86400,
                          .retention_1m_s = 86400};
    char why[256];
    bool crashed;
    store_t *s = store_open(&cfg, &crashed, why, sizeof why);
    if (!s)
        goto remove;
    double v[2] = {1, 2};
    for (int i = 0; i < 20; i++)
        store_append(s, 1700000000.0 + 0.1 * i, v);
    store_close(s, true);
    snprintf(f->b.db_path, sizeof f->b.db_path, "%s", f->path);
    if (pthread_key_create(&f->b.reader_key, NULL) != 0)
        goto remove;
    *state = f;
    return 0;
remove:
    tmpdb_remove(f->path);
free_f:
    free(f);
    return -1;
}

static int teardown(void **state)
{
    fx_t *f = *state;
    store_reader_close(pthread_getspecific(f->b.reader_key));
    pthread_key_delete(f->b.reader_key);
    tmpdb_remove(f->path);
    free(f);
    return 0;
}

/* the reader answers: the samples of the file are there */
static long samples(store_reader_t *r)
{
    double t[64], v[64];
    char why[256] = "";
    return store_raw(r, "a", 1699999999.0, 1700000010.0, 64, t, v, why, sizeof why);
}

static void test_kept_for_the_thread(void **state)
{
    fx_t *f = *state;
    char why[256] = "";
    store_reader_t *r = backend_reader(&f->b, why, sizeof why);
    assert_non_null(r);
    assert_int_equal(samples(r), 20);
    assert_ptr_equal(backend_reader(&f->b, why, sizeof why), r);
    assert_ptr_equal(pthread_getspecific(f->b.reader_key), r);
}

static void test_drop_after_a_failure_only(void **state)
{
    fx_t *f = *state;
    char why[256] = "";
    store_reader_t *r = backend_reader(&f->b, why, sizeof why);
    assert_non_null(r);
    /* success and the request's own error: the connection is fine, kept */
    backend_drop_reader(&f->b, 0);
    assert_ptr_equal(pthread_getspecific(f->b.reader_key), r);
    backend_drop_reader(&f->b, TD_EINVAL);
    assert_ptr_equal(pthread_getspecific(f->b.reader_key), r);
    /* anything else may be the connection's: closed, the next use opens another */
    const int bad[] = {TD_EIO, TD_EBUSY, TD_ENOMEM, TD_ECORRUPT};
    for (size_t i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        backend_drop_reader(&f->b, bad[i]);
        assert_null(pthread_getspecific(f->b.reader_key));
        r = backend_reader(&f->b, why, sizeof why);
        assert_non_null(r);
        assert_int_equal(samples(r), 20);
    }
}

typedef struct {
    backend_t *b;
    store_reader_t *r;
    long n;
} other_t;

static void *other_thread(void *arg)
{
    other_t *o = arg;
    char why[256] = "";
    o->r = backend_reader(o->b, why, sizeof why);
    o->n = o->r ? samples(o->r) : -1;
    store_reader_close(o->r); /* the daemon's key destructor does this at the thread's end */
    return NULL;
}

static void test_one_per_thread(void **state)
{
    fx_t *f = *state;
    char why[256] = "";
    store_reader_t *mine = backend_reader(&f->b, why, sizeof why);
    assert_non_null(mine);
    other_t o = {.b = &f->b};
    pthread_t th;
    assert_int_equal(pthread_create(&th, NULL, other_thread, &o), 0);
    assert_int_equal(pthread_join(th, NULL), 0);
    assert_non_null(o.r);
    assert_true(o.r != mine); /* both open at once: two connections */
    assert_int_equal(o.n, 20);
    assert_ptr_equal(backend_reader(&f->b, why, sizeof why), mine);
}

static void test_no_file(void **state)
{
    fx_t *f = *state;
    backend_t b = {0};
    snprintf(b.db_path, sizeof b.db_path, "%s.missing/x.db", f->path);
    assert_int_equal(pthread_key_create(&b.reader_key, NULL), 0);
    char why[256] = "";
    assert_null(backend_reader(&b, why, sizeof why));
    assert_non_null(strstr(why, b.db_path));
    assert_null(pthread_getspecific(b.reader_key));
    pthread_key_delete(b.reader_key);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup_teardown(test_kept_for_the_thread, setup, teardown),
        cmocka_unit_test_setup_teardown(test_drop_after_a_failure_only, setup, teardown),
        cmocka_unit_test_setup_teardown(test_one_per_thread, setup, teardown),
        cmocka_unit_test_setup_teardown(test_no_file, setup, teardown),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
